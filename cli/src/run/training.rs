//! The training loop over a run directory: checkpoint, records, best checkpoint and pruning
//! after every iteration, resumable at any point.

use super::{
    best::{BestEvaluations, BestRule, eval_metrics_of},
    curriculum::{Curriculum, StageTracker},
    dir::{RunDir, damaged_files, write_atomic},
    records::{
        EVAL_METRIC_COLUMNS, EVAL_METRICS_FILE, METRICS_FILE, METRICS_MCAP_REFRESH, RECORD_FILES, append_synced,
        csv_line, metric_rows, parse_metrics, record_columns,
    },
};
use crate::scenario::Scenario;
use anyhow::{Context, Result, bail};
use macrpo_core::checkpoint::{self};
use macrpo_core::{IterationReport, Trainer};
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;

/// How a training call ended.
#[derive(Debug, Clone)]
pub struct TrainOutcome {
    /// Iterations completed in total (resumed ones included).
    pub iteration: usize,
    /// Stopped by the stop flag (Ctrl-C) before the last iteration.
    pub interrupted: bool,
    /// The reports of the iterations this call ran.
    pub reports: Vec<IterationReport>,
    /// The newest checkpoint.
    pub checkpoint: PathBuf,
}

/// Builds the trainer for a scenario.
pub fn trainer_for(s: &Scenario) -> Result<Trainer> {
    let make = s.env_factory()?;
    Ok(Trainer::new(s.algorithm.clone(), s.run.clone(), &*make)?)
}

/// Trains the run in `dir` until `run.iterations` are done or `stop` is raised. With a
/// checkpoint it resumes from the newest one that loads (see [`RunDir::usable_checkpoint`]);
/// without one it starts afresh, unless the directory holds metrics of earlier iterations.
///
/// The directory's lock is held throughout (the one `dir` holds, or taken here), and before
/// and after an iteration writes, the directory is checked to be the one the run started in:
/// one deleted, moved away or replaced stops the run (a replacement may receive at most the
/// files of the one iteration under way when it took the directory's place).
///
/// Every iteration, in this order: its rows go into the trainer's records, the checkpoint is
/// written (atomically) and read back, the rows are appended to the CSV files and synced, then
/// `metrics.mcap` is rewritten if [`METRICS_MCAP_REFRESH`] has passed, the best checkpoint is
/// kept, and older checkpoints are pruned (`metrics.mcap` again when the loop ends, errors
/// included). A kill anywhere leaves a checkpoint whose records hold every row up to it; the
/// resume puts the files back in step with it. `on_iteration` sees every report (progress
/// display).
pub fn train(
    dir: &RunDir,
    stop: &AtomicBool,
    on_iteration: &mut dyn FnMut(&IterationReport, &Trainer),
) -> Result<TrainOutcome> {
    let lock = dir.writer_lock()?;
    let (s, _) = dir.scenario()?;
    let resolved = s.to_toml();
    let scenario_file = dir.path.join("scenario.toml");
    let curriculum = Curriculum { scenario: &s, file: &scenario_file };
    let mut trainer = trainer_for(&s).with_context(|| format!("making the envs of {}", scenario_file.display()))?;
    let fresh = match dir.usable_checkpoint()? {
        Some(loaded) => {
            trainer.restore(&loaded).with_context(|| format!("restoring {}", loaded.path().display()))?;
            if !dir.reconcile_records(&mut trainer, loaded.path())? {
                let before = dir.checkpoint_path(loaded.meta.iteration.saturating_sub(1));
                let older = checkpoint::load(&before).with_context(|| {
                    format!(
                        "{}'s metrics.csv ends one iteration before its newest checkpoint {} (an older version was \
                         killed between the two), and the checkpoint before it does not load",
                        dir.path.display(),
                        loaded.path().display()
                    )
                })?;
                eprintln!(
                    "warning: metrics.csv lacks the row of iteration {}; resuming from {} and doing that iteration again",
                    loaded.meta.iteration,
                    before.display()
                );
                trainer.restore(&older).with_context(|| format!("restoring {}", before.display()))?;
                dir.reconcile_records(&mut trainer, &before)?;
            }
            dir.write_metrics_mcap()?;
            false
        }
        None => {
            let rows = metric_rows(&dir.path);
            if rows > 0 {
                bail!(
                    "{} holds {rows} rows of metrics but no checkpoint ({} has no loadable iter-*.safetensors{}): \
                     it cannot continue; start a new run",
                    dir.path.display(),
                    dir.path.join("checkpoints").display(),
                    match damaged_files(&dir.path.join("checkpoints")) {
                        0 => String::new(),
                        n => format!(", {n} set aside as .damaged"),
                    }
                );
            }
            true
        }
    };
    curriculum.check_stages(trainer.spec(), &trainer.learner.plan)?;
    if fresh {
        if !s.curriculum.is_empty() {
            trainer.curriculum.label = curriculum.label(&trainer.curriculum);
        }
        trainer.records = RECORD_FILES
            .into_iter()
            .map(|n| Ok((n.to_string(), csv_line(record_columns(n))?)))
            .collect::<Result<_>>()?;
    }
    curriculum.enter(&mut trainer)?;
    if fresh {
        save_checked(dir, &trainer, &resolved)?;
        for (name, text) in &trainer.records {
            write_atomic(&dir.path.join(name), text.as_bytes())?;
        }
        dir.write_metrics_mcap()?;
    }
    let mut reports = Vec::new();
    let mut interrupted = false;
    // A kill between a checkpoint and its copy as the best one is repaired here.
    let mut best_at = None;
    let stages = StageTracker::of_scenario(&s);
    let eval_so_far =
        eval_metrics_of(trainer.records.get(EVAL_METRICS_FILE).map_or("", String::as_str), &dir.eval_metrics_path())?;
    let mut best = BestEvaluations::of(
        trainer.records.get(METRICS_FILE).map_or("", String::as_str),
        &dir.metrics_path(),
        &eval_so_far,
        stages,
        BestRule::of(&s.output),
    )?;
    dir.keep_best(&best, &mut best_at)?;
    let mut mcap_written = std::time::Instant::now();
    // The loop's errors come out after metrics.mcap has caught up with the CSV.
    let mut run = || -> Result<()> {
        while trainer.iteration < s.run.iterations {
            match trainer.iterate(stop)? {
                Some(report) => {
                    // Nothing of the iteration is written into a directory that is not the run's.
                    lock.check()?;
                    let trained_in = trainer.curriculum.stage;
                    let mut state = trainer.curriculum.clone();
                    if curriculum.after_iteration(&mut state, &report, trainer.iteration) {
                        trainer.curriculum = state;
                        curriculum.enter(&mut trainer)?;
                        eprintln!("curriculum: iteration {} moves to {}", trainer.iteration, trainer.curriculum.label);
                    } else {
                        let ramping = curriculum.ramps_after(&state, trainer.iteration);
                        trainer.curriculum = state;
                        if ramping {
                            curriculum.enter(&mut trainer)?;
                        }
                    }
                    let skipped = report.update.skipped_steps();
                    if skipped > 0 {
                        eprintln!(
                            "warning: iteration {}: {skipped} of the update's optimizer steps skipped: their loss or \
                             gradients were not finite (actor {}, critic {})",
                            report.iteration, report.update.skipped_actor_steps, report.update.skipped_critic_steps
                        );
                    }
                    let mut write = || -> Result<()> {
                        let rows = dir.rows_of(&trainer, &report, trained_in)?;
                        for (name, row) in RECORD_FILES.into_iter().zip(&rows) {
                            trainer.records.entry(name.to_string()).or_default().push_str(row);
                        }
                        save_checked(dir, &trainer, &resolved)?;
                        for (name, row) in RECORD_FILES.into_iter().zip(&rows) {
                            if !row.is_empty() {
                                append_synced(&dir.path.join(name), row)?;
                            }
                        }
                        if mcap_written.elapsed() >= METRICS_MCAP_REFRESH {
                            dir.write_metrics_mcap()?;
                            mcap_written = std::time::Instant::now();
                        }
                        let header = trainer
                            .records
                            .get(METRICS_FILE)
                            .and_then(|t| t.split_inclusive('\n').next())
                            .unwrap_or("");
                        // rows[0] is metrics.csv's, rows[1] eval_metrics.csv's (RECORD_FILES).
                        let eval = eval_metrics_of(
                            &format!("{}{}", csv_line(EVAL_METRIC_COLUMNS)?, rows[1]),
                            &dir.eval_metrics_path(),
                        )?;
                        for row in parse_metrics(format!("{header}{}", rows[0]).as_bytes(), &dir.metrics_path())? {
                            best.add(&row, eval.get(&report.iteration))?;
                        }
                        dir.keep_best(&best, &mut best_at)?;
                        dir.prune(s.output.keep_checkpoints)?;
                        Ok(())
                    };
                    let written = write();
                    // A directory that vanished or was replaced meanwhile is the error, whatever the
                    // writes met (a file that could not be created in it, or nothing). A failed
                    // write may be the first sign of a deletion under way (`rm -r` empties the
                    // directory before it removes it): the check then waits for it a moment.
                    if written.is_err() {
                        std::thread::sleep(std::time::Duration::from_millis(500));
                    }
                    lock.check()?;
                    written?;
                    on_iteration(&report, &trainer);
                    reports.push(report);
                }
                None => {
                    interrupted = true;
                    break;
                }
            }
            if stop.load(std::sync::atomic::Ordering::SeqCst) {
                interrupted = trainer.iteration < s.run.iterations;
                break;
            }
        }
        Ok(())
    };
    let result = run();
    // Not into a directory that is no longer the run's.
    let written = if reports.is_empty() || lock.check().is_err() { Ok(()) } else { dir.write_metrics_mcap() };
    result?;
    written?;
    Ok(TrainOutcome {
        iteration: trainer.iteration,
        interrupted,
        reports,
        checkpoint: dir.checkpoint_path(trainer.iteration),
    })
}

/// Writes the trainer's checkpoint and reads it back: only a checkpoint that loads lets older
/// ones be pruned. A network that went non-finite is an error and writes nothing.
fn save_checked(dir: &RunDir, trainer: &Trainer, resolved: &str) -> Result<()> {
    let path = dir.checkpoint_path(trainer.iteration);
    trainer.save(&path, resolved).with_context(|| {
        let newest = dir.latest_checkpoint().ok().flatten();
        format!(
            "saving iteration {}; the run stops here, its newest checkpoint is {}",
            trainer.iteration,
            newest.map_or_else(|| "none".into(), |p| p.display().to_string())
        )
    })?;
    checkpoint::load(&path).with_context(|| format!("reading back the checkpoint just written, {}", path.display()))?;
    Ok(())
}
