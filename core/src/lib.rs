//! MACRPO (Multi-Agent Cooperative Recurrent Policy Optimization): the shared LSTM actor, the
//! centralized critic over the meta-trajectory, the joint advantage and returns of eq. 3-6,
//! and the PPO update. Depends on no simulator and no Python: envs come in through the
//! [`macrpo_env::MultiAgentEnv`] trait.

pub mod advantage;
pub mod bench;
pub mod checkpoint;
pub mod config;
pub mod episode;
pub mod error;
pub mod float_mode;
pub mod fused;
pub mod groups;
pub mod inference;
pub mod nn;
pub mod policy;
pub mod ppo;
pub mod reward_scale;
pub mod rollout;
pub mod trainer;

pub use config::{AlgorithmConfig, Variant};
pub use error::{CoreError, Result};
pub use trainer::{EvalAction, EvalPolicy, EvalReport, IterationReport, RunConfig, Trainer};
