//! The `macrpo` command's library: scenario files, run directories, recordings, plots and
//! benchmarks. The binary in `main.rs` is a thin layer over these; the integration tests in
//! `tests/` drive them directly.

pub mod ablate;
pub mod bench;
pub mod doctor;
pub mod envs;
pub mod plot;
pub mod record;
pub mod run;
pub mod scenario;
pub mod schema;
