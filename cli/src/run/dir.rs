//! The run directory itself: creating and opening it, its checkpoints (the newest kept,
//! damaged ones set aside, the best one) and the copies of the files a scenario names.

use super::{
    best::BestEvaluations,
    lock::RunLock,
    records::{BEST_CHECKPOINT, EVAL_METRICS_FILE, METRICS_FILE, TRAIN_METRICS_FILE},
};
use crate::scenario::{self, Scenario};
use anyhow::{Context, Result, bail};
use macrpo_core::checkpoint::{self};
use macrpo_env::{FieldError, PathUse};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// A run directory.
#[derive(Debug, Clone)]
pub struct RunDir {
    /// Its path.
    pub path: PathBuf,
    /// This process's exclusive right to write it ([`RunDir::create`], [`RunDir::open_writer`]);
    /// `None` for a reader ([`RunDir::open`]).
    pub(super) lock: Option<Arc<RunLock>>,
}

impl RunDir {
    /// Creates a new run directory for `s` (under `output.dir`, named `output.name` or the
    /// scenario name with a timestamp) and writes the resolved scenario into it. The files the
    /// env settings name (hooks) are copied into the directory and the scenario names the
    /// copies, relative to it, so a run directory moved elsewhere still loads. The directory's
    /// lock is taken first (another `train` writing it is an error naming that process) and held
    /// by the value returned.
    pub fn create(s: &Scenario, explicit: Option<&Path>) -> Result<Self> {
        let path = match explicit {
            Some(p) => p.to_path_buf(),
            None => {
                let name = if !s.output.name.is_empty() {
                    s.output.name.clone()
                } else {
                    let stamp = std::time::SystemTime::now()
                        .duration_since(std::time::UNIX_EPOCH)
                        .map(|d| d.as_secs())
                        .unwrap_or(0);
                    let base = if s.name.is_empty() { "run" } else { &s.name };
                    format!("{base}-{stamp}")
                };
                Path::new(&s.output.dir).join(name)
            }
        };
        // A directory whose run never wrote a checkpoint nor a row (its envs could not be made,
        // say) holds nothing of a run: it is started again.
        let holds_run = |p: &Path| {
            p.join("scenario.toml").exists()
                && (std::fs::read_dir(p.join("checkpoints")).is_ok_and(|mut d| d.next().is_some())
                    || super::records::metric_rows(p) > 0
                    || !p.join("checkpoints").is_dir())
        };
        let already = |p: &Path| {
            anyhow::anyhow!(
                "{} already holds a run; continue it with `macrpo train --resume {}` or pick another directory",
                p.display(),
                p.display()
            )
        };
        if holds_run(&path) {
            return Err(already(&path));
        }
        std::fs::create_dir_all(&path).with_context(|| format!("creating {}", path.display()))?;
        let lock = RunLock::acquire(&path)?;
        // Another `train --out` of the same directory may have written its run meanwhile.
        if holds_run(&path) {
            return Err(already(&path));
        }
        std::fs::create_dir_all(path.join("checkpoints")).with_context(|| format!("creating {}", path.display()))?;
        let moved = copy_scenario_files(s, &path)?;
        write_atomic(&path.join("scenario.toml"), moved.to_toml().as_bytes())?;
        Ok(RunDir { path, lock: Some(Arc::new(lock)) })
    }

    /// Opens an existing run directory to read it (`eval`, `record`, `plot`): no lock, since
    /// every file a writer changes is replaced whole or appended by synced lines.
    pub fn open(path: &Path) -> Result<Self> {
        if !path.join("scenario.toml").is_file() {
            bail!("{} is not a run directory (no scenario.toml in it)", path.display());
        }
        Ok(RunDir { path: path.to_path_buf(), lock: None })
    }

    /// Opens an existing run directory to write it (a resumed `train`), holding its lock;
    /// another process holding it is an error naming that process.
    pub fn open_writer(path: &Path) -> Result<Self> {
        let mut dir = RunDir::open(path)?;
        dir.lock = Some(Arc::new(RunLock::acquire(path)?));
        Ok(dir)
    }

    /// The lock of a directory this process writes: the one it holds, or taken now.
    pub(super) fn writer_lock(&self) -> Result<Arc<RunLock>> {
        match &self.lock {
            Some(lock) => Ok(lock.clone()),
            None => Ok(Arc::new(RunLock::acquire(&self.path)?)),
        }
    }

    /// The run's resolved scenario.
    pub fn scenario(&self) -> Result<(Scenario, String)> {
        let file = self.path.join("scenario.toml");
        let text = std::fs::read_to_string(&file).with_context(|| format!("reading {}", file.display()))?;
        let text = scenario::upgrade_resolved(&text);
        Ok((scenario::parse(&file, &text)?, text))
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

    /// The newest checkpoint file (loadable or not).
    pub fn latest_checkpoint(&self) -> Result<Option<PathBuf>> {
        Ok(self.checkpoints()?.pop().map(|(_, p)| p))
    }

    /// The newest checkpoint that loads, newest first. Every newer one that does not load is
    /// renamed to `<name>.damaged` (kept, out of the way) with a warning saying why. `Ok(None)`:
    /// the directory has no checkpoint file at all; a directory whose checkpoints are all
    /// damaged is an error that lists them.
    pub fn usable_checkpoint(&self) -> Result<Option<checkpoint::Loaded>> {
        let all = self.checkpoints()?;
        if all.is_empty() {
            return Ok(None);
        }
        let mut damaged: Vec<(PathBuf, String)> = Vec::new();
        for (_, p) in all.iter().rev() {
            // A file that cannot be read at all (permissions, a failing disk) is not set aside
            // as damaged: that is an error to fix, not a checkpoint to skip.
            std::fs::File::open(p).with_context(|| format!("reading {}", p.display()))?;
            match checkpoint::load(p) {
                Ok(loaded) => {
                    for (bad, why) in &damaged {
                        set_aside(bad, why)?;
                    }
                    return Ok(Some(loaded));
                }
                Err(e) => damaged.push((p.clone(), e.to_string())),
            }
        }
        let list: Vec<String> = damaged.iter().map(|(_, why)| format!("  {why}")).collect();
        bail!(
            "no checkpoint in {} loads ({} found, all damaged):\n{}",
            self.path.join("checkpoints").display(),
            damaged.len(),
            list.join("\n")
        )
    }

    /// Removes all but the newest `keep` checkpoints. Called only after the newest one was
    /// read back, so the newest loadable checkpoint is never removed.
    pub(super) fn prune(&self, keep: usize) -> Result<()> {
        let all = self.checkpoints()?;
        if all.len() > keep {
            for (_, p) in &all[..all.len() - keep] {
                std::fs::remove_file(p).with_context(|| format!("removing {}", p.display()))?;
            }
        }
        Ok(())
    }

    /// The checkpoint of the best evaluation so far, kept beside the newest ones and never
    /// pruned: `checkpoints/best.safetensors`.
    pub fn best_checkpoint_path(&self) -> PathBuf {
        self.path.join("checkpoints").join(BEST_CHECKPOINT)
    }

    /// Keeps [`RunDir::best_checkpoint_path`] a copy of the checkpoint of the iteration whose
    /// evaluation mean is the highest among those of the newest evaluated row's curriculum stage
    /// at that stage's own settings (scores of different stages are not comparable, nor are
    /// those evaluated part of the way through a stage's ramp; the first of equal scores wins), as
    /// `best` has tracked it over the metrics rows. `known`: the iteration the file holds, if
    /// this process has seen it (None: read it from the file). Does nothing before any
    /// evaluation.
    pub(super) fn keep_best(&self, best: &BestEvaluations, known: &mut Option<usize>) -> Result<()> {
        let Some((score, iteration)) = best.current() else { return Ok(()) };
        let path = self.best_checkpoint_path();
        if known.is_none() && path.is_file() {
            *known = checkpoint::load(&path).ok().map(|l| l.meta.iteration);
        }
        if *known == Some(iteration) {
            return Ok(());
        }
        let source = self.checkpoint_path(iteration);
        if !source.is_file() {
            eprintln!(
                "warning: the best evaluation by {} ({score:.3} at iteration {iteration}) has no checkpoint left; {} stays {}",
                best.rule().label(),
                path.display(),
                known.map_or("absent".to_string(), |k| format!("at iteration {k}"))
            );
            return Ok(());
        }
        let bytes = std::fs::read(&source).with_context(|| format!("reading {}", source.display()))?;
        write_atomic(&path, &bytes).with_context(|| format!("keeping the best checkpoint as {}", path.display()))?;
        *known = Some(iteration);
        Ok(())
    }

    /// Path of the metrics file.
    pub fn metrics_path(&self) -> PathBuf {
        self.path.join(METRICS_FILE)
    }

    /// Path of the env's evaluation metrics, one row per (iteration, metric):
    /// `iteration,name,mean,episodes` (e.g. the left turn's success rate).
    pub fn eval_metrics_path(&self) -> PathBuf {
        self.path.join(EVAL_METRICS_FILE)
    }

    /// `train_metrics.csv`: the env's metrics over each iteration's training episodes.
    pub fn train_metrics_path(&self) -> PathBuf {
        self.path.join(TRAIN_METRICS_FILE)
    }
}

/// Renames a checkpoint that does not load to `<name>.damaged` (`.damaged.2`, ... when that
/// exists), saying so.
fn set_aside(path: &Path, why: &str) -> Result<()> {
    let aside = aside_name(path);
    std::fs::rename(path, &aside).with_context(|| format!("moving {} aside", path.display()))?;
    eprintln!("warning: {why}; it is kept as {} and the run resumes from an older checkpoint", aside.display());
    Ok(())
}

/// `<path>.damaged`, or the first of `<path>.damaged.2`, `.3`, ... that does not exist yet.
pub(super) fn aside_name(path: &Path) -> PathBuf {
    let mut k = 1;
    loop {
        let mut name = path.as_os_str().to_owned();
        name.push(if k == 1 { ".damaged".to_string() } else { format!(".damaged.{k}") });
        let candidate = PathBuf::from(name);
        if !candidate.exists() {
            return candidate;
        }
        k += 1;
    }
}

/// Files set aside as damaged in `dir` (checkpoints or metrics).
pub fn damaged_files(dir: &Path) -> usize {
    std::fs::read_dir(dir).map_or(0, |entries| {
        entries.filter_map(|e| e.ok()).filter(|e| e.file_name().to_string_lossy().contains(".damaged")).count()
    })
}

/// `s` as it reads from a run directory `dir`: every file it names is copied into `dir` (a
/// relative path inside the scenario's directory keeps its place, e.g. `hooks/x.py`; any other
/// goes to `files/`, under a name of its own) and named relative to `dir`; directories and
/// referenced files (which name others relative to themselves) become absolute paths.
fn copy_scenario_files(s: &Scenario, dir: &Path) -> Result<Scenario> {
    let mut moved = s.clone();
    let table = s.env.kind().table;
    let mut failure: Option<anyhow::Error> = None;
    let mut copied: Vec<(PathBuf, PathBuf)> = Vec::new();
    let mut copy = |field: &str, use_: PathUse, p: &mut PathBuf| -> std::result::Result<(), FieldError> {
        let source = s.base_dir.join(&*p);
        if matches!(use_, PathUse::Directory | PathUse::Referenced) {
            *p = source;
            return Ok(());
        }
        let inside = p.components().all(|c| matches!(c, std::path::Component::Normal(_)));
        let target = match copied.iter().find(|(from, _)| *from == source) {
            Some((_, to)) => to.clone(),
            None if inside => p.clone(),
            None => {
                let name = source.file_name().map_or_else(|| "hook".into(), |n| n.to_string_lossy().into_owned());
                let mut target = Path::new("files").join(&name);
                let mut k = 1;
                while copied.iter().any(|(_, to)| *to == target) {
                    k += 1;
                    target = Path::new("files").join(format!("{k}-{name}"));
                }
                target
            }
        };
        let dest = dir.join(&target);
        let same =
            std::fs::canonicalize(&source).ok().zip(std::fs::canonicalize(&dest).ok()).is_some_and(|(a, b)| a == b);
        if !same {
            let result =
                dest.parent().map_or(Ok(()), std::fs::create_dir_all).and_then(|_| std::fs::copy(&source, &dest));
            if let Err(e) = result {
                failure = Some(anyhow::anyhow!(
                    "copying `env.{table}.{field}` ({}) into the run directory as {}: {e}",
                    source.display(),
                    dest.display()
                ));
                return Err(FieldError::new(field, "could not be copied"));
            }
        }
        copied.push((source, target.clone()));
        *p = target;
        Ok(())
    };
    if let Err(e) = moved.env.visit_paths(&mut copy) {
        return Err(failure.unwrap_or_else(|| anyhow::anyhow!("{}", e.within(&format!("env.{table}")))));
    }
    moved.base_dir = dir.to_path_buf();
    Ok(moved)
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
