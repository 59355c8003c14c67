//! Helpers shared by the integration tests.
#![allow(clippy::unwrap_used, clippy::expect_used)] // helpers of a test crate panic on failure by design
#![allow(dead_code)]

use macrpo::scenario::{self, Scenario};
use std::path::Path;

/// The repository's root.
pub fn repo() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

/// A scenario file of the repository with overrides applied.
pub fn scenario_with(file: &str, overrides: &[&str]) -> Scenario {
    let path = repo().join("scenarios").join(file);
    let (_, text) = scenario::load(&path).unwrap();
    let ov: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    scenario::apply_overrides(&path, &text, &ov).unwrap().0
}

/// A tiny navigation setup that trains in about a second an iteration.
pub fn tiny(extra: &[&str]) -> Scenario {
    let mut ov = vec![
        "run.envs=4",
        "run.steps_per_iteration=50",
        "run.eval_episodes=8",
        "run.iterations=2",
        "algorithm.actor_hidden=16",
        "algorithm.critic_hidden=16",
        "algorithm.batch_windows=40",
        "algorithm.epochs=2",
    ];
    ov.extend_from_slice(extra);
    scenario_with("navigation-quick.toml", &ov)
}

/// Metric rows of a run directory without the wall-clock columns.
pub fn metrics(dir: &Path) -> Vec<Vec<String>> {
    let mut r = csv::Reader::from_path(dir.join("metrics.csv")).unwrap();
    let headers = r.headers().unwrap().clone();
    r.records()
        .map(|rec| {
            let rec = rec.unwrap();
            rec.iter().zip(headers.iter()).filter(|(_, h)| !h.ends_with("_s")).map(|(v, _)| v.to_string()).collect()
        })
        .collect()
}
