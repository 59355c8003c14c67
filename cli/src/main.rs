//! `macrpo`: train, evaluate and benchmark MACRPO on the scenarios of `scenarios/`. This file
//! is the command line and its dispatch; each subcommand's body is a module of `cmd/`.

mod cmd;

use anyhow::Result;
use clap::{Parser, Subcommand};
use cmd::eval::{ActionArg, Compare};
use std::path::PathBuf;

#[derive(Parser, Debug)]
#[command(name = "macrpo", version, about = "Multi-Agent Cooperative Recurrent Policy Optimization")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Train a scenario, or continue a stopped run with --resume.
    Train {
        /// The scenario file (TOML).
        #[arg(required_unless_present = "resume")]
        scenario: Option<PathBuf>,
        /// Continue the run in this directory from its newest checkpoint.
        #[arg(long, conflicts_with = "scenario")]
        resume: Option<PathBuf>,
        /// Override a field, e.g. --set run.iterations=3 (repeatable; on resume only run.iterations, run.eval_episodes, run.eval_every, run.eval_action, run.threads, run.non_finite, run.cluster and output.keep_checkpoints).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        overrides: Vec<String>,
        /// Run directory to create (default: output.dir/output.name).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Run the env workers on the Ray cluster at ADDRESS (`auto`, `HOST:PORT`,
        /// `ray://HOST:PORT`): the same as --set run.cluster.address=ADDRESS (docs/cluster.md).
        #[arg(long, value_name = "ADDRESS")]
        cluster: Option<String>,
    },
    /// Evaluate a checkpoint (or a run directory's newest one), and baselines beside it.
    Eval {
        /// Run directory or checkpoint file; or a scenario file (.toml) to evaluate only
        /// --baseline controllers.
        target: PathBuf,
        /// Episodes to play.
        #[arg(long, default_value_t = 100)]
        episodes: usize,
        /// Sample actions instead of taking the argmax / mean (`--action sample`).
        #[arg(long, conflicts_with = "action")]
        stochastic: bool,
        /// The action played: `mode` (the argmax or the Gaussian's mean, the paper's),
        /// `expected` (a Gaussian's mean action after the env's clip, in expectation) or
        /// `sample`. Default: the scenario's `run.eval_action`, what training evaluated.
        #[arg(long, value_enum)]
        action: Option<ActionArg>,
        /// Also evaluate a uniformly random policy on the same episodes.
        #[arg(long)]
        random_baseline: bool,
        /// Also evaluate the untrained policy (the networks a new run of the scenario starts
        /// from, before any update; as deterministic as --stochastic says) on the same episodes.
        #[arg(long)]
        untrained: bool,
        /// Also evaluate the env's own controller NAME on the same episodes, the actions of the
        /// agents it drives ignored (SUMO: `fixed-time`, the network's signal programs,
        /// `actuated`, SUMO's actuated logic on them, `max-pressure` or `max-wave` for the
        /// signals; `sumo-driver`, SUMO's driver model, for the learning
        /// vehicles; `A+B` both). With a run, the trained policy plays every agent the
        /// controller does not drive (`--baseline sumo-driver` of a joint run: the learned
        /// signals with SUMO-driven vehicles). Repeatable; prints every evaluation side by side.
        #[arg(long = "baseline", value_name = "NAME")]
        baselines: Vec<String>,
        /// Override a field of the scenario (only with a scenario file as the target).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        overrides: Vec<String>,
    },
    /// Play evaluation episodes and write them to an MCAP file for Foxglove.
    Record {
        /// Run directory or checkpoint file.
        target: PathBuf,
        /// Episodes to record.
        #[arg(long, default_value_t = 3)]
        episodes: usize,
        /// Output file (.mcap).
        #[arg(long)]
        out: PathBuf,
        /// Sample actions instead of taking the argmax / mean (`--action sample`).
        #[arg(long, conflicts_with = "action")]
        stochastic: bool,
        /// The action played, as `macrpo eval --action` (default: the scenario's
        /// `run.eval_action`).
        #[arg(long, value_enum)]
        action: Option<ActionArg>,
        /// Seed of the recorded episodes.
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
    /// Make an MCAP recording cut short (a kill, a full disk) readable by indexed readers
    /// again: every message of its closed chunks, into a new file with a summary and an index.
    Recover {
        /// The cut recording (.mcap).
        file: PathBuf,
        /// Output file (default: FILE's name with `.recovered.mcap`).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Plot learning curves of run directories (PNG or SVG by the extension of --out).
    Plot {
        /// Run directories.
        #[arg(required = true)]
        runs: Vec<PathBuf>,
        /// Output file (.png or .svg).
        #[arg(long)]
        out: PathBuf,
        /// x axis: iterations or env-steps.
        #[arg(long, default_value = "iterations")]
        x: String,
        /// Image width in pixels.
        #[arg(long, default_value_t = 900)]
        width: u32,
        /// Image height in pixels.
        #[arg(long, default_value_t = 540)]
        height: u32,
    },
    /// A run's learning curve in a few numbers, from its metrics.csv: iterations, env steps,
    /// the mean of the last 10 evaluations, the best evaluation (the one `checkpoints/best`
    /// keeps: the newest curriculum stage's, from its ramp's end on), the newest evaluation and
    /// the compute minutes.
    Summary {
        /// The run directory.
        run: PathBuf,
        /// One Markdown table row instead: `| iterations | env steps | mean of the last 10 |
        /// best (iteration N) | newest | compute minutes |` (the reports' table).
        #[arg(long)]
        markdown: bool,
    },
    /// Run the ablation grid of a scenario (variants x betas x seeds), as many runs at once as
    /// the cores allow, and write results.csv, results.md and curves.png. Resumable: run the
    /// same command again to continue a stopped grid (finished runs are skipped).
    Ablate {
        /// The scenario file (TOML).
        scenario: PathBuf,
        /// `algorithm.variant` values, comma-separated.
        #[arg(long, value_delimiter = ',', default_value = "ff-nic,ff-ica,lstm-nic,lstm-ica,lstm-icf")]
        variants: Vec<String>,
        /// `algorithm.beta` values, comma-separated.
        #[arg(long, value_delimiter = ',', default_value = "1")]
        betas: Vec<f64>,
        /// Seeds per (variant, beta): run.seed, run.seed + 1, ...
        #[arg(long, default_value_t = 3)]
        seeds: usize,
        /// Runs at once (0: one per core); each run gets cores / jobs threads.
        #[arg(long, default_value_t = 0)]
        jobs: usize,
        /// The grid's directory (default: output.dir/ablate-<scenario name>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Override a field of every run, e.g. --set run.iterations=50 (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        overrides: Vec<String>,
    },
    /// Scenario file tools.
    Scenario {
        #[command(subcommand)]
        action: ScenarioAction,
    },
    /// Time the env, rollout inference, the PPO update and a full iteration.
    Bench(cmd::bench::BenchArgs),
    /// Check this machine: the kernels' instruction set, and the Python side (the venv, its
    /// interpreter, the simulator packages, SUMO_HOME, the system libraries SUMO needs, and the
    /// env worker binary).
    Doctor {
        /// Print only the instruction sets this CPU runs, one a line, widest first: the values
        /// MACRPO_ISA takes here (`portable` always; `avx2`, `avx512` where the CPU has them).
        #[arg(long)]
        isas: bool,
    },
}

#[derive(Subcommand, Debug)]
enum ScenarioAction {
    /// Validate a scenario file without training.
    Check {
        /// The scenario file.
        file: PathBuf,
        /// Overrides to validate with it.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        overrides: Vec<String>,
        /// Print the resolved scenario with every default.
        #[arg(long)]
        print: bool,
    },
    /// Print what running the scenario needs besides the `macrpo` binary, one a line:
    /// `env-worker` (the Python venv of scripts/setup-python.sh and the env worker binary) for
    /// the simulators hosted by Python; nothing for the native envs. The scripts ask this.
    Needs {
        /// The scenario file.
        file: PathBuf,
    },
    /// Print the JSON Schema of scenario files (for editors: a `#:schema ./scenario.schema.json`
    /// first line lets TOML language servers such as Taplo complete and check a file).
    Schema {
        /// Write it to this file instead of stdout.
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

fn main() {
    // Before any thread starts (threads made later start with this thread's float flags, and
    // every pool's start handler sets them again): see `macrpo_core::float_mode`.
    macrpo_core::float_mode::flush_subnormals();
    if let Err(e) = macrpo::logging::init() {
        eprintln!("error: {e}");
        std::process::exit(1);
    }
    let cli = Cli::parse();
    match dispatch(cli) {
        Ok(code) => std::process::exit(code),
        // `macrpo ... | head`: the reader has what it wanted (macrpo::StdoutClosed).
        Err(e) if macrpo::StdoutClosed::is_in(&e) => std::process::exit(0),
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::exit(1);
        }
    }
}

fn dispatch(cli: Cli) -> Result<i32> {
    // The commands that run networks refuse an unusable MACRPO_ISA before they read or write
    // anything (`macrpo_core::fused::isa`).
    if matches!(
        cli.command,
        Command::Train { .. }
            | Command::Eval { .. }
            | Command::Record { .. }
            | Command::Ablate { .. }
            | Command::Bench(_)
    ) {
        macrpo_core::fused::isa::selected()?;
        macrpo_core::float_mode::keep_subnormals_setting()?;
    }
    match cli.command {
        Command::Train { scenario, resume, mut overrides, out, cluster } => {
            overrides.extend(cluster.map(|address| format!("run.cluster.address={}", toml_string(&address))));
            cmd::train::train(scenario, resume, &overrides, out)
        }
        Command::Eval { target, episodes, stochastic, action, random_baseline, untrained, baselines, overrides } => {
            let compare = Compare { random: random_baseline, untrained, baselines };
            let action = if stochastic { Some(ActionArg::Sample) } else { action };
            cmd::eval::eval(target, episodes, action, &compare, &overrides)
        }
        Command::Ablate { scenario, variants, betas, seeds, jobs, out, overrides } => {
            cmd::ablate::run(scenario, variants, betas, seeds, jobs, out, overrides)
        }
        Command::Plot { runs, out, x, width, height } => cmd::plot::plot(&runs, &out, &x, width, height),
        Command::Summary { run, markdown } => cmd::plot::summary(&run, markdown),
        Command::Scenario { action: ScenarioAction::Check { file, overrides, print } } => {
            cmd::scenario::check(&file, &overrides, print)
        }
        Command::Scenario { action: ScenarioAction::Needs { file } } => cmd::scenario::needs(&file),
        Command::Scenario { action: ScenarioAction::Schema { out } } => cmd::scenario::schema(out),
        Command::Record { target, episodes, out, stochastic, action, seed } => {
            let action = if stochastic { Some(ActionArg::Sample) } else { action };
            cmd::record::record(target, episodes, out, action, seed)
        }
        Command::Recover { file, out } => cmd::record::recover(&file, out),
        Command::Bench(args) => cmd::bench::run(args),
        Command::Doctor { isas: true } => {
            for isa in macrpo_core::fused::isa::InstructionSet::available() {
                macrpo::outln!("{isa}");
            }
            Ok(0)
        }
        Command::Doctor { isas: false } => macrpo::doctor::run(),
    }
}

/// `text` as a TOML basic string (for an override's value).
fn toml_string(text: &str) -> String {
    format!("\"{}\"", text.replace('\\', "\\\\").replace('"', "\\\""))
}
