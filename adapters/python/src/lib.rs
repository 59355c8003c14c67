//! Python simulators for the macrpo trainer, without linking libpython.
//!
//! Python envs run in **worker processes** (`macrpo-env-worker`, crate `adapters/python-worker`,
//! the only program that embeds Python). Each worker hosts one or more env instances and is
//! driven over its stdin and stdout with the binary [`protocol`]. This crate is the trainer's
//! side: it finds the venv and the worker binary ([`locate`]), starts workers, and gives every
//! hosted env as a [`PythonEnv`], an ordinary [`macrpo_env::MultiAgentEnv`].
//!
//! Why processes: Python envs hold the GIL, and libsumo allows one simulation per process, so
//! parallel Python envs need processes; and the trainer keeps working on a machine without
//! Python.
//!
//! Faults: a Python exception comes back as an error with its traceback, the env and, where it
//! can be told, the agent. A worker that dies (SIGKILL, a segfault in a simulator) is restarted
//! with all its envs; each env whose episode was under way reports that episode as
//! [`macrpo_env::Transition::aborted`], and the trainer discards it.

pub mod client;
pub mod cluster;
pub mod config;
pub mod groups;
pub mod kind;
pub mod locate;
pub mod protocol;
mod watchdog;

pub use client::{Hosted, PythonAdapter, PythonEnv, Supervision, WorkerPool};
pub use config::PettingZooConfig;
pub use kind::PettingZooKind;

use macrpo_env::EnvError;

/// Errors of the bridge to Python.
#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    /// Something to install or build; the message is a one-line fix.
    #[error("{0}")]
    Setup(String),
    /// The worker could not be started.
    #[error("cannot start the env worker {program}: {source}")]
    Spawn {
        /// The worker binary.
        program: String,
        /// Why.
        source: std::io::Error,
    },
    /// The worker said something the protocol does not allow.
    #[error("worker protocol: {0}")]
    Protocol(String),
    /// Two agents of one declared group (the same name prefix) have different spaces.
    #[error(
        "agents {first} and {second} are both in group `{group}` (their names without the trailing `_<index>`) \
         but have different {what} spaces"
    )]
    GroupSpaces {
        /// The group.
        group: String,
        /// The group's first agent.
        first: String,
        /// The agent whose space differs from the first's.
        second: String,
        /// `observation` or `action`.
        what: &'static str,
    },
    /// The Ray cluster of `[run.cluster]` cannot run the workers; the message names the field.
    #[error("{0}")]
    Cluster(String),
    /// The worker died and could not be brought back.
    #[error("{0}")]
    Died(String),
    /// The env raised a Python exception.
    #[error("{} in {}: {}", .0.exception, .0.phase, .0.message)]
    Python(Box<PythonException>),
    /// The env's spec has a space nothing can be learned from (its settings made it so).
    #[error("{0}")]
    Env(EnvError),
    /// Reading or writing the pipes failed.
    #[error("worker pipe: {0}")]
    Io(#[from] std::io::Error),
}

/// A Python exception raised inside a worker.
#[derive(Debug, Clone, PartialEq)]
pub struct PythonException {
    /// `create`, `reset` or `step`.
    pub phase: String,
    /// The exception's class name.
    pub exception: String,
    /// Its message.
    pub message: String,
    /// The whole formatted traceback.
    pub traceback: String,
    /// The agent concerned, when the adapter could tell.
    pub agent: Option<String>,
    /// Set for a ModuleNotFoundError: the module.
    pub missing_module: Option<String>,
    /// Set for an adapter's config error (an exception with a `field` attribute): the dotted
    /// field of the env's settings it concerns.
    pub field: Option<String>,
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, BridgeError>;

impl BridgeError {
    /// A config error's field seen from the scenario: `field` becomes `table.field`.
    pub fn within(mut self, table: &str) -> Self {
        if let BridgeError::Python(e) = &mut self
            && let Some(field) = &mut e.field
        {
            *field = if field.is_empty() { table.to_string() } else { format!("{table}.{field}") };
        }
        self
    }

    /// As an env error of env `env` (a label naming the env kind, worker and slot).
    pub fn into_env_error(self, env: &str, venv: &std::path::Path) -> EnvError {
        match self {
            BridgeError::Python(e) if e.field.is_some() => EnvError::Config {
                env: env.to_string(),
                detail: format!("`{}`: {}", e.field.unwrap_or_default(), e.message),
            },
            BridgeError::Python(e) => match e.missing_module {
                Some(module) => EnvError::Config {
                    env: env.to_string(),
                    detail: format!(
                        "Python cannot import `{module}` from the venv {} ({}); check the module name, \
                         or run scripts/setup-python.sh to install the simulators",
                        venv.display(),
                        e.message
                    ),
                },
                None if e.traceback.trim().is_empty() => EnvError::Simulator {
                    env: env.to_string(),
                    agent: e.agent,
                    message: format!("Python {} in {}: {}", e.exception, e.phase, e.message),
                },
                None => EnvError::Simulator {
                    env: env.to_string(),
                    agent: e.agent,
                    message: format!(
                        "Python {} in {}: {}\nPython traceback:\n{}",
                        e.exception,
                        e.phase,
                        e.message,
                        e.traceback.trim_end()
                    ),
                },
            },
            BridgeError::Setup(detail) | BridgeError::Cluster(detail) => {
                EnvError::Config { env: env.to_string(), detail }
            }
            e @ BridgeError::GroupSpaces { .. } => EnvError::Config { env: env.to_string(), detail: e.to_string() },
            BridgeError::Env(EnvError::Space { agent, what, detail, .. }) => {
                EnvError::Space { env: env.to_string(), agent, what, detail }
            }
            other => EnvError::Simulator { env: env.to_string(), agent: None, message: other.to_string() },
        }
    }
}
