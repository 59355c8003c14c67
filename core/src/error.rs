//! The core's one error type.

use macrpo_env::FieldError;

/// Errors of the core.
#[derive(Debug, thiserror::Error)]
pub enum CoreError {
    /// A tensor operation failed.
    #[error("tensor error: {0}")]
    Tensor(candle_core::Error),
    /// The env failed.
    #[error(transparent)]
    Env(#[from] macrpo_env::EnvError),
    /// A configuration value is unusable (the field is dotted from the scenario's top level).
    #[error("invalid configuration: {0}")]
    Config(FieldError),
    /// A checkpoint could not be written or read.
    #[error("checkpoint {0}")]
    Checkpoint(String),
    /// A network or optimizer tensor holds NaN or infinite numbers, so it is not checkpointed.
    #[error(
        "after iteration {iteration}, tensor `{tensor}` holds NaN or infinite numbers; it was not checkpointed and \
         the run stops with its newest checkpoint (resuming would repeat the same iterations: lower \
         `algorithm.actor_lr`, `algorithm.critic_lr` or `algorithm.max_grad_norm` and start a new run)"
    )]
    NonFiniteWeights {
        /// The tensor's checkpoint name.
        tensor: String,
        /// Completed iterations when it was found.
        iteration: usize,
    },
    /// An evaluation env lost every one of its last `count` episodes.
    #[error(
        "evaluation env {env} lost {count} episodes in a row (its simulator died, hung or returned NaN or \
         infinite numbers each time; see the warnings above); evaluation stops rather than play it for ever"
    )]
    EpisodesLost {
        /// The evaluation env's index.
        env: usize,
        /// Episodes lost in a row.
        count: usize,
    },
    /// `MACRPO_ISA` names an instruction set that is unknown or that this CPU cannot run.
    #[error("{0}")]
    InstructionSet(String),
    /// An environment variable of the process holds a value it does not take.
    #[error("{0}")]
    Environment(String),
    /// A fused kernel was called with inconsistent shapes (a bug, reported rather than panicking).
    #[error("fused kernel: {0}")]
    Kernel(String),
    /// The critic's meta-trajectory needs an agent order per env (`Rollout::agent_order`,
    /// from [`crate::rollout::agent_orders`]) and the rollout has another number of them.
    #[error("rollout has {got} agent orders for {envs} envs: set Rollout::agent_order (rollout::agent_orders)")]
    AgentOrders {
        /// Orders present.
        got: usize,
        /// Envs of the rollout.
        envs: usize,
    },
}

/// Result alias of the core.
pub type Result<T> = std::result::Result<T, CoreError>;

// By hand rather than `#[from]`, which would also make the wrapped error the `source`: its
// text is already in the message, and `{:#}` chains would print it twice.
impl From<FieldError> for CoreError {
    fn from(e: FieldError) -> Self {
        CoreError::Config(e)
    }
}

impl From<candle_core::Error> for CoreError {
    fn from(e: candle_core::Error) -> Self {
        CoreError::Tensor(e)
    }
}
