//! MACRPO (Multi-Agent Cooperative Recurrent Policy Optimization): the shared LSTM actor, the
//! centralized critic over the meta-trajectory, the joint advantage and returns of eq. 3-6,
//! and the PPO update. Depends on no simulator and no Python: envs come in through the
//! [`macrpo_env::MultiAgentEnv`] trait.

pub mod advantage;
pub mod bench;
pub mod checkpoint;
pub mod config;
pub mod fused;
pub mod nn;
pub mod policy;
pub mod ppo;
pub mod rollout;
pub mod trainer;

pub use config::{AlgorithmConfig, Variant};
pub use trainer::{EvalPolicy, EvalReport, IterationReport, RunConfig, Trainer};

/// Errors of the core.
#[derive(Debug, thiserror::Error)]
pub enum CoreError {
    /// A tensor operation failed.
    #[error("tensor error: {0}")]
    Tensor(#[from] candle_core::Error),
    /// The env failed.
    #[error(transparent)]
    Env(#[from] macrpo_env::EnvError),
    /// A configuration value is unusable.
    #[error("invalid configuration: `{field}` {msg}")]
    Config {
        /// Dotted field name.
        field: String,
        /// What is wrong.
        msg: String,
    },
    /// A checkpoint could not be written or read.
    #[error("checkpoint {0}")]
    Checkpoint(String),
    /// A fused kernel was called with inconsistent shapes (a bug, reported rather than panicking).
    #[error("fused kernel: {0}")]
    Kernel(String),
}

/// Result alias of the core.
pub type Result<T> = std::result::Result<T, CoreError>;
