//! Native Rust environments, needing no Python: the paper's cooperative navigation and its
//! unprotected left turn (DeepDrive-Zero's intersection).

pub mod left_turn;
pub mod navigation;

pub use left_turn::{LeftTurn, LeftTurnActions, LeftTurnConfig};
pub use navigation::{Navigation, NavigationConfig};

/// Errors of the native envs.
#[derive(Debug, thiserror::Error)]
pub enum NativeError {
    /// A configuration field is out of range.
    #[error("invalid env configuration: field `{field}` {msg}")]
    Config {
        /// The field's name.
        field: String,
        /// What is wrong.
        msg: String,
    },
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, NativeError>;
