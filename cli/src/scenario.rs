//! Scenario files: TOML with `[env]`, `[algorithm]` and `[run]` sections.
//!
//! Every mistake (bad syntax, unknown key, wrong type, value out of range, missing file, bad
//! `--set` override) is a [`ScenarioError`] that names the file, line, column and field.
//! `crate::schema` is the format as a JSON Schema, derived from the same types (for editors).

use crate::envs::{EnvSection, Kind};
use macrpo_core::{AlgorithmConfig, RunConfig};
use macrpo_env::{EnvFactory, EnvPlan, FieldError, PathUse};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// A scenario problem, located.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}{}: {}{message}", file.display(), if *line == 0 { String::new() } else { format!(":{line}:{column}") }, if field.is_empty() { String::new() } else { format!("`{field}`: ") })]
pub struct ScenarioError {
    /// The file (or `--set KEY=VALUE` for an override).
    pub file: PathBuf,
    /// 1-based line (0 when unknown).
    pub line: usize,
    /// 1-based column (0 when unknown).
    pub column: usize,
    /// Dotted field name, when known.
    pub field: String,
    /// What is wrong.
    pub message: String,
}

/// The `[output]` section: where the run directory goes and what it keeps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct OutputConfig {
    /// Directory run directories are created in (relative to the working directory).
    pub dir: String,
    /// Name of the run directory; empty = scenario name plus a timestamp.
    pub name: String,
    /// Checkpoints kept in the run directory (the newest ones; at least 1), besides
    /// `checkpoints/best.safetensors`.
    pub keep_checkpoints: usize,
    /// What `checkpoints/best.safetensors` is the best by: `score` (the evaluation's mean
    /// score, `eval_mean`) or one of the env's evaluation metrics as `eval_metrics.csv` names
    /// it (e.g. `mean_delay_s`), with `best_direction`. An evaluation whose `gridlock` metric
    /// is above 0 is never the best.
    pub best_metric: String,
    /// Whether a `higher` or a `lower` value of `best_metric` is better; unset: `higher` for
    /// `score`, and required for a metric.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub best_direction: Option<BestDirection>,
}

/// Which way a metric is better.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum BestDirection {
    /// Higher values are better (a score, a success rate, throughput).
    Higher,
    /// Lower values are better (delay, waiting, collisions).
    Lower,
}

/// The score as `output.best_metric` names it.
pub const SCORE: &str = "score";

impl Default for OutputConfig {
    fn default() -> Self {
        OutputConfig {
            dir: "runs".into(),
            name: String::new(),
            keep_checkpoints: 3,
            best_metric: SCORE.into(),
            best_direction: None,
        }
    }
}

impl OutputConfig {
    /// Range checks; the field is relative to `[output]`.
    pub fn validate(&self) -> Result<(), FieldError> {
        if self.dir.trim().is_empty() {
            return Err(FieldError::new("dir", "must not be empty"));
        }
        if self.keep_checkpoints == 0 {
            return Err(FieldError::new("keep_checkpoints", "must be at least 1"));
        }
        if self.best_metric.trim().is_empty() {
            return Err(FieldError::new("best_metric", "must be `score` or an evaluation metric's name"));
        }
        match (self.best_metric.as_str(), self.best_direction) {
            (SCORE, Some(BestDirection::Lower)) => Err(FieldError::new(
                "best_direction",
                "a higher score is better: leave best_direction unset (or `higher`) for best_metric = \"score\"",
            )),
            (SCORE, _) | (_, Some(_)) => Ok(()),
            (metric, None) => Err(FieldError::new(
                "best_direction",
                format!(
                    "best_metric = \"{metric}\" needs best_direction = \"lower\" or \"higher\" (which values are better)"
                ),
            )),
        }
    }
}

/// A whole scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Default)]
pub struct Scenario {
    /// Short name, used for run directories.
    pub name: String,
    /// Free text for people.
    pub description: String,
    /// The simulator: `kind` and that kind's settings.
    pub env: EnvSection,
    /// MACRPO's hyperparameters (defaults: the paper's navigation column).
    pub algorithm: AlgorithmConfig,
    /// Collection, length, seed and threads of the run.
    pub run: RunConfig,
    /// Where the run directory goes and what it keeps.
    pub output: OutputConfig,
    /// Curriculum stages, in order (empty: no curriculum). Stage k's settings are the file's with
    /// the `set` tables of stages 0..=k applied in order.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub curriculum: Vec<Stage>,
    /// The directory relative paths in the scenario are relative to (the file's).
    #[serde(skip)]
    pub base_dir: PathBuf,
}

/// A scenario file as written, before the `[env]` section is read by its kind. Its JSON
/// Schema is [`crate::schema::scenario_schema`] (the field docs are its descriptions).
#[derive(Debug, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
#[schemars(
    title = "macrpo scenario file",
    description = "A scenario of the macrpo trainer (TOML): the simulator ([env]), MACRPO's hyperparameters ([algorithm]), the run ([run]), where its directory goes ([output]) and curriculum stages ([[curriculum]]). Generated by `macrpo scenario schema`."
)]
pub(crate) struct ScenarioFile {
    /// Short name, used for run directories.
    #[serde(default)]
    name: String,
    /// Free text for people.
    #[serde(default)]
    description: String,
    /// The simulator: `kind` and that kind's settings.
    #[schemars(with = "EnvSection")]
    env: toml::Table,
    /// MACRPO's hyperparameters (defaults: the paper's navigation column).
    #[serde(default)]
    algorithm: AlgorithmConfig,
    /// Collection, length, seed and threads of the run.
    #[serde(default)]
    run: RunConfig,
    /// Where the run directory goes and what it keeps.
    #[serde(default)]
    output: OutputConfig,
    /// Curriculum stages (`[[curriculum]]`), in order (none: no curriculum). Stage k's settings
    /// are the file's with the `set` tables of stages 0..=k applied in order.
    #[serde(default)]
    curriculum: Vec<Stage>,
}

/// One curriculum stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Stage {
    /// Shown in the progress bar and written to `metrics.csv`.
    pub name: String,
    /// Env fields this stage sets, by dotted name under `env.` (reward weights, termination
    /// rules, env parameters), e.g. `"env.left_turn.reward.jerk" = 3.3e-6`.
    #[serde(default)]
    #[schemars(with = "std::collections::BTreeMap<String, serde_json::Value>")]
    pub set: std::collections::BTreeMap<String, toml::Value>,
    /// When to move on to the next stage; none: stay (the last stage needs none).
    #[serde(default)]
    pub promote: Option<Promotion>,
    /// Iterations over which the stage's numeric `set` values move in equal steps from the
    /// previous stage's values to their own, one step per iteration (0: at once). The paper
    /// raises its comfort weights gradually; the authors' code ramps them linearly with the
    /// steps trained. Values that are not numbers apply from the stage's first iteration.
    #[serde(default)]
    pub ramp_iterations: usize,
}

impl Stage {
    /// How far through its ramp the stage is at training iteration `iteration` (counted from
    /// 1) when it began after iteration `since`: 0 (the previous stage's values) to 1 (its own).
    pub fn ramp_fraction(&self, since: usize, iteration: usize) -> f64 {
        if self.ramp_iterations == 0 {
            return 1.0;
        }
        (iteration.saturating_sub(since) as f64 / self.ramp_iterations as f64).min(1.0)
    }
}

/// The first iteration on a stage's own settings when its first iteration is `first` and it
/// ramps over `ramp_iterations` (where [`Stage::ramp_fraction`] reaches 1): `first +
/// ramp_iterations - 1`, or `first` without a ramp. `checkpoints/best` counts a stage's
/// evaluations from here on, and `macrpo plot` marks it.
pub fn first_iteration_on_own_settings(first: usize, ramp_iterations: usize) -> usize {
    first + ramp_iterations.saturating_sub(1)
}

/// When a stage hands over to the next one: after `after_iterations` iterations in the stage,
/// or once the evaluation `metric` was at least `at_least` and at most `at_most` (either or
/// both) in each of the last `window` evaluations, whichever comes first.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Promotion {
    /// Iterations in the stage after which it ends (0: no limit).
    #[serde(default)]
    pub after_iterations: usize,
    /// `score` (the evaluation's mean score) or one of the env's episode metrics, e.g.
    /// `success`; empty: no metric rule.
    #[serde(default)]
    pub metric: String,
    /// Lower bound of the metric (its units), e.g. `success` at least 0.8; none: no lower bound.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub at_least: Option<f64>,
    /// Upper bound of the metric (its units), e.g. a lane-violation or collision rate at most
    /// 0.05; none: no upper bound.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub at_most: Option<f64>,
    /// Consecutive evaluations that must reach the threshold (at least 1).
    #[serde(default = "one")]
    pub window: usize,
}

fn one() -> usize {
    1
}

impl Scenario {
    /// The scenario as TOML with every default written out.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_else(|e| format!("# could not serialise the scenario: {e}\n"))
    }

    /// Range checks of every section; the field is dotted from the top.
    pub fn validate(&self) -> Result<(), FieldError> {
        self.algorithm.validate().map_err(|e| e.within("algorithm"))?;
        self.run.validate().map_err(|e| e.within("run"))?;
        self.output.validate().map_err(|e| e.within("output"))?;
        self.env.validate().map_err(|e| e.within(&format!("env.{}", self.env.kind().table)))?;
        for (k, stage) in self.curriculum.iter().enumerate() {
            let at = |f: &str| format!("curriculum[{k}].{f}");
            if stage.name.trim().is_empty() {
                return Err(FieldError::new(at("name"), "must not be empty"));
            }
            if let Some(key) = stage.set.keys().find(|key| !key.starts_with("env.")) {
                return Err(FieldError::new(
                    at(&format!("set.{key}")),
                    "a stage sets env fields only (names starting with `env.`)",
                ));
            }
            if let Some(p) = &stage.promote {
                if p.after_iterations == 0 && p.metric.is_empty() {
                    return Err(FieldError::new(at("promote"), "needs `after_iterations` or a `metric`"));
                }
                let finite = |b: Option<f64>| b.is_none_or(f64::is_finite);
                if !p.metric.is_empty()
                    && (p.window == 0
                        || (p.at_least.is_none() && p.at_most.is_none())
                        || !finite(p.at_least)
                        || !finite(p.at_most))
                {
                    return Err(FieldError::new(
                        at("promote"),
                        "a `metric` needs `window` >= 1 and a finite `at_least`, `at_most` or both",
                    ));
                }
                if let (Some(lo), Some(hi)) = (p.at_least, p.at_most)
                    && lo > hi
                {
                    return Err(FieldError::new(
                        at("promote"),
                        format!("`at_least` {lo} is above `at_most` {hi}: no value can reach both"),
                    ));
                }
            }
        }
        Ok(())
    }

    /// Valid settings that cannot have an effect or most likely mean something else, as lines
    /// to print (`warning: FILE: `field` message`); `file` is the scenario file.
    pub fn warnings(&self, file: &Path) -> Vec<String> {
        self.env.warnings().into_iter().map(|w| format!("warning: {}: {w}", file.display())).collect()
    }

    /// The maker of this scenario's envs for a run (training envs, then evaluation envs), with
    /// relative paths resolved against the scenario's directory.
    pub fn env_factory(&self) -> Result<EnvFactory, macrpo_env::EnvError> {
        let plan = EnvPlan { train: self.run.envs, eval: self.run.eval_envs() };
        self.env.factory(&self.base_dir, plan)
    }
}

/// 1-based line and column of byte `offset` in `text`.
pub fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let col = before.rfind('\n').map_or(before.chars().count(), |p| before[p + 1..].chars().count()) + 1;
    (line, col)
}

/// A key written in a document: its dotted path and the byte offset where it starts.
type KeyAt = (String, usize);

/// Every key of a document (and every `[section]` header) with where it is written.
fn key_spans(doc: &toml_edit::Document<String>) -> Vec<KeyAt> {
    fn walk_inline(prefix: &str, table: &toml_edit::InlineTable, out: &mut Vec<KeyAt>) {
        for (k, value) in table.iter() {
            let path = format!("{prefix}.{k}");
            if let Some(span) = table.key(k).and_then(|key| key.span()) {
                out.push((path.clone(), span.start));
            }
            if let Some(t) = value.as_inline_table() {
                walk_inline(&path, t, out);
            }
        }
    }
    fn walk(prefix: &str, table: &toml_edit::Table, out: &mut Vec<KeyAt>) {
        for (k, item) in table.iter() {
            let path = if prefix.is_empty() { k.to_string() } else { format!("{prefix}.{k}") };
            let start = table.key(k).and_then(|key| key.span()).or_else(|| item.as_table().and_then(|t| t.span()));
            if let Some(span) = start {
                out.push((path.clone(), span.start));
            }
            if let Some(t) = item.as_table() {
                walk(&path, t, out);
            } else if let Some(t) = item.as_inline_table() {
                walk_inline(&path, t, out);
            } else if let Some(tables) = item.as_array_of_tables() {
                // `[[a.b]]` tables are fields `a.b[k]`, each found at its header.
                for (i, t) in tables.iter().enumerate() {
                    let entry = format!("{path}[{i}]");
                    if let Some(span) = t.span() {
                        out.push((entry.clone(), span.start));
                    }
                    walk(&entry, t, out);
                }
            }
        }
    }
    let mut out = Vec::new();
    walk("", doc.as_table(), &mut out);
    out
}

/// The dotted key written at or just before `offset`.
fn field_at(keys: &[KeyAt], offset: usize) -> Option<String> {
    keys.iter().filter(|(_, start)| *start <= offset).max_by_key(|(_, start)| *start).map(|(p, _)| p.clone())
}

/// Where a dotted field is written, or else its closest written parent section.
fn span_of(keys: &[KeyAt], field: &str) -> Option<usize> {
    let mut parts: Vec<&str> = field.split('.').collect();
    while !parts.is_empty() {
        let path = parts.join(".");
        if let Some((_, start)) = keys.iter().find(|(p, _)| *p == path) {
            return Some(*start);
        }
        parts.pop();
    }
    None
}

fn located(file: &Path, text: &str, offset: Option<usize>, field: String, message: String) -> ScenarioError {
    let (line, column) = offset.map_or((0, 0), |o| line_col(text, o));
    ScenarioError { file: file.to_path_buf(), line, column, field, message }
}

/// Parses and validates scenario `text` read from `file`; relative paths in it are relative to
/// the file's directory.
pub fn parse(file: &Path, text: &str) -> Result<Scenario, ScenarioError> {
    let s = parse_in(file, &base_dir(file), text)?;
    check_stages(file, text, &s)?;
    Ok(s)
}

/// Like [`parse`], with relative paths relative to `base` (the file is only named in messages).
pub fn parse_relative_to(file: &Path, base: &Path, text: &str) -> Result<Scenario, ScenarioError> {
    let s = parse_in(file, base, text)?;
    check_stages(file, text, &s)?;
    Ok(s)
}

/// Most curriculum stages a scenario may have.
pub const MAX_STAGES: usize = 1000;

/// Every curriculum stage's settings, checked when the file is read rather than when a run
/// enters the stage: an error is located at the stage's `set` key in `text`. Each stage is
/// applied to the one before it, so the check takes time linear in the stages.
fn check_stages(file: &Path, text: &str, s: &Scenario) -> Result<(), ScenarioError> {
    if s.curriculum.len() > MAX_STAGES {
        let offset = text.match_indices("[[curriculum]]").nth(MAX_STAGES).map(|(o, _)| o);
        let (line, column) = offset.map_or((0, 0), |o| line_col(text, o));
        return Err(ScenarioError {
            file: file.to_path_buf(),
            line,
            column,
            field: "curriculum".into(),
            message: format!(
                "has {} stages; at most {MAX_STAGES} are allowed (a stage whose `set` only changes a number a \
                 little at a time is what `ramp_iterations` does within one stage)",
                s.curriculum.len()
            ),
        });
    }
    let mut previous = without_stages(s);
    for (k, stage) in s.curriculum.iter().enumerate() {
        // Halfway through a ramp also checks that every ramped value has one to ramp from.
        let checked = apply_stage(file, &previous, k, stage, 1.0).and_then(|own| {
            if stage.ramp_iterations > 0 {
                apply_stage(file, &previous, k, stage, 0.5)?;
            }
            Ok(own)
        });
        let e = match checked {
            Ok(own) => {
                previous = own;
                continue;
            }
            Err(e) => e,
        };
        let key = stage
            .set
            .keys()
            .find(|key| e.field.starts_with(key.as_str()) || (!e.field.is_empty() && key.starts_with(&e.field)))
            .or_else(|| stage.set.keys().next())
            .cloned()
            .unwrap_or_default();
        // The key inside the k-th `[[curriculum]]` table of the file, when it can be found.
        let offset = text
            .match_indices("[[curriculum]]")
            .nth(k)
            .and_then(|(start, _)| text[start..].find(key.as_str()).map(|o| start + o));
        let (line, column) = offset.map_or((0, 0), |o| line_col(text, o));
        let inner = if e.field.is_empty() { String::new() } else { format!("`{}`: ", e.field) };
        return Err(ScenarioError {
            file: file.to_path_buf(),
            line,
            column,
            field: format!("curriculum[{k}].set.{key}"),
            message: format!("stage `{}`: {inner}{}", stage.name, e.message),
        });
    }
    Ok(())
}

/// `s` without its curriculum: what stages are applied to, one after another.
fn without_stages(s: &Scenario) -> Scenario {
    Scenario {
        name: s.name.clone(),
        description: s.description.clone(),
        env: s.env.clone(),
        algorithm: s.algorithm.clone(),
        run: s.run.clone(),
        output: s.output.clone(),
        curriculum: Vec::new(),
        base_dir: s.base_dir.clone(),
    }
}

fn base_dir(file: &Path) -> PathBuf {
    let dir = file.parent().map(Path::to_path_buf).unwrap_or_default();
    std::path::absolute(&dir).unwrap_or(dir)
}

/// Like [`parse`], with paths relative to `base` and `file` only named in messages.
fn parse_in(file: &Path, base: &Path, text: &str) -> Result<Scenario, ScenarioError> {
    let doc = toml_edit::Document::parse(text.to_string()).map_err(|e| {
        let offset = e.span().map(|s| s.start);
        located(file, text, offset, String::new(), first_line(e.message()))
    })?;
    let spans = key_spans(&doc);
    let raw: ScenarioFile = toml::from_str(text).map_err(|e| {
        let offset = e.span().map(|s| s.start);
        let field = offset.and_then(|o| field_at(&spans, o)).unwrap_or_default();
        located(file, text, offset, field.clone(), moved_field_hint(&field, first_line(e.message())))
    })?;
    let locate = |e: FieldError| {
        let offset = span_of(&spans, &e.field);
        located(file, text, offset.or(Some(0)), e.field, e.message)
    };
    let env = parse_env(raw.env, &doc, &spans).map_err(|(offset, e)| {
        located(file, text, offset.or_else(|| span_of(&spans, &e.field)).or(Some(0)), e.field, e.message)
    })?;
    let mut scenario = Scenario {
        name: raw.name,
        description: raw.description,
        env,
        algorithm: raw.algorithm,
        run: raw.run,
        output: raw.output,
        curriculum: raw.curriculum,
        base_dir: base.to_path_buf(),
    };
    scenario.validate().map_err(locate)?;
    let table = scenario.env.kind().table;
    scenario
        .env
        .visit_paths(&mut |field, use_, path| check_path(base, field, use_, path))
        .map_err(|e| locate(e.within(&format!("env.{table}"))))?;
    Ok(scenario)
}

/// A path a scenario names must exist where it points (relative: from the scenario's directory).
fn check_path(base: &Path, field: &str, use_: PathUse, path: &mut PathBuf) -> Result<(), FieldError> {
    let full = if path.is_relative() { base.join(&*path) } else { path.clone() };
    match use_ {
        PathUse::File | PathUse::Referenced if !full.is_file() => {
            Err(FieldError::new(field, format!("the file {} does not exist", full.display())))
        }
        _ => Ok(()),
    }
}

/// The old place of the run directory's settings, named in the error of a file that still
/// uses it.
fn moved_field_hint(field: &str, message: String) -> String {
    let new = match field {
        "run.output_dir" => "output.dir",
        "run.name" => "output.name",
        "run.keep_checkpoints" => "output.keep_checkpoints",
        _ => return message,
    };
    format!("{message}; it moved to `{new}` (the [output] section)")
}

/// Reads the `[env]` section: `kind` picks the registered kind, whose one table is parsed by
/// it; a table of another kind, or anything else, is an error. The error's byte offset is
/// given where it is known better than the field's.
fn parse_env(
    mut env: toml::Table,
    doc: &toml_edit::Document<String>,
    spans: &[KeyAt],
) -> Result<EnvSection, (Option<usize>, FieldError)> {
    let kind_span = doc.get("env").and_then(|e| e.get("kind")).and_then(|k| k.span()).map(|s| s.start);
    let kind = match env.remove("kind") {
        None => return Err((None, FieldError::new("env", "missing field `kind`"))),
        Some(toml::Value::String(name)) => Kind::named(&name).ok_or_else(|| {
            (
                kind_span,
                FieldError::new("env.kind", format!("unknown variant `{name}`, expected one of {}", Kind::names())),
            )
        })?,
        Some(other) => {
            return Err((
                kind_span,
                FieldError::new(
                    "env.kind",
                    format!("invalid type: {}, expected a kind name such as `navigation`", other.type_str()),
                ),
            ));
        }
    };
    if let Some(key) = env.keys().find(|k| *k != kind.table) {
        let message = match Kind::with_table(key) {
            Some(other) => format!(
                "belongs to kind `{}`, but this scenario's kind is `{}`, whose settings go in [env.{}]; remove [env.{key}]",
                other.kind, kind.kind, kind.table
            ),
            None => format!("unknown field `{key}`, expected `kind` or `{}`", kind.table),
        };
        return Err((None, FieldError::new(format!("env.{key}"), message)));
    }
    let prefix = format!("env.{}", kind.table);
    let table = match env.remove(kind.table) {
        None => toml::Table::new(),
        Some(toml::Value::Table(t)) => t,
        Some(other) => {
            return Err((None, FieldError::new(prefix, format!("must be a table, not a {}", other.type_str()))));
        }
    };
    // The kind parses its table on its own; its errors' positions are in the table's text, so
    // they are mapped back onto the file through the field they name.
    let sub = toml::to_string(&table).map_err(|e| (None, FieldError::new(prefix.clone(), e.to_string())))?;
    let config = kind.parse(&sub).map_err(|e| {
        let sub_spans = toml_edit::Document::parse(sub.clone()).map(|d| key_spans(&d)).unwrap_or_default();
        let offset = e.span().map(|s| s.start);
        let inner = offset.and_then(|o| field_at(&sub_spans, o).map(|f| (f, o)));
        let field = inner.as_ref().map_or(prefix.clone(), |(f, _)| format!("{prefix}.{f}"));
        // Same text after the key in both: point at the same place the kind's error does.
        let at = inner.and_then(|(f, o)| {
            let in_sub = span_of(&sub_spans, &f)?;
            let in_file = span_of(spans, &field)?;
            let doc_text = doc.raw();
            let same = doc_text.get(in_file..)?.starts_with(sub.get(in_sub..o)?);
            Some(if same { in_file + (o - in_sub) } else { in_file })
        });
        (at, FieldError::new(field, first_line(e.message())))
    })?;
    Ok(EnvSection::new(kind, config))
}

fn first_line(s: &str) -> String {
    s.trim().lines().next().unwrap_or("").trim().to_string()
}

/// Reads, parses and validates a scenario file.
pub fn load(file: &Path) -> Result<(Scenario, String), ScenarioError> {
    let text = std::fs::read_to_string(file).map_err(|e| ScenarioError {
        file: file.to_path_buf(),
        line: 0,
        column: 0,
        field: String::new(),
        message: format!("cannot read the scenario file: {e}"),
    })?;
    let s = parse(file, &text)?;
    Ok((s, text))
}

/// Removes from `[env]` the tables of registered kinds other than the chosen one; true when
/// there were any.
fn drop_other_kinds(doc: &mut toml_edit::DocumentMut) -> bool {
    let Some(env) = doc.get_mut("env").and_then(|e| e.as_table_like_mut()) else { return false };
    let Some(table) = env.get("kind").and_then(|k| k.as_str()).and_then(Kind::named).map(|k| k.table) else {
        return false;
    };
    let foreign: Vec<String> =
        env.iter().map(|(k, _)| k.to_string()).filter(|k| k != table && Kind::with_table(k).is_some()).collect();
    for k in &foreign {
        env.remove(k);
    }
    !foreign.is_empty()
}

/// A resolved scenario written by an older macrpo (a run directory's `scenario.toml`, a
/// checkpoint's embedded scenario) in today's form: the tables of the kinds it did not choose
/// (older versions wrote every kind's defaults) are dropped, `run.output_dir`, `run.name`
/// and `run.keep_checkpoints` move to `[output]`, `run.cluster.working_dir` becomes
/// `run.cluster.upload` (true where it named a directory), and a scenario from before agent groups gets
/// `algorithm.groups.by = "shared"` and `algorithm.advantage_divisor = "possible-agents"` (how
/// it was trained, so it resumes as it would have). Text in today's form comes back unchanged.
pub fn upgrade_resolved(text: &str) -> String {
    let Ok(mut doc) = text.parse::<toml_edit::DocumentMut>() else { return text.to_string() };
    let mut changed = drop_other_kinds(&mut doc);
    let mut moved = Vec::new();
    if let Some(run) = doc.get_mut("run").and_then(|r| r.as_table_like_mut()) {
        for (old, new) in [("output_dir", "dir"), ("name", "name"), ("keep_checkpoints", "keep_checkpoints")] {
            if let Some(v) = run.remove(old) {
                moved.push((new, v));
            }
        }
    }
    // `run.cluster.working_dir` named a directory to upload; `upload` sends the run directory.
    if let Some(cluster) = doc.get_mut("run").and_then(|r| r.get_mut("cluster")).and_then(|c| c.as_table_like_mut())
        && let Some(dir) = cluster.remove("working_dir")
    {
        if dir.as_str().is_some_and(|d| !d.is_empty()) {
            cluster.insert("upload", toml_edit::value(true));
        }
        changed = true;
    }
    if !moved.is_empty() {
        changed = true;
        if doc.get("output").is_none() {
            doc["output"] = toml_edit::Item::Table(toml_edit::Table::new());
        }
        for (new, v) in moved {
            doc["output"][new] = v;
        }
    }
    // Resolved before agent groups and the N_t divisor existed: one shared actor and the fixed
    // divisor, as the run was trained (a resolved scenario in today's form writes both out).
    if let Some(algo) = doc.get_mut("algorithm").and_then(|a| a.as_table_like_mut()) {
        if algo.get("groups").is_none() {
            let mut groups = toml_edit::InlineTable::new();
            groups.insert("by", "shared".into());
            algo.insert("groups", toml_edit::Item::Value(toml_edit::Value::InlineTable(groups)));
            changed = true;
        }
        if algo.get("advantage_divisor").is_none() {
            algo.insert("advantage_divisor", toml_edit::value("possible-agents"));
            changed = true;
        }
    }
    if changed { doc.to_string() } else { text.to_string() }
}

/// Applies `KEY=VALUE` overrides (`run.iterations=3`, `algorithm.variant=ff-nic`) to scenario
/// text, validating after each, and returns the new scenario and text. A value that is not a
/// TOML value (`ff-nic`) is taken as a string.
pub fn apply_overrides(file: &Path, text: &str, overrides: &[String]) -> Result<(Scenario, String), ScenarioError> {
    overrides_in(file, &base_dir(file), text, overrides)
}

/// Like [`apply_overrides`], with relative paths relative to `base` (a checkpoint's embedded
/// scenario: its run directory).
pub fn apply_overrides_relative_to(
    file: &Path,
    base: &Path,
    text: &str,
    overrides: &[String],
) -> Result<(Scenario, String), ScenarioError> {
    overrides_in(file, base, text, overrides)
}

/// Like [`apply_overrides`], with relative paths relative to `base`.
fn overrides_in(
    file: &Path,
    base: &Path,
    text: &str,
    overrides: &[String],
) -> Result<(Scenario, String), ScenarioError> {
    let mut text = text.to_string();
    let mut scenario = parse_in(file, base, &text)?;
    for ov in overrides {
        let origin = PathBuf::from(format!("--set {ov}"));
        let fail = |field: &str, message: String| ScenarioError {
            file: origin.clone(),
            line: 0,
            column: 0,
            field: field.to_string(),
            message,
        };
        let (key, value) =
            ov.split_once('=').ok_or_else(|| fail("", "an override is KEY=VALUE, e.g. run.iterations=3".into()))?;
        let key = key.trim();
        let parts: Vec<&str> = key.split('.').map(str::trim).collect();
        if parts.iter().any(|p| p.is_empty()) {
            return Err(fail(key, "the key must be a dotted field name such as run.iterations".into()));
        }
        let value: toml_edit::Value =
            value.trim().parse().unwrap_or_else(|_| toml_edit::Value::from(value.trim().to_string()));
        let mut doc: toml_edit::DocumentMut =
            text.parse().map_err(|e: toml_edit::TomlError| fail(key, e.to_string()))?;
        let mut item = doc.as_item_mut();
        for p in &parts[..parts.len() - 1] {
            if item.get(p).is_none() {
                item[*p] = toml_edit::Item::Table(toml_edit::Table::new());
            }
            item = &mut item[*p];
            if !item.is_table_like() {
                return Err(fail(key, format!("`{p}` is a value, not a section")));
            }
        }
        item[parts[parts.len() - 1]] = toml_edit::Item::Value(value);
        if key == "env.kind" {
            // Switching the kind drops the tables of the others (the old kind's settings).
            drop_other_kinds(&mut doc);
        }
        text = doc.to_string();
    }
    // Checked once all are in, so that fields that go together (`output.best_metric` and
    // `output.best_direction`) can be set in any order.
    if !overrides.is_empty() {
        scenario = parse_in(Path::new(""), base, &text).map_err(|mut e| {
            // Positions in the rewritten text mean nothing to the user: the override whose key
            // shares the most of the field's dotted path is the place (the one that sets it, or
            // one of its section), the last of equals.
            e.line = 0;
            e.column = 0;
            let shared = |ov: &String| {
                let key = ov.split_once('=').map_or("", |(k, _)| k.trim());
                key.split('.').zip(e.field.split(['.', '['])).take_while(|(a, b)| a == b).count()
            };
            let ov = overrides.iter().max_by_key(|ov| shared(ov)).cloned().unwrap_or_default();
            e.file = PathBuf::from(format!("--set {ov}"));
            e
        })?;
    }
    if let Some(ov) = overrides.iter().find(|ov| ov.split_once('=').is_some_and(|(k, _)| k.trim() == "env.kind")) {
        stages_fit_the_kind(&PathBuf::from(format!("--set {ov}")), &scenario)?;
    }
    Ok((scenario, text))
}

/// After `--set env.kind=...`: a curriculum stage of the file that sets another kind's fields
/// (written for the file's own kind) is an error naming the stage, the key and how to drop the
/// stages, rather than a kind mismatch inside a stage the user never wrote for the new kind.
fn stages_fit_the_kind(origin: &Path, s: &Scenario) -> Result<(), ScenarioError> {
    let kind = s.env.kind();
    for (k, stage) in s.curriculum.iter().enumerate() {
        let foreign = stage.set.keys().find_map(|key| {
            let mut parts = key.split('.');
            let table = (parts.next() == Some("env")).then(|| parts.next()).flatten()?;
            Kind::with_table(table).filter(|other| other.table != kind.table).map(|other| (key, other))
        });
        if let Some((key, other)) = foreign {
            return Err(ScenarioError {
                file: origin.to_path_buf(),
                line: 0,
                column: 0,
                field: format!("curriculum[{k}].set.{key}"),
                message: format!(
                    "curriculum stage `{}` sets `{key}`, a setting of kind `{}`, but the kind is now `{}`; \
                     drop the file's stages with --set curriculum=[] (or write a scenario with stages for `{}`)",
                    stage.name, other.kind, kind.kind, kind.kind
                ),
            });
        }
    }
    Ok(())
}

/// The scenario of curriculum stage `stage`: `base` (the run's resolved scenario text) with the
/// `set` tables of stages `0..=stage` applied in order. An invalid value names the stage.
pub fn stage_scenario(file: &Path, base: &Scenario, stage: usize) -> Result<Scenario, ScenarioError> {
    ramped_stage_scenario(file, base, stage, 1.0)
}

/// [`stage_scenario`] `fraction` of the way through the stage's ramp
/// ([`Stage::ramp_iterations`]): each numeric value of its `set` is the previous stage's
/// value plus `fraction` of the way to its own (integers rounded); 1 gives the stage's own.
pub fn ramped_stage_scenario(
    file: &Path,
    base: &Scenario,
    stage: usize,
    fraction: f64,
) -> Result<Scenario, ScenarioError> {
    let mut staged = without_stages(base);
    for (k, st) in base.curriculum.iter().take(stage + 1).enumerate() {
        staged = apply_stage(file, &staged, k, st, if k == stage { fraction } else { 1.0 })?;
    }
    staged.curriculum = base.curriculum.clone();
    Ok(staged)
}

/// Calls `visit` with each stage's index and scenario (its own settings, wholly applied),
/// in order, each stage applied to the one before it: time linear in the stages.
pub fn each_stage_scenario(
    file: &Path,
    base: &Scenario,
    mut visit: impl FnMut(usize, &Scenario) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    let mut staged = without_stages(base);
    for (k, st) in base.curriculum.iter().enumerate() {
        staged = apply_stage(file, &staged, k, st, 1.0)?;
        visit(k, &staged)?;
    }
    Ok(())
}

/// `previous` (a scenario without stages: the one before stage `k`) with stage `k`'s `set`
/// applied `fraction` of the way (1: wholly). An invalid value names the stage.
fn apply_stage(
    file: &Path,
    previous: &Scenario,
    k: usize,
    stage: &Stage,
    fraction: f64,
) -> Result<Scenario, ScenarioError> {
    if stage.set.is_empty() {
        return Ok(previous.clone());
    }
    let text = previous.to_toml();
    let before = if fraction < 1.0 { Some(text.parse::<toml::Table>().unwrap_or_default()) } else { None };
    let mut overrides = Vec::new();
    for (key, value) in &stage.set {
        let value = match (&before, value.as_float().or_else(|| value.as_integer().map(|v| v as f64))) {
            (Some(before), Some(to)) => {
                let from =
                    toml_path(before, key).and_then(|v| v.as_float().or_else(|| v.as_integer().map(|v| v as f64)));
                let Some(from) = from else {
                    return Err(ScenarioError {
                        file: file.to_path_buf(),
                        line: 0,
                        column: 0,
                        field: key.clone(),
                        message: "is ramped (`ramp_iterations`) but the stage before has no number there to ramp from"
                            .into(),
                    });
                };
                let at = from + fraction * (to - from);
                if value.is_integer() { toml::Value::Integer(at.round() as i64) } else { toml::Value::Float(at) }
            }
            _ => value.clone(),
        };
        overrides.push(format!("{key}={value}"));
    }
    let origin = file.with_file_name(format!(
        "{} (curriculum stage {k} `{}`)",
        file.file_name().and_then(|n| n.to_str()).unwrap_or("scenario"),
        stage.name
    ));
    overrides_in(&origin, &previous.base_dir, &text, &overrides).map(|(s, _)| s).map_err(|mut e| {
        // Name the stage rather than the `--set` the override machinery reports.
        e.file = origin.clone();
        e
    })
}

/// The value at dotted `key` (`env.left_turn.reward.jerk`) of `table`.
fn toml_path<'a>(table: &'a toml::Table, key: &str) -> Option<&'a toml::Value> {
    let mut parts = key.split('.');
    let mut value = table.get(parts.next()?)?;
    for p in parts {
        value = value.as_table()?.get(p)?;
    }
    Some(value)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_col_counts_from_one() {
        assert_eq!(line_col("ab\ncd", 0), (1, 1));
        assert_eq!(line_col("ab\ncd", 4), (2, 2));
    }

    #[test]
    fn resolved_scenarios_of_older_versions_upgrade() {
        let old = "[env]\nkind = \"navigation\"\n[env.navigation]\nagents = 2\n[env.left_turn]\ntimeout_s = 60.0\n\
                   [run]\nenvs = 3\noutput_dir = \"out\"\nname = \"x\"\nkeep_checkpoints = 5\n";
        assert!(parse(Path::new("old.toml"), old).is_err());
        let s = parse(Path::new("old.toml"), &upgrade_resolved(old)).unwrap();
        assert_eq!(s.env.config::<macrpo_native::NavigationKind>().map(|c| c.agents), Some(2));
        assert_eq!(
            (s.run.envs, s.output.dir.as_str(), s.output.name.as_str(), s.output.keep_checkpoints),
            (3, "out", "x", 5)
        );
        let new = s.to_toml();
        assert_eq!(upgrade_resolved(&new), new);
        // Before agent groups: one shared actor and the fixed divisor, as it was trained.
        let before_groups = "[env]\nkind = \"navigation\"\n[algorithm]\nbeta = 1.0\n";
        let s = parse(Path::new("old.toml"), &upgrade_resolved(before_groups)).unwrap();
        assert_eq!(s.algorithm.groups.by, macrpo_core::groups::Grouping::Shared);
        assert_eq!(s.algorithm.advantage_divisor, macrpo_core::config::AdvantageDivisor::PossibleAgents);
        let new = s.to_toml();
        assert_eq!(upgrade_resolved(&new), new, "today's resolved scenarios are left as they are");
        // `run.cluster.working_dir`: gone, and `upload` where it named a directory.
        let with_dir = |d: &str| new.replace("[run.cluster]\n", &format!("[run.cluster]\nworking_dir = \"{d}\"\n"));
        assert!(with_dir("").contains("working_dir"), "the resolved scenario has a [run.cluster] table");
        let s = parse(Path::new("old.toml"), &upgrade_resolved(&with_dir(""))).unwrap();
        assert!(!s.run.cluster.upload);
        let s = parse(Path::new("old.toml"), &upgrade_resolved(&with_dir("/data"))).unwrap();
        assert!(s.run.cluster.upload);
    }

    #[test]
    fn defaults_round_trip() {
        let s = parse(Path::new("x.toml"), "[env]\nkind = \"navigation\"\n").unwrap();
        let again = parse(Path::new("y.toml"), &s.to_toml()).unwrap();
        assert_eq!(s, again);
    }
}
