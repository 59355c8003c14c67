//! `kind = "sumo"`: a SUMO network whose traffic lights learn, one simulation per env worker.

use crate::config::{Control, SumoConfig};
use crate::vehicles::VehicleControl;
use macrpo_env::{EnvFactory, EnvKind, EnvPlan, FieldError, PathUse, ThreadStart};
use macrpo_python::kind::{pinned_env_threads, pool_factory, worker_of};
use macrpo_python::{Hosted, PythonAdapter};
use std::path::PathBuf;

/// The adapter's Python half, run by every worker that hosts a SUMO env.
pub const ADAPTER: PythonAdapter = PythonAdapter {
    module: "macrpo_sumo",
    class: "SumoAdapter",
    source: include_str!("../python/macrpo_sumo.py"),
    // In import order: each imports only those before it.
    modules: &[
        ("macrpo_sumo_common", include_str!("../python/macrpo_sumo_common.py")),
        ("macrpo_sumo_network", include_str!("../python/macrpo_sumo_network.py")),
        ("macrpo_sumo_demand", include_str!("../python/macrpo_sumo_demand.py")),
        ("macrpo_sumo_signals", include_str!("../python/macrpo_sumo_signals.py")),
        ("macrpo_sumo_lanes", include_str!("../python/macrpo_sumo_lanes.py")),
        ("macrpo_sumo_observations", include_str!("../python/macrpo_sumo_observations.py")),
        ("macrpo_sumo_rewards", include_str!("../python/macrpo_sumo_rewards.py")),
        ("macrpo_sumo_metrics", include_str!("../python/macrpo_sumo_metrics.py")),
        ("macrpo_sumo_shield", include_str!("../python/macrpo_sumo_shield.py")),
        ("macrpo_sumo_collisions", include_str!("../python/macrpo_sumo_collisions.py")),
        ("macrpo_sumo_vehicle_observations", include_str!("../python/macrpo_sumo_vehicle_observations.py")),
        ("macrpo_sumo_vehicles", include_str!("../python/macrpo_sumo_vehicles.py")),
    ],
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
            config.supervision(),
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

    fn warnings(config: &SumoConfig) -> Vec<FieldError> {
        config.warnings()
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
        &["fixed-time", "actuated", "max-pressure", "max-wave", "sumo-driver"]
    }

    /// `fixed-time`, `actuated`, `max-pressure` and `max-wave` drive the signals, `sumo-driver` the learning vehicles
    /// (SUMO's own driver model); the other group, if any, keeps its agents.
    fn with_baseline(config: &SumoConfig, name: &str) -> Option<SumoConfig> {
        let mut c = config.clone();
        match name {
            "fixed-time" if config.signals.learn => c.signals.control = Control::FixedTime,
            "actuated" if config.signals.learn => c.signals.control = Control::Actuated,
            "max-pressure" if config.signals.learn => c.signals.control = Control::MaxPressure,
            "max-wave" if config.signals.learn => c.signals.control = Control::MaxWave,
            "sumo-driver" if config.vehicles.enabled() => c.vehicles.control = VehicleControl::Sumo,
            _ => return None,
        }
        Some(c)
    }
}

#[cfg(test)]
mod tests {
    use super::ADAPTER;

    /// Each module imports only the SUMO modules before it (the worker runs them in this
    /// order, so a later one is not there yet): no import cycle.
    #[test]
    fn each_module_imports_only_those_before_it() {
        let mut modules: Vec<(&str, &str)> = ADAPTER.modules.to_vec();
        modules.push((ADAPTER.module, ADAPTER.source));
        for (k, (name, source)) in modules.iter().enumerate() {
            for line in source.lines() {
                let imported = line
                    .strip_prefix("from ")
                    .or_else(|| line.strip_prefix("import "))
                    .and_then(|rest| rest.split([' ', ',', '.']).next())
                    .filter(|m| m.starts_with("macrpo_sumo"));
                if let Some(m) = imported {
                    assert!(
                        modules[..k].iter().any(|(before, _)| *before == m),
                        "{name} imports {m}, which is not before it in ADAPTER.modules"
                    );
                }
            }
        }
    }
}
