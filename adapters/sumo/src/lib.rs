//! SUMO traffic signals and vehicles for the macrpo trainer: `kind = "sumo"`, settings in
//! `[env.sumo]` ([`SumoConfig`]).
//!
//! The simulation runs on libsumo inside the env workers of `macrpo-python`, exactly one per
//! worker process (libsumo allows no more), so E envs are E processes stepping in parallel.
//! This crate holds the scenario format and its checks, and the adapter's Python half
//! (`python/`: `macrpo_sumo.py`, the adapter, composed of the `macrpo_sumo_*.py` modules for
//! the network and demand, the signals, their observation and reward terms, the traffic
//! metrics and the learning vehicles; [`kind::ADAPTER`] lists them in import order), which it
//! sends to each worker with the env's resolved settings: the worker knows nothing of SUMO.
//!
//! Signals are agents choosing their next green phase every decision interval; the adapter
//! inserts yellow (and all-red where the program has it), enforces minimum and maximum green
//! and masks the phases a signal may not choose. Vehicles (`[env.sumo.vehicles]`) are agents
//! from their departure to their arrival, in agent slots reused by the next vehicle, acting
//! every action interval through SUMO's speed control; the episode has steps with no vehicle
//! on the road ([`macrpo_env::EnvSpec::idle_steps`]). Both can learn together, as two groups
//! of one team.

pub mod config;
pub mod demand;
pub mod kind;
pub mod network;
pub mod vehicles;

pub use config::SumoConfig;
pub use kind::SumoKind;
pub use vehicles::Vehicles;
