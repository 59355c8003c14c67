//! `[run.cluster]`: where the env workers of a Python-hosted kind run. Empty `address` (the
//! default): local worker processes. Otherwise each worker is a Ray actor of the cluster at
//! `address`, placed by Ray, and the trainer talks to it over a direct TCP connection with the
//! same protocol as over a local worker's pipes (docs/cluster.md).

use crate::FieldError;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// `[run.cluster]` of a scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct ClusterConfig {
    /// The Ray cluster to run the env workers on, as `ray.init` takes it: `auto` (the cluster
    /// this machine belongs to), `HOST:PORT` of its head node's GCS, or `ray://HOST:PORT` (Ray
    /// Client). Empty (the default): local worker processes, no Ray.
    pub address: String,
    /// CPUs each simulation (one env worker) reserves on its node (Ray's `num_cpus`).
    pub cpus_per_simulation: f64,
    /// Further Ray resources each simulation reserves, by name (e.g. `{ sumo = 1 }` for nodes
    /// started with `--resources '{"sumo": 8}'`).
    pub resources: BTreeMap<String, f64>,
    /// Upload the run directory's copies of the scenario's files (network, routes, hooks; not
    /// its checkpoints, logs or metrics) with the job (Ray's `working_dir`), and have each
    /// worker read them from its node's copy. Files the run names by an absolute path (a
    /// `sumocfg`, directories) must still exist on every node. False (the default): the
    /// workers read the trainer's paths, which must then exist on every node (one machine, or
    /// a shared file system).
    pub upload: bool,
    /// Seconds to wait for the simulations to be placed and started (the cluster may have to
    /// start a worker process per simulation, or wait for free CPUs).
    pub start_timeout_s: f64,
}

impl Default for ClusterConfig {
    fn default() -> Self {
        ClusterConfig {
            address: String::new(),
            cpus_per_simulation: 1.0,
            resources: BTreeMap::new(),
            upload: false,
            start_timeout_s: 120.0,
        }
    }
}

impl ClusterConfig {
    /// Whether the workers run on a Ray cluster.
    pub fn is_remote(&self) -> bool {
        !self.address.is_empty()
    }

    /// Range checks; the field is relative to `[run.cluster]`.
    pub fn validate(&self) -> Result<(), FieldError> {
        if self.address.chars().any(char::is_whitespace) {
            return Err(FieldError::new(
                "address",
                "must not contain white space (e.g. \"auto\" or \"10.0.0.5:6379\")",
            ));
        }
        if !(self.cpus_per_simulation.is_finite()
            && self.cpus_per_simulation >= 0.0
            && self.cpus_per_simulation <= 1024.0)
        {
            return Err(FieldError::new("cpus_per_simulation", "must be 0 to 1024 CPUs"));
        }
        for (name, amount) in &self.resources {
            if name.is_empty() || !(amount.is_finite() && *amount >= 0.0) {
                return Err(FieldError::new(
                    format!("resources.{name}"),
                    "must be a named resource with a finite amount of at least 0",
                ));
            }
        }
        if !(self.start_timeout_s.is_finite() && self.start_timeout_s > 0.0 && self.start_timeout_s <= 1e6) {
            return Err(FieldError::new("start_timeout_s", "must be more than 0 and at most 1e6 seconds"));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_is_local_and_valid() {
        let c = ClusterConfig::default();
        assert!(!c.is_remote());
        assert!(c.validate().is_ok());
    }

    #[test]
    fn bad_settings_name_their_field() {
        let bad = |c: ClusterConfig| c.validate().unwrap_err().field;
        assert_eq!(bad(ClusterConfig { address: "a b".into(), ..Default::default() }), "address");
        assert_eq!(bad(ClusterConfig { cpus_per_simulation: -1.0, ..Default::default() }), "cpus_per_simulation");
        assert_eq!(bad(ClusterConfig { cpus_per_simulation: f64::NAN, ..Default::default() }), "cpus_per_simulation");
        let resources = BTreeMap::from([("sumo".to_string(), -2.0)]);
        assert_eq!(bad(ClusterConfig { resources, ..Default::default() }), "resources.sumo");
        assert_eq!(bad(ClusterConfig { start_timeout_s: 0.0, ..Default::default() }), "start_timeout_s");
    }
}
