//! The `macrpo` command's library: scenario files, run directories, recordings, plots and
//! benchmarks. The binary in `main.rs` is a thin layer over these; the integration tests in
//! `tests/` drive them directly.

pub mod ablate;
pub mod bench;
pub mod doctor;
pub mod envs;
pub mod logging;
pub mod plot;
pub mod record;
pub mod recover;
pub mod run;
pub mod scenario;
pub mod schema;

/// Standard output was closed before the command finished writing to it (`macrpo ... | head`).
/// The command stops there and `macrpo` exits quietly with status 0, as ripgrep does, instead of
/// panicking in `println!`. Only writes to standard output give this error, so a worker's closed
/// pipe is never mistaken for it.
#[derive(Debug, thiserror::Error)]
#[error("writing to standard output: {0}")]
pub struct StdoutClosed(#[from] pub std::io::Error);

impl StdoutClosed {
    /// True when `e` (or an error it wraps) says standard output was closed.
    pub fn is_in(e: &anyhow::Error) -> bool {
        e.chain().any(|c| c.downcast_ref::<StdoutClosed>().is_some())
    }
}

/// `print!` to standard output that returns `Err(StdoutClosed)` from the enclosing function
/// (which returns an `anyhow::Result`) instead of panicking when the pipe is closed.
#[macro_export]
macro_rules! out {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        write!(std::io::stdout().lock(), $($arg)*).map_err($crate::StdoutClosed::from)?
    }};
}

/// `println!` to standard output that returns `Err(StdoutClosed)` from the enclosing function
/// (which returns an `anyhow::Result`) instead of panicking when the pipe is closed.
#[macro_export]
macro_rules! outln {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        writeln!(std::io::stdout().lock(), $($arg)*).map_err($crate::StdoutClosed::from)?
    }};
}
