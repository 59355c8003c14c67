//! The per-iteration records of a run: `metrics.csv`, `eval_metrics.csv`, `train_metrics.csv`
//! and `metrics.mcap`, written after each checkpoint and put back in step with it on resume.

use super::dir::{RunDir, aside_name, write_atomic};
use anyhow::{Context, Result, bail};
use macrpo_core::{IterationReport, Trainer};
use std::path::{Path, PathBuf};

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
pub(super) const RECORD_FILES: [&str; 3] = [METRICS_FILE, EVAL_METRICS_FILE, TRAIN_METRICS_FILE];

/// The columns of record file `name`: `metrics.csv`'s wide ones, or the long
/// `iteration,name,mean,episodes` of the env-metric files.
pub(super) fn record_columns(name: &str) -> &'static [&'static str] {
    if name == METRICS_FILE { &METRIC_COLUMNS } else { &EVAL_METRIC_COLUMNS }
}

/// One CSV record as a line (quoted where needed, ending in a newline).
pub(super) fn csv_line<I: AsRef<[u8]>>(fields: impl IntoIterator<Item = I>) -> Result<String> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(fields)?;
    let bytes = w.into_inner().map_err(|e| anyhow::anyhow!("writing a CSV row: {e}"))?;
    Ok(String::from_utf8(bytes)?)
}

/// Appends `text` to `path` and syncs it to disk.
pub(super) fn append_synced(path: &Path, text: &str) -> Result<()> {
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
    /// `<name>.damaged`. A checkpoint that holds no copy adopts the files after checking them;
    /// a damaged one then stops the resume, saying what is wrong. Returns false (and changes
    /// nothing) when such a checkpoint's `metrics.csv` ends one iteration before it (such
    /// checkpoints were written before their row was appended, so a kill in between leaves
    /// the row missing): the run must resume from the checkpoint before.
    pub(super) fn reconcile_records(&self, trainer: &mut Trainer, checkpoint: &Path) -> Result<bool> {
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
    pub(super) fn rows_of(&self, trainer: &Trainer, r: &IterationReport, stage: usize) -> Result<[String; 3]> {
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

/// The rows of an `eval_metrics.csv` (none when the file does not exist): (iteration, name,
/// mean, episodes).
pub fn read_eval_metrics(path: &Path) -> Result<Vec<(usize, String, f64, usize)>> {
    if !path.exists() {
        return Ok(Vec::new());
    }
    let file = std::fs::File::open(path).with_context(|| format!("reading {}", path.display()))?;
    parse_eval_metrics(file, path)
}

/// The rows of `eval_metrics.csv` text read from `input`: (iteration, name, mean, episodes);
/// `origin` names it in errors.
pub(super) fn parse_eval_metrics(input: impl std::io::Read, origin: &Path) -> Result<Vec<(usize, String, f64, usize)>> {
    let mut r = csv::Reader::from_reader(input);
    let mut out = Vec::new();
    for (n, rec) in r.records().enumerate() {
        let rec = rec.with_context(|| format!("{}: row {}", origin.display(), n + 2))?;
        let field = |k: usize| rec.get(k).unwrap_or("").to_string();
        let bad = || format!("{}: row {} is not `iteration,name,mean,episodes`", origin.display(), n + 2);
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
pub(super) fn parse_metrics(
    input: impl std::io::Read,
    origin: &Path,
) -> Result<Vec<std::collections::BTreeMap<String, f64>>> {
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
