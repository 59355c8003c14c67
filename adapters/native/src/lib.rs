//! Native Rust environments, needing no Python: the paper's cooperative navigation and its
//! unprotected left turn (DeepDrive-Zero's intersection).

pub mod kinds;
pub mod left_turn;
pub mod navigation;

pub use kinds::{LeftTurnKind, NavigationKind};
pub use left_turn::{LeftTurn, LeftTurnActions, LeftTurnConfig};
pub use navigation::{Navigation, NavigationConfig};

use macrpo_env::FieldError;

/// Errors of the native envs.
#[derive(Debug, thiserror::Error)]
pub enum NativeError {
    /// A configuration field is out of range.
    #[error("invalid env configuration: {0}")]
    Config(#[from] FieldError),
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, NativeError>;
