//! Scenario files: TOML with `[env]`, `[algorithm]` and `[run]` sections.
//!
//! Every mistake (bad syntax, unknown key, wrong type, value out of range, missing file, bad
//! `--set` override) is a [`ScenarioError`] that names the file, line, column and field.

use macrpo_core::{AlgorithmConfig, RunConfig};
use macrpo_native::NavigationConfig;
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

/// Which simulator a scenario drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum EnvKind {
    /// The native cooperative navigation (`[env.navigation]`).
    #[default]
    Navigation,
    /// The native unprotected left turn, DeepDrive-Zero's intersection (`[env.left_turn]`).
    LeftTurn,
    /// Any PettingZoo Parallel env, run in Python env workers (`[env.pettingzoo]`).
    #[serde(rename = "pettingzoo")]
    PettingZoo,
}

impl EnvKind {
    /// The name scenario files use.
    pub fn name(self) -> &'static str {
        match self {
            EnvKind::Navigation => "navigation",
            EnvKind::LeftTurn => "left-turn",
            EnvKind::PettingZoo => "pettingzoo",
        }
    }
}

/// The `[env]` section: the simulator and its settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct EnvSection {
    /// Which simulator (`navigation`, `left-turn` or `pettingzoo`).
    pub kind: EnvKind,
    /// Settings of the navigation env (used when `kind = "navigation"`).
    #[serde(default)]
    pub navigation: NavigationConfig,
    /// Settings of the left-turn env (used when `kind = "left-turn"`).
    #[serde(default)]
    pub left_turn: macrpo_native::LeftTurnConfig,
    /// Settings of a PettingZoo env (used when `kind = "pettingzoo"`).
    #[serde(default, skip_serializing_if = "is_default")]
    pub pettingzoo: macrpo_python::PettingZooConfig,
}

fn is_default<T: Default + PartialEq>(v: &T) -> bool {
    *v == T::default()
}

/// A whole scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Short name, used for run directories.
    #[serde(default)]
    pub name: String,
    /// Free text for people.
    #[serde(default)]
    pub description: String,
    /// The simulator.
    pub env: EnvSection,
    /// MACRPO's hyperparameters (defaults: the paper's navigation column).
    #[serde(default)]
    pub algorithm: AlgorithmConfig,
    /// Collection, length, seed and outputs of the run.
    #[serde(default)]
    pub run: RunConfig,
    /// Curriculum stages, in order (empty: no curriculum). Stage k's settings are the file's with
    /// the `set` tables of stages 0..=k applied in order.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub curriculum: Vec<Stage>,
}

/// One curriculum stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct Stage {
    /// Shown in the progress bar and written to `metrics.csv`.
    pub name: String,
    /// Env fields this stage sets, by dotted name under `env.` (reward weights, termination
    /// rules, env parameters), e.g. `"env.left_turn.reward.jerk" = 3.3e-6`.
    #[serde(default)]
    pub set: std::collections::BTreeMap<String, toml::Value>,
    /// When to move on to the next stage; none: stay (the last stage needs none).
    #[serde(default)]
    pub promote: Option<Promotion>,
}

/// When a stage hands over to the next one: after `after_iterations` iterations in the stage,
/// or once the evaluation `metric` was at least `at_least` in each of the last `window`
/// evaluations, whichever comes first.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct Promotion {
    /// Iterations in the stage after which it ends (0: no limit).
    #[serde(default)]
    pub after_iterations: usize,
    /// `score` (the evaluation's mean score) or one of the env's episode metrics, e.g.
    /// `success`; empty: no metric rule.
    #[serde(default)]
    pub metric: String,
    /// Threshold of the metric (its units).
    #[serde(default)]
    pub at_least: f64,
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

    /// Range checks of every section; the error is `(dotted field, message)`.
    pub fn validate(&self) -> Result<(), (String, String)> {
        self.algorithm.validate().map_err(|(f, m)| (format!("algorithm.{f}"), m))?;
        self.run.validate().map_err(|(f, m)| (format!("run.{f}"), m))?;
        match self.env.kind {
            EnvKind::Navigation => {
                self.env.navigation.validate().map_err(|(f, m)| (format!("env.navigation.{f}"), m))?
            }
            EnvKind::LeftTurn => self.env.left_turn.validate().map_err(|(f, m)| (format!("env.left_turn.{f}"), m))?,
            EnvKind::PettingZoo => {
                self.env.pettingzoo.validate().map_err(|(f, m)| (format!("env.pettingzoo.{f}"), m))?
            }
        }
        for (k, stage) in self.curriculum.iter().enumerate() {
            let at = |f: &str| format!("curriculum[{k}].{f}");
            if stage.name.trim().is_empty() {
                return Err((at("name"), "must not be empty".into()));
            }
            if let Some(key) = stage.set.keys().find(|key| !key.starts_with("env.")) {
                return Err((
                    at(&format!("set.{key}")),
                    "a stage sets env fields only (names starting with `env.`)".into(),
                ));
            }
            if let Some(p) = &stage.promote {
                if p.after_iterations == 0 && p.metric.is_empty() {
                    return Err((at("promote"), "needs `after_iterations` or a `metric`".into()));
                }
                if !p.metric.is_empty() && (p.window == 0 || !p.at_least.is_finite()) {
                    return Err((at("promote"), "needs `window` >= 1 and a finite `at_least`".into()));
                }
            }
        }
        Ok(())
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
    fn walk(prefix: &str, table: &toml_edit::Table, out: &mut Vec<KeyAt>) {
        for (k, item) in table.iter() {
            let path = if prefix.is_empty() { k.to_string() } else { format!("{prefix}.{k}") };
            let start = table.key(k).and_then(|key| key.span()).or_else(|| item.as_table().and_then(|t| t.span()));
            if let Some(span) = start {
                out.push((path.clone(), span.start));
            }
            if let Some(t) = item.as_table() {
                walk(&path, t, out);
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
    parse_in(file, &base_dir(file), text)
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
    let scenario: Scenario = toml::from_str(text).map_err(|e| {
        let offset = e.span().map(|s| s.start);
        let field = offset.and_then(|o| field_at(&spans, o)).unwrap_or_default();
        located(file, text, offset, field, first_line(e.message()))
    })?;
    let locate = |(field, msg): (String, String)| {
        let offset = span_of(&spans, &field);
        located(file, text, offset.or(Some(0)), field, msg)
    };
    scenario.validate().map_err(locate)?;
    let mut scenario = scenario;
    if scenario.env.kind == EnvKind::PettingZoo {
        scenario.env.pettingzoo.resolve_paths(base).map_err(|(f, m)| locate((format!("env.pettingzoo.{f}"), m)))?;
    }
    Ok(scenario)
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

/// Applies `KEY=VALUE` overrides (`run.iterations=3`, `algorithm.variant=ff-nic`) to scenario
/// text, validating after each, and returns the new scenario and text. A value that is not a
/// TOML value (`ff-nic`) is taken as a string.
pub fn apply_overrides(file: &Path, text: &str, overrides: &[String]) -> Result<(Scenario, String), ScenarioError> {
    let mut text = text.to_string();
    let base = base_dir(file);
    let mut scenario = parse(file, &text)?;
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
        let new_text = doc.to_string();
        scenario = parse_in(&origin, &base, &new_text).map_err(|mut e| {
            // Positions in the rewritten text mean nothing to the user: the override is the place.
            e.line = 0;
            e.column = 0;
            e
        })?;
        text = new_text;
    }
    Ok((scenario, text))
}

/// Worker processes a PettingZoo scenario uses: `workers`, or one per core, at most one per env.
pub fn python_workers(s: &Scenario) -> usize {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let w = if s.env.pettingzoo.workers == 0 { cores } else { s.env.pettingzoo.workers };
    w.clamp(1, s.run.envs.max(1))
}

/// Makes the envs a scenario names: env `index` of a run is training env `index` below
/// `run.envs` and evaluation env `index - run.envs` above. Python envs go to worker processes
/// in contiguous blocks (the training envs split evenly, and the evaluation envs), so that the
/// threads stepping neighbouring envs mostly talk to different workers.
pub fn env_factory(s: &Scenario) -> impl Fn(usize) -> macrpo_core::Result<Box<dyn macrpo_env::MultiAgentEnv>> + use<> {
    let env = s.env.clone();
    let train_envs = s.run.envs.max(1);
    let eval_envs = s.run.eval_episodes.clamp(1, train_envs);
    let workers = python_workers(s);
    let pool: std::sync::Mutex<Option<macrpo_python::WorkerPool>> = std::sync::Mutex::new(None);
    move |index| match env.kind {
        EnvKind::PettingZoo => {
            let label = env.pettingzoo.kind_label();
            let mut guard = pool.lock().unwrap_or_else(|e| e.into_inner());
            let p = match guard.take() {
                Some(p) => guard.insert(p),
                None => guard.insert(macrpo_python::WorkerPool::new(env.pettingzoo.clone(), workers).map_err(|e| {
                    let venv = macrpo_python::locate::find_venv().unwrap_or_default();
                    macrpo_core::CoreError::Env(e.into_env_error(&label, &venv))
                })?),
            };
            let worker = if index < train_envs {
                index * workers / train_envs
            } else {
                ((index - train_envs) * workers / eval_envs).min(workers - 1)
            };
            Ok(Box::new(p.make(worker)?) as Box<dyn macrpo_env::MultiAgentEnv>)
        }
        EnvKind::Navigation => {
            let e = macrpo_native::Navigation::new(env.navigation.clone())
                .map_err(|e| macrpo_core::CoreError::Config { field: "env.navigation".into(), msg: e.to_string() })?;
            Ok(Box::new(e) as Box<dyn macrpo_env::MultiAgentEnv>)
        }
        EnvKind::LeftTurn => {
            let e = macrpo_native::LeftTurn::new(env.left_turn.clone())
                .map_err(|e| macrpo_core::CoreError::Config { field: "env.left_turn".into(), msg: e.to_string() })?;
            Ok(Box::new(e) as Box<dyn macrpo_env::MultiAgentEnv>)
        }
    }
}

/// The scenario of curriculum stage `stage`: `base` (the run's resolved scenario text) with the
/// `set` tables of stages `0..=stage` applied in order. An invalid value names the stage.
pub fn stage_scenario(file: &Path, base: &Scenario, stage: usize) -> Result<Scenario, ScenarioError> {
    let text = base.to_toml();
    let mut overrides = Vec::new();
    for st in base.curriculum.iter().take(stage + 1) {
        for (key, value) in &st.set {
            overrides.push(format!("{key}={value}"));
        }
    }
    if overrides.is_empty() {
        return Ok(base.clone());
    }
    let name = base.curriculum.get(stage).map_or("", |st| st.name.as_str());
    let origin = file.with_file_name(format!(
        "{} (curriculum stage {stage} `{name}`)",
        file.file_name().and_then(|n| n.to_str()).unwrap_or("scenario")
    ));
    apply_overrides(&origin, &text, &overrides).map(|(s, _)| s).map_err(|mut e| {
        // Name the stage rather than the `--set` the override machinery reports.
        e.file = origin.clone();
        e
    })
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
    fn defaults_round_trip() {
        let s = parse(Path::new("x.toml"), "[env]\nkind = \"navigation\"\n").unwrap();
        let again = parse(Path::new("y.toml"), &s.to_toml()).unwrap();
        assert_eq!(s, again);
    }
}
