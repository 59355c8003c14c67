//! `macrpo plot` and `macrpo summary`: a run's learning curve drawn, and in a few numbers.

use anyhow::{Result, bail};
use std::path::{Path, PathBuf};

/// Draws the curves of `runs` into `out`.
pub fn plot(runs: &[PathBuf], out: &Path, x: &str, width: u32, height: u32) -> Result<i32> {
    let axis = match x {
        "iterations" => macrpo::plot::XAxis::Iterations,
        "env-steps" => macrpo::plot::XAxis::EnvSteps,
        other => bail!("--x must be `iterations` or `env-steps`, not `{other}`"),
    };
    macrpo::plot::plot(runs, out, axis, (width, height))?;
    macrpo::outln!("wrote {}", out.display());
    Ok(0)
}

/// Prints the summary of the run in `run` (`markdown`: as one row of the reports' table).
pub fn summary(run: &Path, markdown: bool) -> Result<i32> {
    let s = macrpo::run::Summary::of_run(run)?;
    let best = s.best.map_or("none".to_string(), |(mean, it)| format!("{mean:.1} (iteration {it})"));
    if markdown {
        macrpo::outln!(
            "| {} | {} | {:.1} | {best} | {:.1} | {:.1} |",
            s.iterations,
            s.env_steps,
            s.recent_mean,
            s.last,
            s.compute_minutes
        );
    } else {
        macrpo::outln!("iterations {}", s.iterations);
        macrpo::outln!("env_steps {}", s.env_steps);
        macrpo::outln!("evaluations {}", s.evaluations);
        macrpo::outln!("mean_of_last_10 {:.3}", s.recent_mean);
        macrpo::outln!("best {best}");
        macrpo::outln!("best_by {}", s.best_by);
        macrpo::outln!("newest {:.3}", s.last);
        macrpo::outln!("compute_minutes {:.2}", s.compute_minutes);
    }
    Ok(0)
}
