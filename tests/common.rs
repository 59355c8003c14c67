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

/// Runs `.venv/bin/python tests/python/<script> args...` and returns its stdout; panics with
/// its output when it fails.
pub fn python_script(script: &str, args: &[&std::ffi::OsStr]) -> String {
    let python = repo().join(".venv/bin/python");
    assert!(python.exists(), "{} is missing: run scripts/setup-python.sh (scripts/test.sh does)", python.display());
    let out =
        std::process::Command::new(&python).arg(repo().join("tests/python").join(script)).args(args).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(out.status.success(), "{script} failed:\n{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    stdout
}

/// Records one episode (seed 3, deterministic) of the newest checkpoint of run directory
/// `run` to `file`.
pub fn record_one(run: &Path, file: &Path) -> macrpo::record::RecordReport {
    let loaded = macrpo::run::load_run(run).unwrap();
    let opts = macrpo::record::RecordOptions { episodes: 1, policy: macrpo_core::EvalPolicy::Deterministic, seed: 3 };
    macrpo::record::record(
        &loaded.learner,
        &loaded.scenario.algorithm,
        loaded.env().unwrap(),
        opts,
        file,
        &std::sync::atomic::AtomicBool::new(false),
    )
    .unwrap()
}

/// Makes env 0 of the scenario `text` (read as `scenarios/t.toml`, so that relative paths are
/// the shipped scenarios') and checks that it fails with an error naming `field` and saying
/// `words`, with no Python traceback (what only the simulator can tell, as a config error).
pub fn expect_load_error(text: &str, field: &str, words: &str) {
    let s = scenario::parse(&repo().join("scenarios/t.toml"), text).unwrap();
    let e = match s.env_factory().and_then(|make| make(0)) {
        Ok(_) => panic!("no error for {field}"),
        Err(e) => e.to_string(),
    };
    assert!(e.contains(field) && e.contains(words), "{e}");
    assert!(!e.contains("Traceback"), "a config error needs no traceback: {e}");
}

/// Trains `s` for its `run.iterations` into `dir` and returns the run directory.
#[allow(dead_code)]
pub fn train_into(s: &Scenario, dir: &Path) -> std::path::PathBuf {
    let d = macrpo::run::RunDir::create(s, Some(dir)).unwrap();
    let out = macrpo::run::train(&d, &std::sync::atomic::AtomicBool::new(false), &mut |_, _| {}).unwrap();
    assert_eq!(out.iteration, s.run.iterations, "{}", s.name);
    d.path
}

/// The value of evaluation metric `metric` at `iteration` in a run's `eval_metrics.csv`.
#[allow(dead_code)]
pub fn eval_metric(run: &Path, iteration: usize, metric: &str) -> f64 {
    let eval = std::fs::read_to_string(run.join("eval_metrics.csv")).unwrap();
    let row = eval
        .lines()
        .find(|l| l.starts_with(&format!("{iteration},{metric},")))
        .unwrap_or_else(|| panic!("no {metric} at iteration {iteration} in\n{eval}"));
    row.split(',').nth(2).unwrap().parse().unwrap()
}

/// Every message of an MCAP recording as (topic, JSON).
#[allow(dead_code)]
pub fn mcap_json(file: &Path) -> Vec<(String, serde_json::Value)> {
    let bytes = std::fs::read(file).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            (m.channel.topic.clone(), serde_json::from_slice(&m.data).unwrap())
        })
        .collect()
}

/// The text labels drawn in a recording's `/scene` entities.
#[allow(dead_code)]
pub fn scene_labels(messages: &[(String, serde_json::Value)]) -> std::collections::BTreeSet<String> {
    let mut labels = std::collections::BTreeSet::new();
    for (_, v) in messages.iter().filter(|(topic, _)| topic == "/scene") {
        for e in v["entities"].as_array().unwrap() {
            for t in e["texts"].as_array().into_iter().flatten() {
                labels.insert(t["text"].as_str().unwrap().to_string());
            }
        }
    }
    labels
}
