//! Env kinds: what an adapter crate implements so that a scenario file can name its simulator.
//!
//! A scenario's `[env]` section is one tagged choice: `kind = "navigation"` selects the kind
//! whose [`EnvKind::KIND`] is `navigation`, and its settings live in the one table
//! `[env.<TABLE>]`, deserialized into [`EnvKind::Config`]. The kind checks its config
//! ([`EnvKind::validate`]), names the files it refers to ([`EnvKind::visit_paths`], so the
//! trainer can check them, copy them into a run directory and resolve them relative to the
//! scenario file), and makes the training and evaluation envs of a run
//! ([`EnvKind::factory`]). The CLI holds one registration line per kind, from which it also
//! builds the JSON Schema of the `[env]` section (`macrpo scenario schema`).

use crate::{MultiAgentEnv, Result};
use schemars::JsonSchema;
use serde::Serialize;
use serde::de::DeserializeOwned;
use std::path::PathBuf;

/// A configuration value that is wrong: the dotted field (relative to the section that was
/// checked) and what is wrong with it. The one error shape of every config's validation.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("`{field}` {message}")]
pub struct FieldError {
    /// Dotted field name, e.g. `agents` or `reward.jerk`.
    pub field: String,
    /// What is wrong, e.g. `must be at least 1`.
    pub message: String,
}

impl FieldError {
    /// `field` is wrong because of `message`.
    pub fn new(field: impl Into<String>, message: impl Into<String>) -> Self {
        FieldError { field: field.into(), message: message.into() }
    }

    /// The same error seen from the enclosing section: `field` becomes `prefix.field`.
    pub fn within(mut self, prefix: &str) -> Self {
        self.field = if self.field.is_empty() { prefix.to_string() } else { format!("{prefix}.{}", self.field) };
        self
    }
}

/// The envs a run asks for: `train` training envs, then `eval` evaluation envs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EnvPlan {
    /// Training envs E (indices `0..train`).
    pub train: usize,
    /// Evaluation envs (indices `train..train + eval`).
    pub eval: usize,
}

impl EnvPlan {
    /// Whether env `index` of this plan is an evaluation env, and its position among its role.
    pub fn role(&self, index: usize) -> (bool, usize) {
        if index < self.train { (false, index) } else { (true, index - self.train) }
    }
}

/// Makes env `index` of a run (see [`EnvPlan`]). Called from one thread at a time, in index
/// order for the training envs and then the evaluation envs; a kind may be asked for the
/// evaluation envs only (evaluating a checkpoint).
pub type EnvFactory = Box<dyn Fn(usize) -> Result<Box<dyn MultiAgentEnv>> + Send + Sync>;

/// Runs on every env-stepping thread as it starts, with the thread's index (e.g. pins it to the
/// CPU of the worker process it mostly talks to).
pub type ThreadStart = Box<dyn Fn(usize) + Send + Sync>;

/// What a path named by a config refers to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PathUse {
    /// A file that must exist (a hook script): copied into run directories, so a run directory
    /// moved to another machine still has it.
    File,
    /// A directory (an import path): referenced, not copied.
    Directory,
    /// A file that must exist but names other files relative to itself (a `.sumocfg`):
    /// referenced by its absolute path, not copied.
    Referenced,
}

/// One simulator as scenario files name it. Implemented by a unit type in the adapter crate,
/// e.g. `macrpo_native::NavigationKind`.
pub trait EnvKind: 'static {
    /// The value of `kind` in a scenario's `[env]` section, e.g. `left-turn`.
    const KIND: &'static str;
    /// The table under `[env]` holding the settings, e.g. `left_turn` for `[env.left_turn]`.
    const TABLE: &'static str;
    /// Whether its envs run in env worker processes (simulators hosted by Python): a run then
    /// needs the venv of `scripts/setup-python.sh` and the env worker binary
    /// (`macrpo scenario needs` says so to the scripts). Native kinds keep the default.
    const ENV_WORKERS: bool = false;
    /// The settings (`deny_unknown_fields`, a `Default`, units in the doc comments). Its JSON
    /// Schema (derived with `schemars`, the doc comments becoming descriptions) is the schema of
    /// the kind's table in `macrpo scenario schema`, so the derive must follow the serde
    /// attributes: keep the two in step.
    type Config: Serialize
        + DeserializeOwned
        + JsonSchema
        + Default
        + Clone
        + PartialEq
        + std::fmt::Debug
        + Send
        + Sync
        + 'static;

    /// Range checks of a parsed config; the field is relative to the kind's table.
    fn validate(config: &Self::Config) -> std::result::Result<(), FieldError>;

    /// Settings of a valid config that cannot have any effect, or that very likely mean
    /// something else than they do (`macrpo scenario check` and `train` print them as
    /// warnings); the field is relative to the kind's table. None by default.
    fn warnings(config: &Self::Config) -> Vec<FieldError> {
        let _ = config;
        Vec::new()
    }

    /// Calls `visit` with every path the config names (field, what it is, the path as written,
    /// which `visit` may rewrite: relative paths are relative to the scenario file). The default
    /// names none.
    fn visit_paths(
        config: &mut Self::Config,
        visit: &mut dyn FnMut(&str, PathUse, &mut PathBuf) -> std::result::Result<(), FieldError>,
    ) -> std::result::Result<(), FieldError> {
        let _ = (config, visit);
        Ok(())
    }

    /// The maker of a run's envs, with every path in `config` already absolute.
    fn factory(config: &Self::Config, plan: EnvPlan) -> Result<EnvFactory>;

    /// What every env-stepping thread runs as it starts (none by default).
    fn thread_start(config: &Self::Config) -> Option<ThreadStart> {
        let _ = config;
        None
    }

    /// Names of the controllers that can drive the env in the agents' place, for `macrpo eval
    /// --baseline NAME` (e.g. SUMO's `fixed-time`); none by default.
    fn baselines() -> &'static [&'static str] {
        &[]
    }

    /// The config in which baseline `name` drives the env (the agents' actions are then
    /// ignored; observations, rewards and episode metrics are as usual); `None` for a name not
    /// in [`EnvKind::baselines`].
    fn with_baseline(config: &Self::Config, name: &str) -> Option<Self::Config> {
        let _ = (config, name);
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn field_errors_nest() {
        let e = FieldError::new("jerk", "must be >= 0").within("reward").within("env.left_turn");
        assert_eq!(e.field, "env.left_turn.reward.jerk");
        assert_eq!(e.to_string(), "`env.left_turn.reward.jerk` must be >= 0");
        assert_eq!(FieldError::new("", "bad").within("env").field, "env");
    }

    #[test]
    fn plan_roles() {
        let p = EnvPlan { train: 3, eval: 2 };
        assert_eq!(p.role(2), (false, 2));
        assert_eq!(p.role(4), (true, 1));
    }
}
