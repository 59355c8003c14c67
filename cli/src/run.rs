//! Run directories: the resolved scenario, the metrics CSV, and checkpoints; the training loop
//! that ties them together and resumes.
//!
//! ```text
//! runs/NAME/
//!   scenario.toml                    resolved scenario (every default written out)
//!   metrics.csv                      one row per iteration
//!   checkpoints/iter-000012.safetensors   the newest `output.keep_checkpoints` checkpoints
//!   hooks/...                        copies of the files the scenario names
//! ```

use crate::scenario::{self, Scenario};
use anyhow::{Context, Result, bail};
use macrpo_core::checkpoint::{self, CurriculumState};
use macrpo_core::groups::GroupPlan;
use macrpo_core::ppo::Learner;
use macrpo_core::{EvalPolicy, EvalReport, IterationReport, Trainer};
use macrpo_env::{FieldError, MultiAgentEnv, PathUse};
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

/// Columns of `metrics.csv`. The `*_s` columns are wall-clock times; every other column is a
/// deterministic function of the scenario, the seed and the thread counts.
pub const METRIC_COLUMNS: [&str; 25] = [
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
    "discarded_episodes",
    "skipped_steps",
    "explained_variance",
];

/// How often training rewrites `metrics.mcap` (wall clock; and always when it stops). Each
/// rewrite converts the whole table, which grows with the run, so it is not done every
/// iteration: after 6,000 of the navigation scenario's short iterations, the rewrite and the
/// rest of the bookkeeping took longer than the iteration's learning (BENCHMARKS.md, "Run
/// bookkeeping").
pub const METRICS_MCAP_REFRESH: std::time::Duration = std::time::Duration::from_secs(30);

/// The file name of the metrics table.
pub const METRICS_FILE: &str = "metrics.csv";
/// File name, in `checkpoints/`, of the checkpoint of the best evaluation so far.
pub const BEST_CHECKPOINT: &str = "best.safetensors";
/// The file name of the env's evaluation metrics.
pub const EVAL_METRICS_FILE: &str = "eval_metrics.csv";
/// Columns of `eval_metrics.csv` (and of `train_metrics.csv`).
pub const EVAL_METRIC_COLUMNS: [&str; 4] = ["iteration", "name", "mean", "episodes"];
/// The file name of the env's metrics over each iteration's training episodes (sampled
/// actions; the episodes that ended inside the rollout), beside `eval_metrics.csv`'s
/// deterministic evaluation: where the two part, the evaluated policy is not the trained one.
pub const TRAIN_METRICS_FILE: &str = "train_metrics.csv";
/// The per-iteration record files, in the order [`RunDir::rows_of`] returns their rows.
const RECORD_FILES: [&str; 3] = [METRICS_FILE, EVAL_METRICS_FILE, TRAIN_METRICS_FILE];

/// The columns of record file `name`: `metrics.csv`'s wide ones, or the long
/// `iteration,name,mean,episodes` of the env-metric files.
fn record_columns(name: &str) -> &'static [&'static str] {
    if name == METRICS_FILE { &METRIC_COLUMNS } else { &EVAL_METRIC_COLUMNS }
}

/// A run directory.
#[derive(Debug, Clone)]
pub struct RunDir {
    /// Its path.
    pub path: PathBuf,
}

impl RunDir {
    /// Creates a new run directory for `s` (under `output.dir`, named `output.name` or the
    /// scenario name with a timestamp) and writes the resolved scenario into it. The files the
    /// env settings name (hooks) are copied into the directory and the scenario names the
    /// copies, relative to it, so a run directory moved elsewhere still loads.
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
        if path.join("scenario.toml").exists() {
            bail!(
                "{} already holds a run; continue it with `macrpo train --resume {}` or pick another directory",
                path.display(),
                path.display()
            );
        }
        std::fs::create_dir_all(path.join("checkpoints")).with_context(|| format!("creating {}", path.display()))?;
        let moved = copy_scenario_files(s, &path)?;
        write_atomic(&path.join("scenario.toml"), moved.to_toml().as_bytes())?;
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
    fn prune(&self, keep: usize) -> Result<()> {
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
    fn keep_best(&self, best: &BestEvaluations, known: &mut Option<usize>) -> Result<()> {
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
                "warning: the best evaluation ({score:.3} at iteration {iteration}) has no checkpoint left; {} stays {}",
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
fn aside_name(path: &Path) -> PathBuf {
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

/// The best evaluation of each curriculum stage over a run's metrics rows, kept up to date one
/// row at a time, so that an iteration does not parse the whole table again (it grows with the
/// run: at 6,000 iterations that cost more than the iteration's own compute). Only evaluations
/// on a stage's own settings count: those made part of the way through its ramp
/// (`Stage::ramp_iterations`) ran on settings between the previous stage's and its own, often
/// easier ones, and would keep a checkpoint of the ramp as the stage's best.
#[derive(Debug, Default)]
struct BestEvaluations {
    /// (stage, best mean, its iteration) of each stage seen, the first of equal means kept.
    stages: Vec<(f64, f64, usize)>,
    /// The stage of the newest evaluated row.
    newest_stage: Option<f64>,
    /// Each stage's ramp, in iterations, by stage index (none: no ramps).
    ramps: Vec<usize>,
    /// (stage, the iteration of its first row) of each stage seen.
    first_rows: Vec<(f64, usize)>,
}

impl BestEvaluations {
    /// From metrics CSV text (header and rows) and each curriculum stage's ramp in iterations.
    fn of(records: &str, origin: &Path, ramps: &[usize]) -> Result<Self> {
        let mut best = Self { ramps: ramps.to_vec(), ..Self::default() };
        for row in parse_metrics(records.as_bytes(), origin)? {
            best.add(&row);
        }
        Ok(best)
    }

    /// Takes in the next row; rows without an evaluation, and those evaluated part of the way
    /// through their stage's ramp, change no best score.
    fn add(&mut self, row: &std::collections::BTreeMap<String, f64>) {
        let col = |k: &str| row.get(k).copied().unwrap_or(f64::NAN);
        // Runs from before the `stage` column have one stage.
        let stage = Some(col("stage")).filter(|v| v.is_finite()).unwrap_or(0.0);
        let iteration = col("iteration") as usize;
        let first = match self.first_rows.iter().find(|(s, _)| *s == stage) {
            Some(&(_, first)) => first,
            None => {
                self.first_rows.push((stage, iteration));
                iteration
            }
        };
        let evaluated = col("eval_episodes") > 0.0;
        if !evaluated {
            return;
        }
        self.newest_stage = Some(stage);
        // A stage entered after iteration `first - 1` trains iteration i at `Stage::ramp_fraction`
        // (i - first + 1) / ramp: its own settings from i = first - 1 + ramp on.
        let ramp = self.ramps.get(stage as usize).copied().unwrap_or(0);
        let score = col("eval_mean");
        if !score.is_finite() || iteration < scenario::first_iteration_on_own_settings(first, ramp) {
            return;
        }
        match self.stages.iter_mut().find(|(s, _, _)| *s == stage) {
            Some(entry) if score > entry.1 => *entry = (stage, score, iteration),
            Some(_) => {}
            None => self.stages.push((stage, score, iteration)),
        }
    }

    /// The best (mean, iteration) of the newest evaluated row's stage.
    fn current(&self) -> Option<(f64, usize)> {
        let stage = self.newest_stage?;
        self.stages.iter().find(|(s, _, _)| *s == stage).map(|&(_, score, iteration)| (score, iteration))
    }
}

/// One CSV record as a line (quoted where needed, ending in a newline).
fn csv_line<I: AsRef<[u8]>>(fields: impl IntoIterator<Item = I>) -> Result<String> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(fields)?;
    let bytes = w.into_inner().map_err(|e| anyhow::anyhow!("writing a CSV row: {e}"))?;
    Ok(String::from_utf8(bytes)?)
}

/// Appends `text` to `path` and syncs it to disk.
fn append_synced(path: &Path, text: &str) -> Result<()> {
    use std::io::Write;
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .with_context(|| format!("opening {}", path.display()))?;
    f.write_all(text.as_bytes()).with_context(|| format!("writing {}", path.display()))?;
    f.sync_data().with_context(|| format!("syncing {}", path.display()))?;
    Ok(())
}

/// The header and the rows of CSV `text` whose first column (an iteration) is at most
/// `iteration`, and whether rows after it were dropped.
fn rows_up_to(text: &str, iteration: usize) -> (String, bool) {
    let mut kept = String::new();
    let mut dropped = false;
    for (n, line) in text.split_inclusive('\n').enumerate() {
        let it = line.split(',').next().and_then(|v| v.trim_end().parse::<usize>().ok());
        match it {
            Some(i) if n > 0 && i > iteration => dropped = true,
            _ => kept.push_str(line),
        }
    }
    (kept, dropped)
}

/// What is wrong with `found` (a record file as read, rows after the checkpoint's iteration
/// `k` dropped) against `want` (the checkpoint's copy): `None` when they are equal, or when
/// `found` lacks exactly the rows of iteration `k` (or is empty after iteration 0), as a kill
/// between writing the checkpoint and appending its rows leaves it.
fn damage(found: &str, want: &str, k: usize) -> Option<String> {
    let benign = found == want || if k == 0 { found.is_empty() } else { found == rows_up_to(want, k - 1).0 };
    if benign {
        return None;
    }
    let (mut f, mut w) = (found.split_inclusive('\n'), want.split_inclusive('\n'));
    for row in 0.. {
        match (f.next(), w.next()) {
            (Some(a), Some(b)) if a == b => {}
            (None, _) if row == 0 => return Some("it is empty".into()),
            (Some(a), Some(_)) if row == 0 => {
                let a = a.trim_end();
                let shown: String = a.chars().take(40).collect();
                let more = if shown.len() < a.len() { "..." } else { "" };
                return Some(format!("its first line `{shown}{more}` is not the header"));
            }
            (Some(a), Some(b)) if !a.ends_with('\n') && b.starts_with(a) => {
                return Some(format!("it is cut short inside line {}", row + 1));
            }
            (Some(_), Some(_)) => return Some(format!("line {} differs from the checkpoint's copy", row + 1)),
            (Some(_), None) => return Some(format!("it has lines after line {row} that no iteration wrote")),
            (None, _) => return Some(format!("it ends after line {row}")),
        }
    }
    None
}

/// Checks a record file of a run resumed from a checkpoint that kept no copy of it (written
/// by a version before records): the header, a last line that is not cut short, and for
/// `metrics.csv` one row per iteration `1..=iteration` in order.
fn check_legacy_record(name: &str, text: &str, header: &[&str], iteration: usize) -> std::result::Result<(), String> {
    let mut lines = text.lines();
    let first = lines.next().unwrap_or("");
    if !first.starts_with("iteration,") {
        return Err(if text.is_empty() { "it is empty".into() } else { format!("its header `{first}` is missing") });
    }
    // Every row a writer finished ends its line: a last line without one was cut short, even
    // where what is left of it still has every field (a number cut in its digits).
    if !text.ends_with('\n') {
        return Err(format!("its last line `{}` is cut short", text.lines().last().unwrap_or("")));
    }
    if name == METRICS_FILE {
        let columns: Vec<&str> = first.split(',').collect();
        if let Some(unknown) = columns.iter().find(|c| !header.contains(c)) {
            return Err(format!("its header names an unknown column `{unknown}`"));
        }
        let mut expected = 1;
        for (n, line) in lines.enumerate() {
            let it = line.split(',').next().and_then(|v| v.parse::<usize>().ok());
            if it != Some(expected) || line.split(',').count() != columns.len() {
                return Err(format!("line {} is not the complete row of iteration {expected}", n + 2));
            }
            expected += 1;
        }
        if expected != iteration + 1 {
            return Err(format!(
                "it ends with iteration {} but the checkpoint is after iteration {iteration}",
                expected - 1
            ));
        }
    }
    Ok(())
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
        let trains = read_eval_metrics(&self.train_metrics_path())?;
        let bytes = crate::record::metrics_mcap(&rows, &evals, &trains)?;
        write_atomic(&self.metrics_mcap_path(), &bytes)
    }

    /// Makes `metrics.csv` and `eval_metrics.csv` agree with the checkpoint `trainer` was
    /// restored from (`checkpoint`): rows after its iteration are dropped (their work is
    /// redone), and a file that is missing rows, cut short, emptied or otherwise changed is
    /// rewritten from the checkpoint's copy, the damaged one kept beside it as
    /// `<name>.damaged`. A checkpoint from before copies were kept adopts the files after
    /// checking them; a damaged one then stops the resume, saying what is wrong. Returns false
    /// (and changes nothing) when such a checkpoint's `metrics.csv` ends one iteration before
    /// it (that version appended the row after the checkpoint, and was killed in between):
    /// the run must resume from the checkpoint before.
    fn reconcile_records(&self, trainer: &mut Trainer, checkpoint: &Path) -> Result<bool> {
        let k = trainer.iteration;
        if k > 0 && !trainer.records.contains_key(METRICS_FILE) {
            let text = std::fs::read_to_string(self.metrics_path()).map(|t| rows_up_to(&t, k).0).unwrap_or_default();
            if check_legacy_record(METRICS_FILE, &text, &METRIC_COLUMNS, k - 1).is_ok() {
                return Ok(false);
            }
        }
        for name in RECORD_FILES {
            let (header, long) = (record_columns(name), name != METRICS_FILE);
            let path = self.path.join(name);
            let found = match std::fs::read_to_string(&path) {
                Ok(t) => Some(t),
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
                Err(e) => return Err(e).with_context(|| format!("reading {}", path.display())),
            };
            match trainer.records.get(name) {
                Some(want) => {
                    let missing = found.is_none();
                    let found = found.unwrap_or_default();
                    if found == *want {
                        continue;
                    }
                    let (kept, _) = rows_up_to(&found, k);
                    let what = match damage(&kept, want, k) {
                        Some(_) if missing => Some("it is missing".to_string()),
                        what => what,
                    };
                    if let Some(what) = what {
                        let aside = aside_name(&path);
                        if !found.is_empty() {
                            std::fs::write(&aside, &found).with_context(|| format!("writing {}", aside.display()))?;
                        }
                        let kept_as = if found.is_empty() {
                            String::new()
                        } else {
                            format!(", the damaged file kept as {}", aside.display())
                        };
                        eprintln!(
                            "warning: {} was damaged ({what}); rewritten from checkpoint {}{kept_as}",
                            path.display(),
                            checkpoint.display()
                        );
                    }
                    write_atomic(&path, want.as_bytes())?;
                }
                None => {
                    let text = match found {
                        Some(t) => rows_up_to(&t, k).0,
                        None if k == 0 || long => csv_line(header)?,
                        None => String::new(),
                    };
                    let text = if text.is_empty() && long { csv_line(header)? } else { text };
                    if let Err(what) = check_legacy_record(name, &text, header, k) {
                        bail!(
                            "cannot resume {}: {} is damaged ({what}), and checkpoint {} was written by a version that \
                             kept no copy of it to repair it from; restore the file, or start a new run",
                            self.path.display(),
                            path.display(),
                            checkpoint.display()
                        );
                    }
                    write_atomic(&path, text.as_bytes())?;
                    trainer.records.insert(name.to_string(), text);
                }
            }
        }
        Ok(true)
    }

    /// The rows an iteration adds to `metrics.csv`, `eval_metrics.csv` and `train_metrics.csv`
    /// ([`RECORD_FILES`]), in the columns of the run's header (a run begun by an older version
    /// keeps its own columns).
    fn rows_of(&self, trainer: &Trainer, r: &IterationReport, stage: usize) -> Result<[String; 3]> {
        let header = trainer.records.get(METRICS_FILE).and_then(|t| t.lines().next()).unwrap_or("");
        let values = metric_values(r, stage);
        let fields = header
            .split(',')
            .map(|c| values.iter().find(|(name, _)| *name == c).map_or_else(String::new, |(_, v)| format!("{v}")));
        let metrics = csv_line(fields)?;
        let long_rows = |means: &[(String, f64, usize)]| -> Result<String> {
            let mut text = String::new();
            for (name, mean, episodes) in means {
                text.push_str(&csv_line([
                    r.iteration.to_string(),
                    name.clone(),
                    format!("{mean}"),
                    episodes.to_string(),
                ])?);
            }
            Ok(text)
        };
        let eval = long_rows(r.eval.as_ref().map_or(&[][..], |e| &e.metrics))?;
        let train = long_rows(&r.train_metrics)?;
        Ok([metrics, eval, train])
    }
}

/// The numbers of an iteration's `metrics.csv` row, by column.
fn metric_values(r: &IterationReport, stage: usize) -> Vec<(&'static str, f64)> {
    let e = r.eval.clone().unwrap_or_default();
    let (em, es, emin, emax) =
        if r.eval.is_some() { (e.mean, e.std, e.min, e.max) } else { (f64::NAN, f64::NAN, f64::NAN, f64::NAN) };
    let u = &r.update;
    let values = [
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
        r.discarded_episodes as f64,
        r.update.skipped_steps() as f64,
        r.explained_variance,
    ];
    METRIC_COLUMNS.into_iter().zip(values).collect()
}

/// A scenario's curriculum rules applied to a run's position in it ([`CurriculumState`], kept
/// in the checkpoints).
#[derive(Debug)]
pub struct Curriculum<'a> {
    /// The scenario whose `[[curriculum]]` stages these are.
    pub scenario: &'a Scenario,
    /// The file the stages' errors name.
    pub file: &'a Path,
}

impl Curriculum<'_> {
    /// "stage 2/3 comfort" (empty with no curriculum).
    pub fn label(&self, state: &CurriculumState) -> String {
        match self.scenario.curriculum.get(state.stage) {
            Some(st) => format!("stage {}/{} {}", state.stage + 1, self.scenario.curriculum.len(), st.name),
            None => String::new(),
        }
    }

    /// The scenario training iteration `iteration` (counted from 1) runs in, the run being at
    /// `state`: its stage's settings, part of the way through the stage's ramp.
    pub fn settings(&self, state: &CurriculumState, iteration: usize) -> Result<Scenario> {
        let Some(stage) = self.scenario.curriculum.get(state.stage) else {
            return Ok(self.scenario.clone());
        };
        let fraction = stage.ramp_fraction(state.since_iteration, iteration);
        Ok(scenario::ramped_stage_scenario(self.file, self.scenario, state.stage, fraction)?)
    }

    /// Whether the settings of iteration `iteration + 1` differ from those of `iteration`
    /// (the stage is ramping its values).
    pub fn ramps_after(&self, state: &CurriculumState, iteration: usize) -> bool {
        self.scenario
            .curriculum
            .get(state.stage)
            .is_some_and(|stage| stage.ramp_fraction(state.since_iteration, iteration) < 1.0)
    }

    /// Gives `trainer` the envs of the iteration it trains next, in its current stage.
    pub fn enter(&self, trainer: &mut Trainer) -> Result<()> {
        if self.scenario.curriculum.is_empty() {
            return Ok(());
        }
        let staged = self.settings(&trainer.curriculum, trainer.iteration + 1)?;
        let make = staged.env_factory()?;
        trainer
            .replace_envs(&*make)
            .with_context(|| format!("entering curriculum {}", self.label(&trainer.curriculum)))?;
        Ok(())
    }

    /// Checks every stage before training: its settings parse (the scenario parser already
    /// did, naming the stage) and its env has the agents, groups and spaces of the run's, so
    /// that no stage fails hours into a run. Builds one env per stage that changes env
    /// settings.
    pub fn check_stages(&self, run: &macrpo_env::EnvSpec, plan: &GroupPlan) -> Result<()> {
        for (k, stage) in self.scenario.curriculum.iter().enumerate() {
            if stage.set.is_empty() {
                continue;
            }
            let state = CurriculumState { stage: k, ..Default::default() };
            let label = self.label(&state);
            let staged = self.settings(&state, usize::MAX)?;
            let env = staged.env_factory()?(0).with_context(|| format!("checking curriculum {label}"))?;
            let spec = env.spec();
            let staged_plan = GroupPlan::resolve(spec, &self.scenario.algorithm)?;
            if spec.agents != run.agents || staged_plan != *plan {
                bail!(
                    "{}: curriculum {label} changes the agents or spaces of env `{}`: it has {}, the run {}",
                    self.file.display(),
                    run.name,
                    staged_plan.describe(&spec.agents),
                    plan.describe(&run.agents)
                );
            }
        }
        Ok(())
    }

    /// Records an iteration's evaluation; true when the stage's promotion rule says to move on
    /// (then `state` already points at the next stage).
    pub fn after_iteration(&self, state: &mut CurriculumState, report: &IterationReport, iteration: usize) -> bool {
        let s = self.scenario;
        let Some(rule) = s.curriculum.get(state.stage).and_then(|st| st.promote.as_ref()) else {
            return false;
        };
        if state.stage + 1 >= s.curriculum.len() {
            return false;
        }
        if let Some(eval) = &report.eval
            && !rule.metric.is_empty()
        {
            let v = if rule.metric == "score" { eval.mean } else { eval.metric(&rule.metric).unwrap_or(f64::NAN) };
            state.recent.push(v);
            let keep = rule.window.max(1);
            if state.recent.len() > keep {
                state.recent.drain(..state.recent.len() - keep);
            }
        }
        let by_time = rule.after_iterations > 0 && iteration - state.since_iteration >= rule.after_iterations;
        let by_metric = !rule.metric.is_empty()
            && state.recent.len() >= rule.window
            && state
                .recent
                .iter()
                .all(|v| rule.at_least.is_none_or(|lo| *v >= lo) && rule.at_most.is_none_or(|hi| *v <= hi));
        if by_time || by_metric {
            state.stage += 1;
            state.since_iteration = iteration;
            state.recent.clear();
            state.label = self.label(state);
            return true;
        }
        false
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
    let file = std::fs::File::open(path).with_context(|| format!("reading {}", path.display()))?;
    parse_metrics(file, path)
}

/// Rows of a run directory's `metrics.csv` (0 without one): the iterations it has recorded.
pub fn metric_rows(run_dir: &Path) -> usize {
    std::fs::read_to_string(run_dir.join(METRICS_FILE)).map_or(0, |t| t.lines().count().saturating_sub(1))
}

/// Rows of metrics CSV text read from `input`; `origin` names it in errors.
fn parse_metrics(input: impl std::io::Read, origin: &Path) -> Result<Vec<std::collections::BTreeMap<String, f64>>> {
    let mut r = csv::Reader::from_reader(input);
    let header: Vec<String> =
        r.headers().with_context(|| format!("reading {}", origin.display()))?.iter().map(str::to_string).collect();
    let mut rows = Vec::new();
    for (n, rec) in r.records().enumerate() {
        let rec = rec.with_context(|| format!("{}: row {}", origin.display(), n + 2))?;
        let mut row = std::collections::BTreeMap::new();
        for (name, v) in header.iter().zip(rec.iter()) {
            let value = if v.is_empty() {
                f64::NAN
            } else {
                v.parse::<f64>().with_context(|| {
                    format!("{}: row {}, column `{name}`: `{v}` is not a number", origin.display(), n + 2)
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
    let make = s.env_factory()?;
    Ok(Trainer::new(s.algorithm.clone(), s.run.clone(), &*make)?)
}

/// Trains the run in `dir` until `run.iterations` are done or `stop` is raised. With a
/// checkpoint it resumes from the newest one that loads (see [`RunDir::usable_checkpoint`]);
/// without one it starts afresh, unless the directory holds metrics of earlier iterations.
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
    let ramps: Vec<usize> = s.curriculum.iter().map(|stage| stage.ramp_iterations).collect();
    let mut best =
        BestEvaluations::of(trainer.records.get(METRICS_FILE).map_or("", String::as_str), &dir.metrics_path(), &ramps)?;
    dir.keep_best(&best, &mut best_at)?;
    let mut mcap_written = std::time::Instant::now();
    // The loop's errors come out after metrics.mcap has caught up with the CSV.
    let mut run = || -> Result<()> {
        while trainer.iteration < s.run.iterations {
            match trainer.iterate(stop)? {
                Some(report) => {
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
                    let header =
                        trainer.records.get(METRICS_FILE).and_then(|t| t.split_inclusive('\n').next()).unwrap_or("");
                    // rows[0] is metrics.csv's (RECORD_FILES[0]).
                    for row in parse_metrics(format!("{header}{}", rows[0]).as_bytes(), &dir.metrics_path())? {
                        best.add(&row);
                    }
                    dir.keep_best(&best, &mut best_at)?;
                    dir.prune(s.output.keep_checkpoints)?;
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
    let written = if reports.is_empty() { Ok(()) } else { dir.write_metrics_mcap() };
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

/// `scenario`'s evaluation with its env driven by the env kind's baseline controller `name`
/// (`macrpo eval --baseline`, e.g. SUMO's `fixed-time`): the same evaluation envs and seeds as
/// training's evaluation, a random policy whose actions the controller ignores.
pub fn evaluate_baseline(scenario: &Scenario, name: &str, episodes: usize) -> Result<EvalReport> {
    let mut s = scenario.clone();
    s.env = s.env.with_baseline(name).map_err(anyhow::Error::msg)?;
    let make = s.env_factory()?;
    let mut envs = macrpo_core::trainer::eval_envs(&s.run, &*make)?;
    Ok(macrpo_core::trainer::evaluate_random(&mut envs, &s.algorithm, episodes, s.run.seed)?)
}

/// `scenario`'s untrained policy (the networks a new run of it starts from) played on `envs`
/// (its evaluation envs) from the seeds training evaluates on: what `macrpo eval --untrained`
/// compares a trained policy with.
pub fn evaluate_untrained(
    scenario: &Scenario,
    envs: &mut macrpo_env::VecEnv,
    episodes: usize,
    policy: EvalPolicy,
) -> Result<EvalReport> {
    let plan = GroupPlan::resolve(envs.spec(), &scenario.algorithm)?;
    let (learner, _) = macrpo_core::trainer::untrained_learner(&scenario.algorithm, &scenario.run, &plan)?;
    Ok(macrpo_core::trainer::evaluate(envs, &learner, episodes, policy, scenario.run.seed)?)
}

/// A trained policy loaded from a checkpoint alone: the learner, rebuilt from the shapes the
/// checkpoint stores, and the settings of the curriculum stage it was saved in. No env is built
/// until one is asked for.
#[derive(Debug)]
pub struct LoadedRun {
    /// The networks.
    pub learner: Learner,
    /// The checkpoint's scenario in its curriculum stage's settings (paths relative to the run
    /// directory).
    pub scenario: Scenario,
    /// The checkpoint file.
    pub checkpoint: PathBuf,
    /// Iterations the checkpoint had completed.
    pub iteration: usize,
    /// Its curriculum position.
    pub curriculum: CurriculumState,
    /// The env's agent names the networks were trained for, in slot order.
    pub agents: Vec<String>,
}

impl LoadedRun {
    /// The run's evaluation envs (as many as training evaluates on).
    pub fn eval_envs(&self) -> Result<macrpo_env::VecEnv> {
        let make = self.scenario.env_factory()?;
        let envs = macrpo_core::trainer::eval_envs(&self.scenario.run, &*make)?;
        self.check(envs.spec())?;
        Ok(envs)
    }

    /// Plays `episodes` with the env driven by baseline `name` (`macrpo eval RUN --baseline`)
    /// where it takes over, the trained policy everywhere else: a baseline of one group (SUMO's
    /// `sumo-driver` drives the vehicles) leaves the other groups (the signals) to the policy.
    /// Same seeds as [`LoadedRun::evaluate`].
    pub fn evaluate_baseline(&self, name: &str, episodes: usize, policy: EvalPolicy) -> Result<EvalReport> {
        let mut s = self.scenario.clone();
        s.env = s.env.with_baseline(name).map_err(anyhow::Error::msg)?;
        let make = s.env_factory()?;
        let mut envs = macrpo_core::trainer::eval_envs(&s.run, &*make)?;
        self.check(envs.spec())?;
        Ok(macrpo_core::trainer::evaluate(&mut envs, &self.learner, episodes, policy, s.run.seed)?)
    }

    /// Plays `episodes` on `envs` (from [`LoadedRun::eval_envs`]), from the seeds training
    /// evaluates on.
    pub fn evaluate(&self, envs: &mut macrpo_env::VecEnv, episodes: usize, policy: EvalPolicy) -> Result<EvalReport> {
        Ok(macrpo_core::trainer::evaluate(envs, &self.learner, episodes, policy, self.scenario.run.seed)?)
    }

    /// The run's first evaluation env.
    pub fn env(&self) -> Result<Box<dyn MultiAgentEnv>> {
        let make = self.scenario.env_factory()?;
        let env = make(self.scenario.run.envs)?;
        self.check(env.spec())?;
        Ok(env)
    }

    /// The env has the agents, groups and spaces the networks were trained for.
    fn check(&self, spec: &macrpo_env::EnvSpec) -> Result<()> {
        let now = GroupPlan::resolve(spec, &self.scenario.algorithm)?;
        let trained = &self.learner.plan;
        if !now.same_spaces(trained) || spec.num_agents() != self.agents.len() || spec.agents != self.agents {
            bail!(
                "{} was trained for {}; env `{}` now has {}",
                self.checkpoint.display(),
                trained.describe(&self.agents),
                spec.name,
                now.describe(&spec.agents)
            );
        }
        Ok(())
    }
}

/// The checkpoint file `target` names: itself, or a run directory's newest checkpoint.
pub fn checkpoint_of(target: &Path) -> Result<PathBuf> {
    if target.is_dir() {
        RunDir::open(target)?.latest_checkpoint()?.with_context(|| format!("{} has no checkpoint", target.display()))
    } else {
        Ok(target.to_path_buf())
    }
}

/// The name a checkpoint's embedded scenario goes by in messages (`iter-N.safetensors
/// (embedded scenario)`), and the directory its relative paths are relative to: the run
/// directory the checkpoint is in (`DIR/checkpoints/iter-N.safetensors` belongs to `DIR`), else
/// the checkpoint's directory.
fn embedded_origin(ckpt: &Path) -> (PathBuf, PathBuf) {
    let absolute = std::path::absolute(ckpt).unwrap_or_else(|_| ckpt.to_path_buf());
    let parent = absolute.parent().unwrap_or_else(|| Path::new("."));
    let run_dir = match parent.parent() {
        Some(dir) if parent.file_name().is_some_and(|n| n == "checkpoints") && dir.join("scenario.toml").is_file() => {
            dir
        }
        _ => parent,
    };
    let origin = ckpt.with_file_name(format!(
        "{} (embedded scenario)",
        ckpt.file_name().and_then(|n| n.to_str()).unwrap_or("checkpoint")
    ));
    (origin, run_dir.to_path_buf())
}

/// The scenario a checkpoint was trained with, `overrides` (`--set`) applied, in the settings
/// of the curriculum stage it is in.
pub fn checkpoint_scenario(ckpt: &Path, loaded: &checkpoint::Loaded, overrides: &[String]) -> Result<Scenario> {
    let (origin, run_dir) = embedded_origin(ckpt);
    let text = scenario::upgrade_resolved(&loaded.meta.scenario);
    let (s, _) = scenario::apply_overrides_relative_to(&origin, &run_dir, &text, overrides)?;
    // The settings of the iteration a resumed run trains next.
    Curriculum { scenario: &s, file: &origin }.settings(&loaded.meta.curriculum, loaded.meta.iteration + 1)
}

/// A trainer of `s` (from [`checkpoint_scenario`]) in the checkpoint's state: weights, Adam
/// moments and steps, iteration, RNG and curriculum position; what a resumed run would go on
/// from (`macrpo bench --from`).
pub fn restored_trainer(s: &Scenario, loaded: &checkpoint::Loaded) -> Result<Trainer> {
    let mut trainer = trainer_for(s)?;
    trainer.restore(loaded).with_context(|| format!("restoring {}", loaded.path().display()))?;
    Ok(trainer)
}

/// Loads the policy of a checkpoint file or of a run directory's newest checkpoint. The
/// embedded scenario's paths are relative to the run directory the checkpoint is in
/// (`DIR/checkpoints/iter-N.safetensors` belongs to `DIR`), else to the checkpoint's directory.
pub fn load_run(target: &Path) -> Result<LoadedRun> {
    let ckpt = checkpoint_of(target)?;
    let loaded = checkpoint::load(&ckpt)?;
    let (origin, run_dir) = embedded_origin(&ckpt);
    let s = scenario::parse_relative_to(&origin, &run_dir, &scenario::upgrade_resolved(&loaded.meta.scenario))?;
    // Evaluate and record in the env settings of the curriculum stage the checkpoint is in, at
    // the point of its ramp the run would train next (as a resumed run would).
    let staged =
        Curriculum { scenario: &s, file: &origin }.settings(&loaded.meta.curriculum, loaded.meta.iteration + 1)?;
    let (plan, agents) = match checkpoint::stored_plan(&loaded, &s.algorithm)? {
        Some(plan) => {
            let mut agents = vec![String::new(); plan.agents()];
            for g in &loaded.meta.groups {
                for (slot, name) in plan
                    .groups
                    .iter()
                    .find(|p| p.name == g.name)
                    .map_or(&[][..], |p| &p.agents[..])
                    .iter()
                    .zip(&g.agents)
                {
                    agents[*slot] = name.clone();
                }
            }
            (plan, agents)
        }
        // Format 1 stored no shapes: they are the env's, as they were when it was trained.
        None => {
            let env = staged.env_factory()?(staged.run.envs)?;
            (GroupPlan::resolve(env.spec(), &s.algorithm)?, env.spec().agents.clone())
        }
    };
    let learner = checkpoint::load_learner(&loaded, &s.algorithm, s.run.tensor_threads, &plan)?;
    Ok(LoadedRun {
        learner,
        scenario: staged,
        checkpoint: ckpt,
        iteration: loaded.meta.iteration,
        curriculum: loaded.meta.curriculum.clone(),
        agents,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn best_evaluations_follow_the_newest_stage_row_by_row() {
        // Hand-made rows: iteration, eval_episodes, eval_mean, stage.
        let text = "iteration,eval_episodes,eval_mean,stage\n\
                    1,4,-10,0\n2,0,,0\n3,4,-5,0\n4,4,-5,0\n5,4,-20,1\n6,4,NaN,1\n7,0,,1\n";
        let best = BestEvaluations::of(text, Path::new("metrics.csv"), &[]).unwrap();
        // Stage 1 is the newest evaluated one: its best is iteration 5, not stage 0's -5.
        assert_eq!(best.current(), Some((-20.0, 5)));
        let mut best = BestEvaluations::of(&text[..text.find("5,4").unwrap()], Path::new("m"), &[]).unwrap();
        // The first of equal means wins.
        assert_eq!(best.current(), Some((-5.0, 3)));
        let row = |it: f64, n: f64, mean: f64, stage: f64| {
            std::collections::BTreeMap::from([
                ("iteration".to_string(), it),
                ("eval_episodes".to_string(), n),
                ("eval_mean".to_string(), mean),
                ("stage".to_string(), stage),
            ])
        };
        best.add(&row(5.0, 0.0, f64::NAN, 0.0));
        assert_eq!(best.current(), Some((-5.0, 3)), "a row without evaluation changes nothing");
        best.add(&row(6.0, 4.0, -4.0, 0.0));
        assert_eq!(best.current(), Some((-4.0, 6)));
        assert_eq!(BestEvaluations::of("iteration,eval_episodes\n1,0\n", Path::new("m"), &[]).unwrap().current(), None);
    }

    /// A stage that ramps over 3 iterations, entered after iteration 2, trains iterations 3 and
    /// 4 at 1/3 and 2/3 of the way and 5 on at its own settings (`Stage::ramp_fraction`): only
    /// evaluations from 5 on can be its best, however high the ramp's; until then the stage
    /// has none.
    #[test]
    fn evaluations_in_a_ramp_are_not_a_stages_best() {
        let text = "iteration,eval_episodes,eval_mean,stage\n\
                    1,4,-10,0\n2,4,-8,0\n3,4,-1,1\n4,4,-2,1\n";
        let best = BestEvaluations::of(text, Path::new("m"), &[0, 3]).unwrap();
        assert_eq!(best.current(), None, "the newest stage has no evaluation at its own settings yet");
        let text = format!("{text}5,4,-6,1\n6,4,-7,1\n7,0,,1\n8,4,-5,1\n");
        assert_eq!(BestEvaluations::of(&text, Path::new("m"), &[0, 3]).unwrap().current(), Some((-5.0, 8)));
        // Without the ramp the ramp's -1 would be the stage's best.
        assert_eq!(BestEvaluations::of(&text, Path::new("m"), &[0, 0]).unwrap().current(), Some((-1.0, 3)));
    }
}
