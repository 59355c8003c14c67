//! `macrpo record`: episodes of a trained policy into an MCAP recording.

use super::eval::ActionArg;
use super::{STOP, on_interrupt};
use anyhow::{Result, bail};
use macrpo::run;
use std::path::PathBuf;

pub fn record(target: PathBuf, episodes: usize, out: PathBuf, action: Option<ActionArg>, seed: u64) -> Result<i32> {
    if episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    let run = run::load_run(&target)?;
    on_interrupt("finishing the recording")?;
    let env = run.env()?;
    let policy = ActionArg::policy(action, &run.scenario);
    let opts = macrpo::record::RecordOptions { episodes, policy, seed };
    let report = macrpo::record::record(&run.learner, &run.scenario.algorithm, env, opts, &out, &STOP)?;
    let mean = report.scores.iter().sum::<f64>() / report.scores.len().max(1) as f64;
    macrpo::outln!(
        "{}: recorded {} episodes ({} steps) of {} (iteration {}) to {}; mean score {mean:.2}",
        if report.interrupted { "interrupted" } else { "done" },
        report.episodes,
        report.steps,
        run.checkpoint.display(),
        run.iteration,
        out.display()
    );
    Ok(if report.interrupted { 130 } else { 0 })
}

/// `macrpo recover`: a cut recording's closed chunks into a new, indexed file.
pub fn recover(file: &std::path::Path, out: Option<PathBuf>) -> Result<i32> {
    let out = out.unwrap_or_else(|| macrpo::recover::default_output(file));
    let r = macrpo::recover::recover(file, &out)?;
    macrpo::outln!(
        "recovered {} messages on {} channels, up to {:.1} s of the recording (what follows is cut: {}), to {}",
        r.messages,
        r.channels,
        r.last_log_time as f64 / 1e9,
        r.stopped_by,
        out.display()
    );
    Ok(0)
}
