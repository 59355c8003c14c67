//! `macrpo bench`: the learner's and the env's speed, on fresh or trained weights, against the
//! PyTorch reference's cases, or across the env worker bridge.

use super::{configure_threads, default_bench_scenario, load_with};
use anyhow::{Result, bail};
use macrpo::run;
use std::path::PathBuf;

/// The flags of `macrpo bench`.
#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    /// Scenario whose sizes to use (default scenarios/navigation-paper.toml: the paper-sized
    /// iteration of 20 envs x 2500 steps).
    pub scenario: Option<PathBuf>,
    /// Time on trained weights: a run directory (its newest checkpoint) or a checkpoint
    /// file, instead of a scenario's fresh networks. The scenario is the checkpoint's (--set
    /// still applies); rollout and minibatch start from its weights and Adam state, and
    /// --full-iteration from all of its state (RNG and curriculum stage too), as a resumed
    /// run would. With --torch-cases: the cases whose nets have the checkpoint's shapes, on
    /// its weights and Adam state.
    #[arg(long, value_name = "RUN_OR_CHECKPOINT")]
    pub from: Option<PathBuf>,
    /// Also time one full paper-sized iteration (takes a while).
    #[arg(long)]
    pub full_iteration: bool,
    /// After the minibatches, count where the learner's numbers are subnormal (weights,
    /// Adam moments, the kernels' activations and gradients). Run with
    /// MACRPO_KEEP_SUBNORMALS=1: flushing threads make none.
    #[arg(long)]
    pub subnormals: bool,
    /// Instead, time the three cases of scripts/torch_reference.py (one PPO minibatch
    /// update each) at each thread count of --threads.
    #[arg(long)]
    pub torch_cases: bool,
    /// Thread counts for --torch-cases, comma-separated.
    #[arg(long, default_value = "1,2", value_delimiter = ',')]
    pub threads: Vec<usize>,
    /// Kernels for --torch-cases: fused or stock.
    #[arg(long, default_value = "fused")]
    pub kernels: String,
    /// Only the --torch-cases whose name contains this.
    #[arg(long, default_value = "")]
    pub case: String,
    /// With --torch-cases: also time each case with its windows shared among this many agent
    /// groups (one actor each, the same total size), alternating with one group, and print
    /// the ratio (1: off).
    #[arg(long, default_value_t = 1)]
    pub groups: usize,
    /// Instead, for a scenario whose envs run in env workers (sumo, pettingzoo, highway): one
    /// env's steps/s stepped inside its worker against through the protocol (random allowed
    /// actions), a start and a reset, and 1 against 2 envs stepped together.
    #[arg(long)]
    pub bridge: bool,
    /// Joint steps a round for --bridge.
    #[arg(long, default_value_t = 20_000)]
    pub steps: usize,
    /// Rounds for --bridge (alternating; medians reported).
    #[arg(long, default_value_t = 3)]
    pub rounds: usize,
    /// Override a field, e.g. --set run.tensor_threads=1.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub overrides: Vec<String>,
}

/// Runs the benchmark the flags ask for.
pub fn run(args: BenchArgs) -> Result<i32> {
    match args {
        BenchArgs { torch_cases, bridge, from, subnormals, groups, scenario, .. }
            if (torch_cases || bridge)
                && (subnormals || scenario.is_some() && torch_cases || from.is_some() && (bridge || groups > 1)) =>
        {
            bail!(
                "bench: {} does not go with {}",
                if torch_cases { "--torch-cases" } else { "--bridge" },
                if subnormals {
                    "--subnormals (it counts a scenario's learner: `macrpo bench [SCENARIO | --from RUN] --subnormals`)"
                } else if scenario.is_some() {
                    "a scenario (the reference cases have their own sizes)"
                } else if bridge {
                    "--from (it times a Python env, not the networks)"
                } else {
                    "--from with --groups"
                }
            )
        }
        BenchArgs { torch_cases: true, threads, kernels, case, groups, from, .. } => {
            if groups > 1 {
                macrpo::bench::groups_against_one(&threads, &kernels, &case, groups)?;
            } else {
                macrpo::bench::torch_cases(&threads, &kernels, &case, from.as_deref())?;
            }
            Ok(0)
        }
        BenchArgs { scenario, bridge: true, steps, rounds, overrides, .. } => {
            let (s, _) = load_with(&scenario.unwrap_or_else(default_bench_scenario), &overrides)?;
            configure_threads(&s)?;
            macrpo::bench::bridge(&s, steps, rounds)?;
            Ok(0)
        }
        BenchArgs { scenario: Some(file), from: Some(from), .. } => bail!(
            "bench takes a scenario ({}) or --from {}, not both: a checkpoint's scenario is the one it was trained with",
            file.display(),
            from.display()
        ),
        BenchArgs { scenario, from, full_iteration, subnormals, overrides, .. } => {
            let (s, trained) = match from {
                Some(from) => {
                    let ckpt = run::checkpoint_of(&from)?;
                    let loaded = macrpo_core::checkpoint::load(&ckpt)?;
                    (run::checkpoint_scenario(&ckpt, &loaded, &overrides)?, Some(loaded))
                }
                None => (load_with(&scenario.unwrap_or_else(default_bench_scenario), &overrides)?.0, None),
            };
            configure_threads(&s)?;
            let make = || match &trained {
                Some(loaded) => run::restored_trainer(&s, loaded),
                None => run::trainer_for(&s),
            };
            let origin = trained.as_ref().map(|l| (l.path(), l.meta.iteration));
            macrpo::bench::run_all(&s, &make, origin, full_iteration, subnormals)?;
            Ok(0)
        }
    }
}
