//! `kind = "highway"`: highway-env's multi-agent intersection, hosted by env workers.

use crate::config::HighwayConfig;
use macrpo_env::{EnvFactory, EnvKind, EnvPlan, FieldError, ThreadStart};
use macrpo_python::kind::{pinned_env_threads, pool_factory, worker_of};
use macrpo_python::{Hosted, PythonAdapter};
use std::path::PathBuf;

/// The adapter's Python half, run by every worker that hosts a highway-env env.
pub const ADAPTER: PythonAdapter = PythonAdapter {
    module: "macrpo_highway",
    class: "HighwayAdapter",
    source: include_str!("../python/macrpo_highway.py"),
    modules: &[("macrpo_highway_config", include_str!("../python/macrpo_highway_config.py"))],
    has_scene: true,
};

/// The highway-env kind, settings in `[env.highway]`.
#[derive(Debug, Clone, Copy, Default)]
pub struct HighwayKind;

impl HighwayKind {
    /// What the pool's workers host for `config`.
    pub fn hosted(config: &HighwayConfig) -> macrpo_python::Result<Hosted> {
        Hosted::adapter(ADAPTER, config, config.label(), "env.highway".into(), config.supervision())
    }
}

impl EnvKind for HighwayKind {
    const KIND: &'static str = "highway";
    const TABLE: &'static str = "highway";
    const ENV_WORKERS: bool = true;
    type Config = HighwayConfig;

    fn validate(config: &HighwayConfig) -> Result<(), FieldError> {
        config.validate()
    }

    /// A pool of [`HighwayConfig::worker_count`] workers; the training envs go to them in
    /// contiguous blocks, the evaluation envs likewise ([`worker_of`]).
    fn factory(config: &HighwayConfig, plan: EnvPlan) -> macrpo_env::Result<EnvFactory> {
        let workers = config.worker_count(plan.train);
        let hosted = Self::hosted(config).map_err(|e| e.into_env_error(&config.label(), &PathBuf::new()))?;
        Ok(pool_factory(hosted, workers, move |pool, index| pool.make(worker_of(plan, workers, index))))
    }

    /// With `pin_cpus`, env thread k runs on the CPU of worker k.
    fn thread_start(config: &HighwayConfig) -> Option<ThreadStart> {
        pinned_env_threads(config.pin_cpus)
    }
}
