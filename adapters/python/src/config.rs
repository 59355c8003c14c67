//! `[env.pettingzoo]`: which PettingZoo Parallel env to run and how.

use crate::Supervision;
use macrpo_env::{FieldError, PathUse};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::PathBuf;

/// A PettingZoo Parallel env, made in each worker as `module.constructor(**kwargs)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct PettingZooConfig {
    /// Python module holding the env, e.g. `pettingzoo.sisl.multiwalker_v10` or `mpe2.simple_spread_v3`.
    pub module: String,
    /// The module's function or class that makes a Parallel env.
    pub constructor: String,
    /// Keyword arguments of the constructor (a TOML table becomes a dict, arrays lists).
    pub kwargs: BTreeMap<String, serde_json::Value>,
    /// Directories put in front of `sys.path`, for modules of your own (relative paths are
    /// relative to the scenario file).
    pub python_path: Vec<PathBuf>,
    /// `FILE.py:FUNCTION`, called with the env when an episode ends; it returns a dict of
    /// numbers that evaluation reports as episode metrics (relative to the scenario file; empty:
    /// none).
    pub episode_metrics: String,
    /// `FILE.py:FUNCTION`, called with the env after every reset and step that `macrpo record`
    /// draws; it returns the scene as a dict in the serde form of `macrpo_env::Scene` (relative
    /// to the scenario file; empty: the env cannot be recorded).
    pub scene: String,
    /// Name of the env in messages and recordings (empty: the module's last component).
    pub name: String,
    /// Append `k / N` (agent k of N possible agents) to every observation, as the observation's
    /// last number: parameter sharing then can tell agents apart (the MACRPO paper's multiwalker
    /// observation had it as its 32nd element; PettingZoo's v10 dropped it).
    pub append_agent_index: bool,
    /// Worker processes hosting the envs (0: one per core, never more than envs).
    pub workers: usize,
    /// Pin worker k, and env thread k, to CPU k of those this process may use. Envs go to
    /// workers in contiguous blocks and the env threads mostly split them the same way, so a
    /// request and its reply mostly stay on one core, which on a VM makes a round trip much
    /// cheaper (BENCHMARKS.md; work stealing can still hand a thread another worker's env: that
    /// costs speed, not correctness). Turn it off to run several trainings on one machine.
    pub pin_cpus: bool,
    /// Worker restarts after crashes allowed per worker before the run stops with an error.
    pub max_restarts: usize,
    /// Seconds a worker may take to answer one step or reset (making the env has
    /// `create_timeout_s`) before it is taken for hung: it is killed and restarted like a crashed one, and its
    /// episodes are discarded (0: wait for ever).
    pub reply_timeout_s: f64,
    /// Seconds a worker may take to make one env (start Python, import the simulator, load
    /// its network) before it is taken for hung and killed (0: wait for ever). Apart from
    /// `reply_timeout_s` because a start can take far longer than a step.
    pub create_timeout_s: f64,
}

impl Default for PettingZooConfig {
    fn default() -> Self {
        PettingZooConfig {
            module: String::new(),
            constructor: "parallel_env".into(),
            kwargs: BTreeMap::new(),
            python_path: Vec::new(),
            episode_metrics: String::new(),
            scene: String::new(),
            name: String::new(),
            append_agent_index: false,
            workers: 0,
            pin_cpus: Supervision::default().pin_cpus,
            max_restarts: Supervision::default().max_restarts,
            reply_timeout_s: Supervision::default().reply_timeout_s,
            create_timeout_s: Supervision::default().create_timeout_s,
        }
    }
}

impl PettingZooConfig {
    /// Range checks; the field is relative to `[env.pettingzoo]`.
    pub fn validate(&self) -> Result<(), FieldError> {
        self.supervision().validate()?;
        let dotted = |s: &str| {
            !s.is_empty() && s.split('.').all(|p| !p.is_empty() && p.chars().all(|c| c.is_alphanumeric() || c == '_'))
        };
        if !dotted(&self.module) {
            return Err(FieldError::new(
                "module",
                format!("`{}` is not a Python module name such as pettingzoo.sisl.multiwalker_v10", self.module),
            ));
        }
        if !dotted(&self.constructor) || self.constructor.contains('.') {
            return Err(FieldError::new("constructor", format!("`{}` is not a Python name", self.constructor)));
        }
        for (field, hook) in [("episode_metrics", &self.episode_metrics), ("scene", &self.scene)] {
            if !hook.is_empty() {
                let (file, function) = hook.rsplit_once(':').unwrap_or(("", ""));
                if file.is_empty() || function.is_empty() {
                    return Err(FieldError::new(field, format!("`{hook}` is not FILE.py:FUNCTION")));
                }
            }
        }
        Ok(())
    }

    /// Calls `visit` with the import directories and the hook files (see
    /// [`macrpo_env::EnvKind::visit_paths`]); a rewritten hook path keeps its `:FUNCTION`.
    pub fn visit_paths(
        &mut self,
        visit: &mut dyn FnMut(&str, PathUse, &mut PathBuf) -> Result<(), FieldError>,
    ) -> Result<(), FieldError> {
        for (k, p) in self.python_path.iter_mut().enumerate() {
            visit(&format!("python_path[{k}]"), PathUse::Directory, p)?;
        }
        for (field, hook) in [("episode_metrics", &mut self.episode_metrics), ("scene", &mut self.scene)] {
            if let Some((file, function)) = hook.rsplit_once(':') {
                let mut path = PathBuf::from(file);
                visit(field, PathUse::File, &mut path)?;
                *hook = format!("{}:{function}", path.display());
            }
        }
        Ok(())
    }

    /// The kind shown in messages, e.g. `pettingzoo pettingzoo.sisl.multiwalker_v10`.
    pub fn kind_label(&self) -> String {
        format!("pettingzoo {}", self.module)
    }

    /// Worker processes a run with `train_envs` training envs uses: `workers`, or one per
    /// core, at least 1 and at most one per training env.
    pub fn worker_count(&self, train_envs: usize) -> usize {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let w = if self.workers == 0 { cores } else { self.workers };
        w.clamp(1, train_envs.max(1))
    }
}

crate::supervision_of!(PettingZooConfig);
