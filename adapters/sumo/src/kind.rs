//! `kind = "sumo"`: a SUMO network whose traffic lights learn, one simulation per env worker.

use crate::config::{Control, SumoConfig};
use crate::vehicles::VehicleControl;
use macrpo_env::{EnvFactory, EnvKind, EnvPlan, FieldError, PathUse, ThreadStart};
use macrpo_python::kind::{pinned_env_threads, pool_factory, worker_of};
use macrpo_python::{Hosted, PythonAdapter, Supervision};
use std::path::PathBuf;

/// The adapter's Python half, run by every worker that hosts a SUMO env.
pub const ADAPTER: PythonAdapter = PythonAdapter {
    module: "macrpo_sumo",
    class: "SumoAdapter",
    source: include_str!("../python/macrpo_sumo.py"),
    modules: &[("macrpo_sumo_vehicles", include_str!("../python/macrpo_sumo_vehicles.py"))],
    has_scene: true,
};

/// The SUMO env kind, settings in `[env.sumo]`.
#[derive(Debug, Clone, Copy, Default)]
pub struct SumoKind;

impl SumoKind {
    /// What the pool's workers host for `config`.
    pub fn hosted(config: &SumoConfig) -> macrpo_python::Result<Hosted> {
        Hosted::adapter(
            ADAPTER,
            config,
            if config.name.is_empty() { "sumo".into() } else { format!("sumo {}", config.name) },
            "env.sumo".into(),
            Supervision {
                pin_cpus: config.pin_cpus,
                max_restarts: config.max_restarts,
                reply_timeout_s: config.reply_timeout_s,
                create_timeout_s: config.create_timeout_s,
            },
        )
    }
}

impl EnvKind for SumoKind {
    const KIND: &'static str = "sumo";
    const TABLE: &'static str = "sumo";
    const ENV_WORKERS: bool = true;
    type Config = SumoConfig;

    fn validate(config: &SumoConfig) -> Result<(), FieldError> {
        config.validate()
    }

    fn visit_paths(
        config: &mut SumoConfig,
        visit: &mut dyn FnMut(&str, PathUse, &mut PathBuf) -> Result<(), FieldError>,
    ) -> Result<(), FieldError> {
        config.visit_paths(visit)
    }

    /// One worker process per env (training and evaluation), each started with its env.
    fn factory(config: &SumoConfig, plan: EnvPlan) -> macrpo_env::Result<EnvFactory> {
        let hosted = Self::hosted(config).map_err(|e| e.into_env_error("sumo", &PathBuf::new()))?;
        let cpus = macrpo_python::client::allowed_cpus().len().max(1);
        Ok(pool_factory(hosted, plan.train + plan.eval, move |pool, index| {
            // Env `index` is stepped, mostly, by the env thread of its contiguous block (as
            // for PettingZoo): its worker shares that thread's CPU, so a request and its
            // reply stay on one core (across cores of this VM the ping-pong cost a third of
            // the simulation's speed: BENCHMARKS.md).
            pool.place(index, worker_of(plan, cpus, index));
            pool.make(index)
        }))
    }

    /// With `pin_cpus`, env thread k runs on CPU k (the CPU of the workers of its block).
    fn thread_start(config: &SumoConfig) -> Option<ThreadStart> {
        pinned_env_threads(config.pin_cpus)
    }

    fn baselines() -> &'static [&'static str] {
        &["fixed-time", "max-pressure", "sumo-driver"]
    }

    /// `fixed-time` and `max-pressure` drive the signals, `sumo-driver` the learning vehicles
    /// (SUMO's own driver model); the other group, if any, keeps its agents.
    fn with_baseline(config: &SumoConfig, name: &str) -> Option<SumoConfig> {
        let mut c = config.clone();
        match name {
            "fixed-time" if config.signals.learn => c.signals.control = Control::FixedTime,
            "max-pressure" if config.signals.learn => c.signals.control = Control::MaxPressure,
            "sumo-driver" if config.vehicles.enabled() => c.vehicles.control = VehicleControl::Sumo,
            _ => return None,
        }
        Some(c)
    }
}
