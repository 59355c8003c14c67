//! `macrpo eval`: a trained policy, or a scenario's baselines, evaluated side by side.

use super::{configure_threads, load_with};
use anyhow::{Context, Result, bail};
use macrpo::run;
use macrpo_core::EvalPolicy;
use std::path::PathBuf;

/// The env's episode metrics of an evaluation, e.g. ` | success 0.82 collision 0.03`.
pub fn metrics_text(e: &macrpo_core::EvalReport) -> String {
    if e.metrics.is_empty() {
        return String::new();
    }
    let parts: Vec<String> = e.metrics.iter().map(|(n, v, _)| format!("{n} {v:.2}")).collect();
    format!(" | {}", parts.join(" "))
}

/// What `macrpo eval` plays beside the policy: `--random-baseline`, `--untrained`, `--baseline`.
pub struct Compare {
    /// Also a uniformly random policy.
    pub random: bool,
    /// Also the untrained networks of the run's scenario.
    pub untrained: bool,
    /// Also these controllers of the env kind (`--baseline`).
    pub baselines: Vec<String>,
}

/// `--action` of `eval` and `record`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ActionArg {
    /// The argmax or the Gaussian's mean (the paper's evaluation).
    Mode,
    /// The argmax, or a Gaussian's mean action after the env's clip, in expectation.
    Expected,
    /// Sampled from the policy.
    Sample,
}

impl ActionArg {
    /// The policy `arg` names, or the one `scenario` evaluates with (`run.eval_action`).
    pub fn policy(arg: Option<ActionArg>, scenario: &macrpo::scenario::Scenario) -> EvalPolicy {
        match arg {
            Some(ActionArg::Mode) => EvalPolicy::Deterministic,
            Some(ActionArg::Expected) => EvalPolicy::Expected,
            Some(ActionArg::Sample) => EvalPolicy::Stochastic,
            None => scenario.run.eval_action.policy(),
        }
    }
}

/// What `eval RUN` says before it plays: the checkpoint (the newest), and where the best one
/// by the run's `output.best_metric` is when that is another.
fn playing_note(run_dir: &std::path::Path, checkpoint: &std::path::Path, iteration: usize) -> String {
    let mut note = format!("evaluating {} (iteration {iteration}, the newest checkpoint)", checkpoint.display());
    if let Ok(s) = run::Summary::of_run(run_dir)
        && let Some((value, best)) = s.best
        && best != iteration
    {
        let path = run_dir.join("checkpoints").join(run::BEST_CHECKPOINT);
        note += &format!(
            "; the best evaluation by {} is iteration {best} ({value:.3}): evaluate {} to play it",
            s.best_by,
            path.display()
        );
    }
    note
}

/// Every `--baseline` name applies to the scenario: checked before any episode is played.
fn check_baselines(s: &macrpo::scenario::Scenario, baselines: &[String]) -> Result<()> {
    for name in baselines {
        if let Err(why) = s.env.with_baseline(name) {
            bail!("--baseline {name}: {why}");
        }
    }
    Ok(())
}

pub fn eval(
    target: PathBuf,
    episodes: usize,
    action: Option<ActionArg>,
    compare: &Compare,
    overrides: &[String],
) -> Result<i32> {
    let (random_baseline, baselines) = (compare.random, &compare.baselines);
    if episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    let scenario_only = target.extension().is_some_and(|e| e == "toml");
    if !scenario_only && !overrides.is_empty() {
        bail!("--set applies only to a scenario file as the target (a checkpoint keeps its settings)");
    }
    let mut columns: Vec<(String, macrpo_core::EvalReport)> = Vec::new();
    let scenario = if scenario_only {
        if baselines.is_empty() && !random_baseline && !compare.untrained {
            bail!(
                "{}: a scenario file has no policy to evaluate; give --baseline NAME, --random-baseline or --untrained, or a run directory",
                target.display()
            );
        }
        let (s, _) = load_with(&target, overrides)?;
        check_baselines(&s, baselines)?;
        configure_threads(&s)?;
        let policy = ActionArg::policy(action, &s);
        if random_baseline {
            let make = s.env_factory()?;
            let mut envs = macrpo_core::trainer::eval_envs(&s.run, &*make)?;
            let r = macrpo_core::trainer::evaluate_random(&mut envs, &s.algorithm, episodes, s.run.seed)?;
            columns.push(("random".into(), r));
        }
        if compare.untrained {
            let make = s.env_factory()?;
            let mut envs = macrpo_core::trainer::eval_envs(&s.run, &*make)?;
            columns.push(("untrained".into(), run::evaluate_untrained(&s, &mut envs, episodes, policy)?));
        }
        s
    } else {
        let run = run::load_run(&target)?;
        check_baselines(&run.scenario, baselines)?;
        configure_threads(&run.scenario)?;
        let policy = ActionArg::policy(action, &run.scenario);
        if policy == EvalPolicy::Expected {
            eprintln!("playing the expected action after the env's clip (run.eval_action or --action expected)");
        }
        if target.is_dir() {
            eprintln!("{}", playing_note(&target, &run.checkpoint, run.iteration));
        }
        let mut envs = run.eval_envs()?;
        let r = run.evaluate(&mut envs, episodes, policy)?;
        macrpo::outln!(
            "{} (iteration {}): episodes {} mean {:.2} std {:.2} min {:.2} max {:.2}{}",
            run.checkpoint.display(),
            run.iteration,
            r.episodes,
            r.mean,
            r.std,
            r.min,
            r.max,
            metrics_text(&r)
        );
        columns.push((format!("learned (it {})", run.iteration), r));
        if random_baseline {
            let b = run.evaluate(&mut envs, episodes, EvalPolicy::Random)?;
            macrpo::outln!(
                "random policy: episodes {} mean {:.2} std {:.2} min {:.2} max {:.2}",
                b.episodes,
                b.mean,
                b.std,
                b.min,
                b.max
            );
            columns.push(("random".into(), b));
        }
        if compare.untrained {
            columns.push(("untrained".into(), run::evaluate_untrained(&run.scenario, &mut envs, episodes, policy)?));
        }
        drop(envs);
        // A baseline drives what it controls; the trained policy plays the rest.
        for name in baselines {
            let r = run.evaluate_baseline(name, episodes, policy).with_context(|| format!("--baseline {name}"))?;
            columns.push((name.clone(), r));
        }
        return finish_eval(&columns, scenario_only);
    };
    for name in baselines {
        let r = run::evaluate_baseline(&scenario, name, episodes).with_context(|| format!("--baseline {name}"))?;
        columns.push((name.clone(), r));
    }
    finish_eval(&columns, scenario_only)
}

/// Prints the columns side by side when there is more than one (or only baselines).
fn finish_eval(columns: &[(String, macrpo_core::EvalReport)], scenario_only: bool) -> Result<i32> {
    if columns.len() > 1 || scenario_only {
        macrpo::out!("{}", side_by_side(columns));
    }
    Ok(0)
}

/// Evaluations as a table: one column each, the score and every episode metric as rows.
fn side_by_side(columns: &[(String, macrpo_core::EvalReport)]) -> String {
    let mut rows: Vec<(String, Vec<String>)> = vec![
        ("episodes".into(), columns.iter().map(|(_, r)| r.episodes.to_string()).collect()),
        ("score".into(), columns.iter().map(|(_, r)| format!("{:.2} ± {:.2}", r.mean, r.std)).collect()),
    ];
    let mut names: Vec<&str> = Vec::new();
    for (_, r) in columns {
        for (n, _, _) in &r.metrics {
            if !names.contains(&n.as_str()) {
                names.push(n);
            }
        }
    }
    for n in names {
        let cells = columns
            .iter()
            .map(|(_, r)| r.metrics.iter().find(|(m, _, _)| m == n).map_or("-".into(), |(_, v, _)| format!("{v:.2}")))
            .collect();
        rows.push((n.to_string(), cells));
    }
    let first = rows.iter().map(|(n, _)| n.len()).max().unwrap_or(0);
    let widths: Vec<usize> = (0..columns.len())
        .map(|c| rows.iter().map(|(_, v)| v[c].chars().count()).chain([columns[c].0.len()]).max().unwrap_or(0))
        .collect();
    let mut out = format!("{:first$}", "");
    for (c, (name, _)) in columns.iter().enumerate() {
        out += &format!("  {name:>w$}", w = widths[c]);
    }
    out.push('\n');
    for (n, cells) in rows {
        out += &format!("{n:first$}");
        for (c, v) in cells.iter().enumerate() {
            out += &format!("  {v:>w$}", w = widths[c]);
        }
        out.push('\n');
    }
    out
}
