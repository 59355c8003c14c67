//! `macrpo scenario`: check a scenario, say what it needs, print the schema.

use super::load_with;
use anyhow::{Context, Result};
use macrpo::run;
use std::path::{Path, PathBuf};

/// Checks `file` with `overrides` as far as making one env; `print`: the resolved scenario too.
pub fn check(file: &Path, overrides: &[String], print: bool) -> Result<i32> {
    let (s, _) = load_with(file, overrides)?;
    for w in s.warnings(file) {
        eprintln!("{w}");
    }
    // Making an env loads what only the simulator can check (SUMO: the network, routes,
    // signal ids, hooks).
    let env = s.env_factory().and_then(|make| make(0)).with_context(|| format!("{}", file.display()))?;
    let spec = env.spec();
    let n = spec.num_agents();
    // The groups need the env's agents and spaces: checked here, not only at training.
    let plan =
        macrpo_core::groups::GroupPlan::resolve(spec, &s.algorithm).with_context(|| file.display().to_string())?;
    macrpo::outln!(
        "ok: {} (env {} with {n} agents, variant {}, beta {}, {} iterations x {} envs x {} steps)",
        file.display(),
        s.env.name(),
        s.algorithm.variant.name(),
        s.algorithm.beta,
        s.run.iterations,
        s.run.envs,
        s.run.steps_per_iteration
    );
    macrpo::outln!("groups: {}", plan.describe(&spec.agents));
    for note in env.notes() {
        macrpo::outln!("{note}");
    }
    if !s.curriculum.is_empty() {
        run::Curriculum { scenario: &s, file }.check_stages(spec, &plan)?;
        macrpo::outln!("curriculum: {} stages, each with the same agents and spaces", s.curriculum.len());
    }
    if print {
        macrpo::out!("{}", s.to_toml());
    }
    Ok(0)
}

/// Prints `env-worker` when the scenario's envs run in env workers (the venv and the worker
/// binary are needed).
pub fn needs(file: &Path) -> Result<i32> {
    let (s, _) = load_with(file, &[])?;
    if s.env.kind().env_workers {
        macrpo::outln!("env-worker");
    }
    Ok(0)
}

/// Prints the JSON Schema of scenario files, or writes it to `out`.
pub fn schema(out: Option<PathBuf>) -> Result<i32> {
    let schema = macrpo::schema::scenario_schema();
    match out {
        Some(path) => {
            std::fs::write(&path, schema).with_context(|| format!("writing {}", path.display()))?;
            eprintln!("wrote {}", path.display());
        }
        None => macrpo::out!("{schema}"),
    }
    Ok(0)
}
