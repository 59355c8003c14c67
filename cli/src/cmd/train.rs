//! `macrpo train`: a new run or a resumed one, with progress and Ctrl-C.

use super::eval::metrics_text;
use super::{STOP, configure_threads, load_with, on_interrupt};
use anyhow::{Context, Result, bail};
use macrpo::run::{self, RunDir};
use macrpo::scenario;
use macrpo_core::{IterationReport, Trainer};
use std::path::PathBuf;
use std::time::Instant;

pub fn train(
    scenario_file: Option<PathBuf>,
    resume: Option<PathBuf>,
    overrides: &[String],
    out: Option<PathBuf>,
) -> Result<i32> {
    let dir = match (&scenario_file, &resume) {
        (Some(file), None) => {
            let (s, _) = load_with(file, overrides)?;
            for w in s.warnings(file) {
                eprintln!("{w}");
            }
            cluster_of(&s)?;
            let dir = RunDir::create(&s, out.as_deref())?;
            eprintln!("run directory: {}", dir.path.display());
            dir
        }
        (None, Some(path)) => {
            let dir = RunDir::open_writer(path)?;
            // Refused overrides first: a refused resume changes nothing in the directory.
            let (resolved, text) = dir.scenario()?;
            for o in overrides {
                let key = o.split_once('=').map_or(o.as_str(), |(k, _)| k).trim();
                if let Some(why) = resume_refusal(key, &resolved) {
                    bail!("--set {o}: {key} cannot change when a run resumes: {why}");
                }
            }
            if dir.usable_checkpoint()?.is_none() {
                let rows = run::metric_rows(&dir.path);
                let aside = match run::damaged_files(&dir.path.join("checkpoints")) {
                    0 => String::new(),
                    n => format!(", {n} set aside as .damaged"),
                };
                // A run that never wrote a checkpoint nor a row may start again in its directory.
                let again = if rows == 0 && aside.is_empty() {
                    format!("{}` (it holds nothing of a run to lose) or another directory", dir.path.display())
                } else {
                    "NEW_DIR`".to_string()
                };
                bail!(
                    "cannot resume {}: it has no checkpoint (found scenario.toml and {rows} rows of metrics, but no \
                     iter-*.safetensors in {}{aside}); start the run again with `macrpo train {} --out {again}",
                    dir.path.display(),
                    dir.path.join("checkpoints").display(),
                    dir.path.join("scenario.toml").display()
                );
            }
            if !overrides.is_empty() {
                let file = dir.path.join("scenario.toml");
                let (s, _) = scenario::apply_overrides(&file, &text, overrides)?;
                run::write_atomic(&file, s.to_toml().as_bytes())?;
            }
            eprintln!("resuming {}", dir.path.display());
            dir
        }
        _ => bail!("give a scenario file or --resume RUN_DIR"),
    };
    let (s, _) = dir.scenario()?;
    let logs = dir.path.join("logs");
    macrpo_python::client::set_log_dir(&logs).with_context(|| format!("creating {}", logs.display()))?;
    macrpo_python::cluster::set_cluster(cluster_of(&s)?, &std::path::absolute(&dir.path)?);
    if resume.is_some() && s.run.carry_episodes {
        eprintln!(
            "note: run.carry_episodes is on and a checkpoint holds no episode under way: the training envs start \
             new episodes"
        );
    }
    configure_threads(&s)?;
    on_interrupt("stopping; the newest checkpoint is kept")?;
    let total = s.run.iterations;
    let bar = indicatif::ProgressBar::new(total as u64);
    let tty = !bar.is_hidden();
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:24.cyan/blue} it {pos}/{len} {msg} | ETA {eta}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    // The rate is the last iteration's (env steps over the wall time since the one before),
    // bookkeeping included; an evaluation shown on a later iteration says which it was.
    let mut since = Instant::now();
    let mut steps_before: Option<u64> = None;
    let mut last_eval: Option<(String, usize)> = None;
    let mut warned_outlasting = false;
    let mut show = |r: &IterationReport, t: &Trainer| {
        if r.outlasting_episodes > 0 && !warned_outlasting {
            // Said once: a policy that learns to survive makes it true from then on.
            warned_outlasting = true;
            let steps = t.run.steps_per_iteration;
            let text = format!(
                "warning: iteration {}: in {} of {} envs the episode outlasted the whole iteration ({steps} steps); \
                 every iteration starts new episodes, so what comes after step {steps} of an episode is never \
                 trained on: set run.steps_per_iteration above the episode length, or run.carry_episodes = true",
                r.iteration, r.outlasting_episodes, t.run.envs
            );
            if tty { bar.println(text) } else { eprintln!("{text}") }
        }
        let before = steps_before.unwrap_or(r.env_steps - (t.run.steps_per_iteration * t.run.envs) as u64);
        let rate = (r.env_steps - before) as f64 / since.elapsed().as_secs_f64().max(1e-9);
        (steps_before, since) = (Some(r.env_steps), Instant::now());
        if let Some(e) = &r.eval {
            last_eval = Some((format!("eval {:.1} ± {:.1}{}", e.mean, e.std, metrics_text(e)), r.iteration));
        }
        let eval = match &last_eval {
            None => "eval -".to_string(),
            Some((text, at)) if *at == r.iteration => text.clone(),
            Some((text, at)) => format!("{text} (iteration {at})"),
        };
        // The curriculum stage the next iteration trains in, when the scenario has stages.
        let stage = t.curriculum.label.as_str();
        let stage = if stage.is_empty() { String::new() } else { format!(" | {stage}") };
        let lost = if r.discarded_episodes == 0 {
            String::new()
        } else {
            format!(" | {} lost episodes discarded", r.discarded_episodes)
        };
        let msg = format!("| {rate:.0} env-steps/s | {eval}{stage}{lost}");
        if tty {
            let resumed_here = bar.position() == 0 && r.iteration > 1;
            bar.set_position(r.iteration as u64);
            if resumed_here {
                // A resumed run jumps ahead: estimate the remaining time from here on.
                bar.reset_eta();
            }
            bar.set_message(msg);
        } else {
            eprintln!(
                "iteration {}/{total} env_steps {} {msg} | rollout {:.1}s advantage {:.1}s update {:.1}s",
                r.iteration, r.env_steps, r.rollout_s, r.advantage_s, r.update_s
            );
        }
    };
    let outcome = run::train(&dir, &STOP, &mut show)?;
    bar.finish_and_clear();
    if outcome.interrupted {
        eprintln!(
            "stopped after iteration {}; checkpoint {}; continue with: macrpo train --resume {}",
            outcome.iteration,
            outcome.checkpoint.display(),
            dir.path.display()
        );
        return Ok(130);
    }
    eprintln!("done: {} iterations; checkpoint {}", outcome.iteration, outcome.checkpoint.display());
    if let Some(e) = outcome.reports.iter().rev().find_map(|r| r.eval.as_ref()) {
        macrpo::outln!(
            "final eval over {} episodes: mean {:.2} std {:.2} min {:.2} max {:.2}{}",
            e.episodes,
            e.mean,
            e.std,
            e.min,
            e.max,
            metrics_text(e)
        );
    }
    Ok(0)
}

/// Why `key` may not be overridden when `s`'s run resumes (`None`: it may). Only fields that
/// cannot change the run's outcome may: how long it goes on, how it is evaluated and watched,
/// how many threads step its envs, how many checkpoints are kept.
fn resume_refusal(key: &str, s: &macrpo::scenario::Scenario) -> Option<String> {
    let metric_promotion = s.curriculum.iter().any(|st| st.promote.as_ref().is_some_and(|p| !p.metric.is_empty()));
    match key {
        "run.iterations" | "run.threads" | "run.non_finite" | "output.keep_checkpoints" => None,
        // Where the simulations run does not change what they compute.
        k if k == "run.cluster" || k.starts_with("run.cluster.") => None,
        "run.eval_episodes" | "run.eval_every" | "run.eval_action" if metric_promotion => Some(
            "the scenario's curriculum promotes on an evaluation metric, so evaluations decide the run's stages".into(),
        ),
        "run.eval_episodes" | "run.eval_every" | "run.eval_action" => None,
        "run.seed" => {
            Some("the seed fixes the evaluation episodes and began the run's random stream; start a new run".into())
        }
        "run.envs" | "run.steps_per_iteration" => Some(
            "it changes what every later iteration collects, so the run would differ from the uninterrupted one".into(),
        ),
        "run.tensor_threads" => Some(
            "the learner splits its sums by thread, so later numbers would differ from the uninterrupted run".into(),
        ),
        "output.dir" | "output.name" => {
            Some("the run directory is where the run is; move the directory instead".into())
        }
        k if k.starts_with("env.") || k.starts_with("algorithm.") || k.starts_with("curriculum") => {
            Some("it changes what is learned; start a new run (or add a curriculum stage)".into())
        }
        _ => Some(
            "only run.iterations, run.eval_episodes, run.eval_every, run.eval_action, run.threads, run.non_finite, \
             run.cluster and output.keep_checkpoints can change on resume"
                .into(),
        ),
    }
}

/// The Ray cluster `[run.cluster]` names for the run's env workers (None: local workers); a
/// kind whose envs run inside the trainer is an error.
fn cluster_of(s: &scenario::Scenario) -> Result<Option<macrpo_env::ClusterConfig>> {
    let cluster = s.run.cluster.clone();
    if !cluster.is_remote() {
        return Ok(None);
    }
    let kind = s.env.kind();
    if !kind.env_workers {
        bail!(
            "run.cluster.address: kind `{}` runs its envs inside the trainer, not in env workers; only the kinds \
             with env workers ({}) run on a Ray cluster",
            kind.kind,
            macrpo::envs::KINDS.iter().filter(|k| k.env_workers).map(|k| k.kind).collect::<Vec<_>>().join(", ")
        );
    }
    Ok(Some(cluster))
}
