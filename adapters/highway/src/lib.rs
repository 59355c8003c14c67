//! highway-env's multi-agent intersection for the macrpo trainer: `kind = "highway"`, settings
//! in `[env.highway]` ([`HighwayConfig`]).
//!
//! The simulation runs inside the env workers of `macrpo-python`, several envs per worker
//! process and one worker per core (highway-env is pure Python: about 13 joint decisions a
//! second on one core here). This crate holds the scenario format and its checks, and the
//! adapter's Python half (`python/macrpo_highway.py`, and `python/macrpo_highway_config.py` that
//! makes highway-env's config of the settings), which it sends to each worker with the env's
//! settings: the worker knows nothing of highway-env. The controlled vehicles are the agents; each is
//! rewarded and terminated by itself (highway-env's `info["agents_rewards"]` and
//! `info["agents_terminated"]`), so a vehicle that crashes or arrives leaves while the others
//! drive on.

pub mod config;
pub mod kind;

pub use config::HighwayConfig;
pub use kind::HighwayKind;
