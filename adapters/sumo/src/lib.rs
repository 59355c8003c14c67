//! SUMO traffic-signal control for the macrpo trainer: `kind = "sumo"`, settings in
//! `[env.sumo]` ([`SumoConfig`]).
//!
//! The simulation runs on libsumo inside the env workers of `macrpo-python`, exactly one per
//! worker process (libsumo allows no more), so E envs are E processes stepping in parallel.
//! This crate holds the scenario format and its checks, and the adapter's Python half
//! (`python/macrpo_sumo.py`), which it sends to each worker with the env's settings: the
//! worker knows nothing of SUMO. Signals are agents choosing their next green phase every
//! decision interval; the adapter inserts yellow (and all-red where the program has it),
//! enforces minimum and maximum green and masks the phases a signal may not choose.

pub mod config;
pub mod kind;

pub use config::SumoConfig;
pub use kind::SumoKind;
