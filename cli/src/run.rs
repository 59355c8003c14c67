//! Run directories: the resolved scenario, the metrics CSV, and checkpoints; the training loop
//! that ties them together and resumes.
//!
//! ```text
//! runs/NAME/
//!   scenario.toml                    resolved scenario (every default written out)
//!   metrics.csv                      one row per iteration
//!   checkpoints/iter-000012.safetensors   the newest `run.keep_checkpoints` checkpoints
//! ```

use crate::scenario::{self, Scenario};
use anyhow::{Context, Result, bail};
use macrpo_core::{IterationReport, Trainer, checkpoint};
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

/// Columns of `metrics.csv`. The `*_s` columns are wall-clock times; every other column is a
/// deterministic function of the scenario, the seed and the thread counts.
pub const METRIC_COLUMNS: [&str; 22] = [
    "iteration",
    "env_steps",
    "eval_episodes",
    "eval_mean",
    "eval_std",
    "eval_min",
    "eval_max",
    "train_score",
    "actor_loss",
    "critic_loss",
    "entropy",
    "approx_kl",
    "clip_fraction",
    "actor_grad_norm",
    "critic_grad_norm",
    "actor_lr",
    "critic_lr",
    "rollout_s",
    "advantage_s",
    "update_s",
    "eval_s",
    "stage",
];

/// A run directory.
#[derive(Debug, Clone)]
pub struct RunDir {
    /// Its path.
    pub path: PathBuf,
}

impl RunDir {
    /// Creates a new run directory for `s` (under `run.output_dir`, named `run.name` or the
    /// scenario name with a timestamp) and writes the resolved scenario into it.
    pub fn create(s: &Scenario, explicit: Option<&Path>) -> Result<Self> {
        let path = match explicit {
            Some(p) => p.to_path_buf(),
            None => {
                let name = if !s.run.name.is_empty() {
                    s.run.name.clone()
                } else {
                    let stamp = std::time::SystemTime::now()
                        .duration_since(std::time::UNIX_EPOCH)
                        .map(|d| d.as_secs())
                        .unwrap_or(0);
                    let base = if s.name.is_empty() { "run" } else { &s.name };
                    format!("{base}-{stamp}")
                };
                Path::new(&s.run.output_dir).join(name)
            }
        };
        if path.join("scenario.toml").exists() {
            bail!(
                "{} already holds a run; continue it with `macrpo train --resume {}` or pick another directory",
                path.display(),
                path.display()
            );
        }
        std::fs::create_dir_all(path.join("checkpoints")).with_context(|| format!("creating {}", path.display()))?;
        write_atomic(&path.join("scenario.toml"), s.to_toml().as_bytes())?;
        Ok(RunDir { path })
    }

    /// Opens an existing run directory.
    pub fn open(path: &Path) -> Result<Self> {
        if !path.join("scenario.toml").is_file() {
            bail!("{} is not a run directory (no scenario.toml in it)", path.display());
        }
        Ok(RunDir { path: path.to_path_buf() })
    }

    /// The run's resolved scenario.
    pub fn scenario(&self) -> Result<(Scenario, String)> {
        Ok(scenario::load(&self.path.join("scenario.toml"))?)
    }

    /// Path of the checkpoint after `iteration` iterations.
    pub fn checkpoint_path(&self, iteration: usize) -> PathBuf {
        self.path.join("checkpoints").join(format!("iter-{iteration:06}.safetensors"))
    }

    /// Checkpoints present, oldest first.
    pub fn checkpoints(&self) -> Result<Vec<(usize, PathBuf)>> {
        let dir = self.path.join("checkpoints");
        let mut out = Vec::new();
        if !dir.is_dir() {
            return Ok(out);
        }
        for entry in std::fs::read_dir(&dir).with_context(|| format!("reading {}", dir.display()))? {
            let p = entry?.path();
            let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
            let number = name.strip_prefix("iter-").and_then(|r| r.strip_suffix(".safetensors"));
            if let Some(i) = number.and_then(|n| n.parse::<usize>().ok()) {
                out.push((i, p));
            }
        }
        out.sort();
        Ok(out)
    }

    /// The newest checkpoint.
    pub fn latest_checkpoint(&self) -> Result<Option<PathBuf>> {
        Ok(self.checkpoints()?.pop().map(|(_, p)| p))
    }

    fn prune(&self, keep: usize) -> Result<()> {
        let all = self.checkpoints()?;
        if all.len() > keep {
            for (_, p) in &all[..all.len() - keep] {
                std::fs::remove_file(p).with_context(|| format!("removing {}", p.display()))?;
            }
        }
        Ok(())
    }

    /// Path of the metrics file.
    pub fn metrics_path(&self) -> PathBuf {
        self.path.join("metrics.csv")
    }

    /// Drops metric rows after `iteration` (they belong to work a resume redoes).
    fn truncate_metrics(&self, iteration: usize) -> Result<()> {
        truncate_rows(&self.metrics_path(), iteration)?;
        truncate_rows(&self.eval_metrics_path(), iteration)
    }

    /// Path of the env's evaluation metrics, one row per (iteration, metric):
    /// `iteration,name,mean,episodes` (e.g. the left turn's success rate).
    pub fn eval_metrics_path(&self) -> PathBuf {
        self.path.join("eval_metrics.csv")
    }

    fn append_eval_metrics(&self, r: &IterationReport) -> Result<()> {
        let Some(eval) = &r.eval else { return Ok(()) };
        if eval.metrics.is_empty() {
            return Ok(());
        }
        let mut w = append_csv(&self.eval_metrics_path(), &["iteration", "name", "mean", "episodes"])?;
        for (name, mean, episodes) in &eval.metrics {
            w.write_record([r.iteration.to_string(), name.clone(), format!("{mean}"), episodes.to_string()])?;
        }
        w.flush()?;
        Ok(())
    }
}

/// A CSV writer appending to `path`, which gets the `header` row when it is new.
fn append_csv(path: &Path, header: &[&str]) -> Result<csv::Writer<std::fs::File>> {
    let new = !path.exists();
    let file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .with_context(|| format!("opening {}", path.display()))?;
    let mut w = csv::Writer::from_writer(file);
    if new {
        w.write_record(header)?;
    }
    Ok(w)
}

/// Drops the rows of a CSV whose first column (an iteration) is after `iteration`.
fn truncate_rows(path: &Path, iteration: usize) -> Result<()> {
    if !path.exists() {
        return Ok(());
    }
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut kept = String::new();
    for (n, line) in text.lines().enumerate() {
        let it = line.split(',').next().and_then(|v| v.parse::<usize>().ok());
        if n == 0 || it.is_some_and(|i| i <= iteration) {
            kept.push_str(line);
            kept.push('\n');
        }
    }
    write_atomic(path, kept.as_bytes())
}

impl RunDir {
    /// Path of the metrics recording (the CSV's rows as MCAP topics, for Foxglove's plots).
    pub fn metrics_mcap_path(&self) -> PathBuf {
        self.path.join("metrics.mcap")
    }

    /// Rewrites `metrics.mcap` from `metrics.csv` (atomically; it is small, and rewriting keeps
    /// it equal to the CSV across resumes).
    pub fn write_metrics_mcap(&self) -> Result<()> {
        let rows = read_metrics(&self.metrics_path())?;
        let evals = read_eval_metrics(&self.eval_metrics_path())?;
        let bytes = crate::record::metrics_mcap(&rows, &evals)?;
        write_atomic(&self.metrics_mcap_path(), &bytes)
    }

    fn append_metrics(&self, r: &IterationReport, stage: usize) -> Result<()> {
        let mut w = append_csv(&self.metrics_path(), &METRIC_COLUMNS)?;
        let e = r.eval.clone().unwrap_or_default();
        let (em, es, emin, emax) =
            if r.eval.is_some() { (e.mean, e.std, e.min, e.max) } else { (f64::NAN, f64::NAN, f64::NAN, f64::NAN) };
        let u = &r.update;
        let row: Vec<String> = [
            r.iteration as f64,
            r.env_steps as f64,
            e.episodes as f64,
            em,
            es,
            emin,
            emax,
            r.train_score,
            u.actor_loss,
            u.critic_loss,
            u.entropy,
            u.approx_kl,
            u.clip_fraction,
            u.actor_grad_norm,
            u.critic_grad_norm,
            r.actor_lr,
            r.critic_lr,
            r.rollout_s,
            r.advantage_s,
            r.update_s,
            r.eval_s,
            stage as f64,
        ]
        .iter()
        .map(|v| format!("{v}"))
        .collect();
        w.write_record(&row)?;
        w.flush()?;
        Ok(())
    }
}

/// A run's position in its scenario's curriculum, kept in the checkpoints (`Trainer::extra`).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Curriculum {
    /// Current stage (0 with no curriculum).
    pub stage: usize,
    /// Iteration the stage began at.
    pub since_iteration: usize,
    /// The promotion metric's values of the stage's evaluations, newest last.
    pub recent: Vec<f64>,
}

impl Curriculum {
    /// The state saved in `trainer`'s checkpoint, or stage 0.
    pub fn of(trainer: &Trainer) -> Self {
        trainer
            .extra
            .as_ref()
            .and_then(|v| v.get("curriculum"))
            .and_then(|v| serde_json::from_value(v.clone()).ok())
            .unwrap_or_default()
    }

    /// "stage 2/3 comfort" (empty with no curriculum).
    pub fn label(&self, s: &Scenario) -> String {
        match s.curriculum.get(self.stage) {
            Some(st) => format!("stage {}/{} {}", self.stage + 1, s.curriculum.len(), st.name),
            None => String::new(),
        }
    }

    /// Gives `trainer` the envs of the current stage.
    pub fn enter(&self, file: &Path, s: &Scenario, trainer: &mut Trainer) -> Result<()> {
        if s.curriculum.is_empty() {
            return Ok(());
        }
        let staged = scenario::stage_scenario(file, s, self.stage)?;
        trainer
            .replace_envs(&scenario::env_factory(&staged))
            .with_context(|| format!("entering curriculum {}", self.label(s)))?;
        Ok(())
    }

    /// Records an iteration's evaluation; true when the stage's promotion rule says to move on
    /// (then the state already points at the next stage).
    pub fn after_iteration(&mut self, s: &Scenario, report: &IterationReport, iteration: usize) -> bool {
        let Some(rule) = s.curriculum.get(self.stage).and_then(|st| st.promote.as_ref()) else {
            return false;
        };
        if self.stage + 1 >= s.curriculum.len() {
            return false;
        }
        if let Some(eval) = &report.eval
            && !rule.metric.is_empty()
        {
            let v = if rule.metric == "score" { eval.mean } else { eval.metric(&rule.metric).unwrap_or(f64::NAN) };
            self.recent.push(v);
            let keep = rule.window.max(1);
            if self.recent.len() > keep {
                self.recent.drain(..self.recent.len() - keep);
            }
        }
        let by_time = rule.after_iterations > 0 && iteration - self.since_iteration >= rule.after_iterations;
        let by_metric = !rule.metric.is_empty()
            && self.recent.len() >= rule.window
            && self.recent.iter().all(|v| *v >= rule.at_least);
        if by_time || by_metric {
            self.stage += 1;
            self.since_iteration = iteration;
            self.recent.clear();
            return true;
        }
        false
    }

    /// Writes the state into `trainer` (saved with its next checkpoint).
    pub fn store(&self, s: &Scenario, trainer: &mut Trainer) {
        if !s.curriculum.is_empty() {
            trainer.extra = Some(serde_json::json!({ "curriculum": self, "label": self.label(s) }));
        }
    }
}

/// The rows of an `eval_metrics.csv` (none when the file does not exist): (iteration, name,
/// mean, episodes).
pub fn read_eval_metrics(path: &Path) -> Result<Vec<(usize, String, f64, usize)>> {
    if !path.exists() {
        return Ok(Vec::new());
    }
    let mut r = csv::Reader::from_path(path).with_context(|| format!("reading {}", path.display()))?;
    let mut out = Vec::new();
    for (n, rec) in r.records().enumerate() {
        let rec = rec.with_context(|| format!("{}: row {}", path.display(), n + 2))?;
        let field = |k: usize| rec.get(k).unwrap_or("").to_string();
        let bad = || format!("{}: row {} is not `iteration,name,mean,episodes`", path.display(), n + 2);
        out.push((
            field(0).parse().with_context(bad)?,
            field(1),
            field(2).parse::<f64>().with_context(bad)?,
            field(3).parse().with_context(bad)?,
        ));
    }
    Ok(out)
}

/// The rows of a `metrics.csv`, column name to value (NaN where empty).
pub fn read_metrics(path: &Path) -> Result<Vec<std::collections::BTreeMap<String, f64>>> {
    let mut r = csv::Reader::from_path(path).with_context(|| format!("reading {}", path.display()))?;
    let header: Vec<String> = r.headers()?.iter().map(str::to_string).collect();
    let mut rows = Vec::new();
    for (n, rec) in r.records().enumerate() {
        let rec = rec.with_context(|| format!("{}: row {}", path.display(), n + 2))?;
        let mut row = std::collections::BTreeMap::new();
        for (name, v) in header.iter().zip(rec.iter()) {
            let value = if v.is_empty() {
                f64::NAN
            } else {
                v.parse::<f64>().with_context(|| {
                    format!("{}: row {}, column `{name}`: `{v}` is not a number", path.display(), n + 2)
                })?
            };
            row.insert(name.clone(), value);
        }
        rows.push(row);
    }
    Ok(rows)
}

/// Writes `bytes` to `path` through a synced temporary file and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    use std::io::Write;
    let tmp = path.with_extension("tmp");
    let mut f = std::fs::File::create(&tmp).with_context(|| format!("writing {}", tmp.display()))?;
    f.write_all(bytes)?;
    f.sync_all()?;
    std::fs::rename(&tmp, path).with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))?;
    Ok(())
}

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
    let make = scenario::env_factory(s);
    Ok(Trainer::new(s.algorithm.clone(), s.run.clone(), &make)?)
}

/// Trains the run in `dir` until `run.iterations` are done or `stop` is raised, writing a
/// checkpoint and a metrics row after every iteration. With an existing checkpoint it
/// resumes from the newest one. `on_iteration` sees every report (progress display).
pub fn train(
    dir: &RunDir,
    stop: &AtomicBool,
    on_iteration: &mut dyn FnMut(&IterationReport, &Trainer),
) -> Result<TrainOutcome> {
    let (s, _) = dir.scenario()?;
    let resolved = s.to_toml();
    let mut trainer = trainer_for(&s)?;
    let fresh = match dir.latest_checkpoint()? {
        Some(p) => {
            let loaded = checkpoint::load(&p)?;
            trainer.restore(&loaded).with_context(|| format!("restoring {}", p.display()))?;
            dir.truncate_metrics(trainer.iteration)?;
            false
        }
        None => true,
    };
    let scenario_file = dir.path.join("scenario.toml");
    let mut curriculum = Curriculum::of(&trainer);
    curriculum.enter(&scenario_file, &s, &mut trainer)?;
    if fresh {
        trainer.save(&dir.checkpoint_path(0), &resolved)?;
    }
    let mut reports = Vec::new();
    let mut interrupted = false;
    while trainer.iteration < s.run.iterations {
        match trainer.iterate(stop)? {
            Some(report) => {
                let trained_in = curriculum.stage;
                if curriculum.after_iteration(&s, &report, trainer.iteration) {
                    curriculum.enter(&scenario_file, &s, &mut trainer)?;
                    eprintln!("curriculum: iteration {} moves to {}", trainer.iteration, curriculum.label(&s));
                }
                curriculum.store(&s, &mut trainer);
                trainer.save(&dir.checkpoint_path(trainer.iteration), &resolved)?;
                dir.append_metrics(&report, trained_in)?;
                dir.append_eval_metrics(&report)?;
                dir.write_metrics_mcap()?;
                dir.prune(s.run.keep_checkpoints)?;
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
    Ok(TrainOutcome {
        iteration: trainer.iteration,
        interrupted,
        reports,
        checkpoint: dir.checkpoint_path(trainer.iteration),
    })
}

/// Loads the trainer of a checkpoint file or of a run directory's newest checkpoint.
pub fn load_trainer(target: &Path) -> Result<(Trainer, PathBuf)> {
    let (trainer, _, ckpt) = load_run(target)?;
    Ok((trainer, ckpt))
}

/// Like [`load_trainer`], also returning the checkpoint's embedded scenario.
pub fn load_run(target: &Path) -> Result<(Trainer, scenario::Scenario, PathBuf)> {
    let ckpt = if target.is_dir() {
        RunDir::open(target)?.latest_checkpoint()?.with_context(|| format!("{} has no checkpoint", target.display()))?
    } else {
        target.to_path_buf()
    };
    let loaded = checkpoint::load(&ckpt)?;
    let origin = ckpt.with_file_name(format!(
        "{} (embedded scenario)",
        ckpt.file_name().and_then(|n| n.to_str()).unwrap_or("checkpoint")
    ));
    let s = scenario::parse(&origin, &loaded.meta.scenario)?;
    let mut trainer = trainer_for(&s)?;
    trainer.restore(&loaded).with_context(|| format!("restoring {}", ckpt.display()))?;
    // Evaluate and record in the env settings of the curriculum stage the checkpoint is in.
    let curriculum = Curriculum::of(&trainer);
    curriculum.enter(&origin, &s, &mut trainer)?;
    let staged = if s.curriculum.is_empty() { s } else { scenario::stage_scenario(&origin, &s, curriculum.stage)? };
    Ok((trainer, staged, ckpt))
}
