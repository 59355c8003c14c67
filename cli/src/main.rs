//! `macrpo`: train, evaluate and benchmark MACRPO on the scenarios of `scenarios/`.

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use macrpo::run::{self, RunDir};
use macrpo::scenario;
use macrpo_core::{EvalPolicy, IterationReport, Trainer};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::Instant;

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
        /// Override a field, e.g. --set run.iterations=3 (repeatable; on resume only run.iterations, run.eval_episodes, run.eval_every, run.eval_action, run.threads, run.non_finite and output.keep_checkpoints).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        overrides: Vec<String>,
        /// Run directory to create (default: output.dir/output.name).
        #[arg(long)]
        out: Option<PathBuf>,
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
        /// agents it drives ignored (SUMO: `fixed-time`, the network's signal programs, or
        /// `max-pressure` for the signals; `sumo-driver`, SUMO's driver model, for the learning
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
    Bench {
        /// Scenario whose sizes to use (default scenarios/navigation-paper.toml: the paper-sized
        /// iteration of 20 envs x 2500 steps).
        scenario: Option<PathBuf>,
        /// Time on trained weights: a run directory (its newest checkpoint) or a checkpoint
        /// file, instead of a scenario's fresh networks. The scenario is the checkpoint's (--set
        /// still applies); rollout and minibatch start from its weights and Adam state, and
        /// --full-iteration from all of its state (RNG and curriculum stage too), as a resumed
        /// run would. With --torch-cases: the cases whose nets have the checkpoint's shapes, on
        /// its weights and Adam state.
        #[arg(long, value_name = "RUN_OR_CHECKPOINT")]
        from: Option<PathBuf>,
        /// Also time one full paper-sized iteration (takes a while).
        #[arg(long)]
        full_iteration: bool,
        /// After the minibatches, count where the learner's numbers are subnormal (weights,
        /// Adam moments, the kernels' activations and gradients). Run with
        /// MACRPO_KEEP_SUBNORMALS=1: flushing threads make none.
        #[arg(long)]
        subnormals: bool,
        /// Instead, time the three cases of scripts/torch_reference.py (one PPO minibatch
        /// update each) at each thread count of --threads.
        #[arg(long)]
        torch_cases: bool,
        /// Thread counts for --torch-cases, comma-separated.
        #[arg(long, default_value = "1,2", value_delimiter = ',')]
        threads: Vec<usize>,
        /// Kernels for --torch-cases: fused or stock.
        #[arg(long, default_value = "fused")]
        kernels: String,
        /// Only the --torch-cases whose name contains this.
        #[arg(long, default_value = "")]
        case: String,
        /// With --torch-cases: also time each case with its windows shared among this many agent
        /// groups (one actor each, the same total size), alternating with one group, and print
        /// the ratio (1: off).
        #[arg(long, default_value_t = 1)]
        groups: usize,
        /// Instead, for a Python (pettingzoo) scenario: the env's joint steps/s in plain Python
        /// against through the env worker, and its envs on 1 and 2 workers.
        #[arg(long)]
        bridge: bool,
        /// Joint steps a round for --bridge.
        #[arg(long, default_value_t = 20_000)]
        steps: usize,
        /// Rounds for --bridge (alternating; medians reported).
        #[arg(long, default_value_t = 3)]
        rounds: usize,
        /// Override a field, e.g. --set run.tensor_threads=1.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        overrides: Vec<String>,
    },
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

static STOP: AtomicBool = AtomicBool::new(false);
static SIGNALS: AtomicUsize = AtomicUsize::new(0);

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
            | Command::Bench { .. }
    ) {
        macrpo_core::fused::isa::selected()?;
    }
    match cli.command {
        Command::Train { scenario, resume, overrides, out } => train(scenario, resume, &overrides, out),
        Command::Eval { target, episodes, stochastic, action, random_baseline, untrained, baselines, overrides } => {
            let compare = Compare { random: random_baseline, untrained, baselines };
            let action = if stochastic { Some(ActionArg::Sample) } else { action };
            eval(target, episodes, action, &compare, &overrides)
        }
        Command::Record { target, episodes, out, stochastic, action, seed } => {
            let action = if stochastic { Some(ActionArg::Sample) } else { action };
            record(target, episodes, out, action, seed)
        }
        Command::Ablate { scenario, variants, betas, seeds, jobs, out, overrides } => {
            let (s, _) = load_with(&scenario, &overrides)?;
            let out = out.unwrap_or_else(|| macrpo::ablate::default_out(&s));
            let grid = macrpo::ablate::Grid { scenario, variants, betas, seeds, jobs, out, overrides };
            // Every Ctrl-C is passed on to the running trainers (the first stops them after
            // their iteration, a second at once); this process waits for them either way.
            ctrlc::set_handler(|| {
                if SIGNALS.fetch_add(1, Ordering::SeqCst) == 0 {
                    eprintln!(
                        "\ninterrupt: the grid's runs stop after their current iteration (Ctrl-C again: at once)"
                    );
                }
            })
            .context("installing the Ctrl-C handler")?;
            if macrpo::ablate::ablate(&grid, &SIGNALS)? {
                Ok(0)
            } else {
                eprintln!("ablate: stopped before the grid finished; run the same command again to continue");
                Ok(130)
            }
        }
        Command::Plot { runs, out, x, width, height } => {
            let axis = match x.as_str() {
                "iterations" => macrpo::plot::XAxis::Iterations,
                "env-steps" => macrpo::plot::XAxis::EnvSteps,
                other => bail!("--x must be `iterations` or `env-steps`, not `{other}`"),
            };
            macrpo::plot::plot(&runs, &out, axis, (width, height))?;
            macrpo::outln!("wrote {}", out.display());
            Ok(0)
        }
        Command::Scenario { action: ScenarioAction::Check { file, overrides, print } } => {
            let (s, _) = load_with(&file, &overrides)?;
            // Making an env loads what only the simulator can check (SUMO: the network, routes,
            // signal ids, hooks).
            let env = s.env_factory().and_then(|make| make(0)).with_context(|| format!("{}", file.display()))?;
            let spec = env.spec();
            let n = spec.num_agents();
            // The groups need the env's agents and spaces: checked here, not only at training.
            let plan = macrpo_core::groups::GroupPlan::resolve(spec, &s.algorithm)
                .with_context(|| file.display().to_string())?;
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
            if !s.curriculum.is_empty() {
                run::Curriculum { scenario: &s, file: &file }.check_stages(spec, &plan)?;
                macrpo::outln!("curriculum: {} stages, each with the same agents and spaces", s.curriculum.len());
            }
            if print {
                macrpo::out!("{}", s.to_toml());
            }
            Ok(0)
        }
        Command::Scenario { action: ScenarioAction::Needs { file } } => {
            let (s, _) = load_with(&file, &[])?;
            if s.env.kind().env_workers {
                macrpo::outln!("env-worker");
            }
            Ok(0)
        }
        Command::Scenario { action: ScenarioAction::Schema { out } } => {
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
        Command::Bench { torch_cases, bridge, from, subnormals, groups, scenario, .. }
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
        Command::Bench { torch_cases: true, threads, kernels, case, groups, from, .. } => {
            if groups > 1 {
                macrpo::bench::groups_against_one(&threads, &kernels, &case, groups)?;
            } else {
                macrpo::bench::torch_cases(&threads, &kernels, &case, from.as_deref())?;
            }
            Ok(0)
        }
        Command::Bench { scenario, bridge: true, steps, rounds, overrides, .. } => {
            let (s, _) = load_with(&scenario.unwrap_or_else(default_bench_scenario), &overrides)?;
            configure_threads(&s)?;
            macrpo::bench::bridge(&s, steps, rounds)?;
            Ok(0)
        }
        Command::Doctor { isas: true } => {
            for isa in macrpo_core::fused::isa::InstructionSet::available() {
                macrpo::outln!("{isa}");
            }
            Ok(0)
        }
        Command::Doctor { isas: false } => macrpo::doctor::run(),
        Command::Bench { scenario: Some(file), from: Some(from), .. } => bail!(
            "bench takes a scenario ({}) or --from {}, not both: a checkpoint's scenario is the one it was trained with",
            file.display(),
            from.display()
        ),
        Command::Bench { scenario, from, full_iteration, subnormals, overrides, .. } => {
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

fn default_bench_scenario() -> PathBuf {
    PathBuf::from("scenarios/navigation-paper.toml")
}

fn load_with(file: &std::path::Path, overrides: &[String]) -> Result<(scenario::Scenario, String)> {
    let (_, text) = scenario::load(file)?;
    Ok(scenario::apply_overrides(file, &text, overrides)?)
}

/// Sets env and tensor thread counts once, before any thread pool starts; every env thread
/// runs the env kind's start hook (Python envs with `pin_cpus` pin env thread k to the CPU of
/// worker k).
fn configure_threads(s: &scenario::Scenario) -> Result<()> {
    let run = &s.run;
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    let env_threads = if run.threads == 0 { cores } else { run.threads };
    let tensor_threads = if run.tensor_threads == 0 { cores } else { run.tensor_threads };
    // candle reads RAYON_NUM_THREADS to decide how many tasks a matmul uses; both it and the
    // env runner share the global rayon pool.
    #[allow(unsafe_code)]
    // SAFETY: called from `main`'s thread before any other thread of this process exists.
    unsafe {
        std::env::set_var("RAYON_NUM_THREADS", tensor_threads.to_string());
    }
    let pool = rayon::ThreadPoolBuilder::new().num_threads(env_threads.max(tensor_threads));
    let start = s.env.thread_start();
    let pool = pool.start_handler(move |k| {
        macrpo_core::float_mode::flush_subnormals();
        if let Some(start) = &start {
            start(k);
        }
    });
    pool.build_global().context("starting the thread pool")?;
    Ok(())
}

fn train(
    scenario_file: Option<PathBuf>,
    resume: Option<PathBuf>,
    overrides: &[String],
    out: Option<PathBuf>,
) -> Result<i32> {
    let dir = match (&scenario_file, &resume) {
        (Some(file), None) => {
            let (s, _) = load_with(file, overrides)?;
            let dir = RunDir::create(&s, out.as_deref())?;
            eprintln!("run directory: {}", dir.path.display());
            dir
        }
        (None, Some(path)) => {
            let dir = RunDir::open(path)?;
            // Refused overrides first: a refused resume changes nothing in the directory.
            let (resolved, text) = dir.scenario()?;
            for o in overrides {
                let key = o.split_once('=').map_or(o.as_str(), |(k, _)| k).trim();
                if let Some(why) = resume_refusal(key, &resolved) {
                    bail!("--set {o}: {key} cannot change when a run resumes: {why}");
                }
            }
            if dir.usable_checkpoint()?.is_none() {
                let rows = run::metric_rows(&dir.path);
                let aside = match run::damaged_files(&dir.path.join("checkpoints")) {
                    0 => String::new(),
                    n => format!(", {n} set aside as .damaged"),
                };
                bail!(
                    "cannot resume {}: it has no checkpoint (found scenario.toml and {rows} rows of metrics, but no \
                     iter-*.safetensors in {}{aside}); start the run again with `macrpo train {} --out NEW_DIR`",
                    dir.path.display(),
                    dir.path.join("checkpoints").display(),
                    dir.path.join("scenario.toml").display()
                );
            }
            if !overrides.is_empty() {
                let file = dir.path.join("scenario.toml");
                let (s, _) = scenario::apply_overrides(&file, &text, overrides)?;
                run::write_atomic(&file, s.to_toml().as_bytes())?;
            }
            eprintln!("resuming {}", dir.path.display());
            dir
        }
        _ => bail!("give a scenario file or --resume RUN_DIR"),
    };
    let (s, _) = dir.scenario()?;
    if resume.is_some() && s.run.carry_episodes {
        eprintln!(
            "note: run.carry_episodes is on and a checkpoint holds no episode under way: the training envs start \
             new episodes"
        );
    }
    configure_threads(&s)?;
    on_interrupt("stopping; the newest checkpoint is kept")?;
    let total = s.run.iterations;
    let bar = indicatif::ProgressBar::new(total as u64);
    let tty = !bar.is_hidden();
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:24.cyan/blue} it {pos}/{len} {msg} | ETA {eta}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let started = Instant::now();
    let mut first_steps: Option<u64> = None;
    let mut last_eval = String::from("eval -");
    let mut warned_outlasting = false;
    let mut show = |r: &IterationReport, t: &Trainer| {
        if r.outlasting_episodes > 0 && !warned_outlasting {
            // Said once: a policy that learns to survive makes it true from then on.
            warned_outlasting = true;
            let steps = t.run.steps_per_iteration;
            let text = format!(
                "warning: iteration {}: in {} of {} envs the episode outlasted the whole iteration ({steps} steps); \
                 every iteration starts new episodes, so what comes after step {steps} of an episode is never \
                 trained on: set run.steps_per_iteration above the episode length, or run.carry_episodes = true",
                r.iteration, r.outlasting_episodes, t.run.envs
            );
            if tty { bar.println(text) } else { eprintln!("{text}") }
        }
        let base = *first_steps.get_or_insert(r.env_steps - (t.run.steps_per_iteration * t.run.envs) as u64);
        let rate = (r.env_steps - base) as f64 / started.elapsed().as_secs_f64().max(1e-9);
        if let Some(e) = &r.eval {
            last_eval = format!("eval {:.1} ± {:.1}{}", e.mean, e.std, metrics_text(e));
        }
        // The curriculum stage the next iteration trains in, when the scenario has stages.
        let stage = t.curriculum.label.as_str();
        let stage = if stage.is_empty() { String::new() } else { format!(" | {stage}") };
        let lost = if r.discarded_episodes == 0 {
            String::new()
        } else {
            format!(" | {} lost episodes discarded", r.discarded_episodes)
        };
        let msg = format!("| {:.0} env-steps/s | {last_eval}{stage}{lost}", rate);
        if tty {
            let resumed_here = bar.position() == 0 && r.iteration > 1;
            bar.set_position(r.iteration as u64);
            if resumed_here {
                // A resumed run jumps ahead: estimate the remaining time from here on.
                bar.reset_eta();
            }
            bar.set_message(msg);
        } else {
            eprintln!(
                "iteration {}/{total} env_steps {} {msg} | rollout {:.1}s advantage {:.1}s update {:.1}s",
                r.iteration, r.env_steps, r.rollout_s, r.advantage_s, r.update_s
            );
        }
    };
    let outcome = run::train(&dir, &STOP, &mut show)?;
    bar.finish_and_clear();
    if outcome.interrupted {
        eprintln!(
            "stopped after iteration {}; checkpoint {}; continue with: macrpo train --resume {}",
            outcome.iteration,
            outcome.checkpoint.display(),
            dir.path.display()
        );
        return Ok(130);
    }
    eprintln!("done: {} iterations; checkpoint {}", outcome.iteration, outcome.checkpoint.display());
    if let Some(e) = outcome.reports.iter().rev().find_map(|r| r.eval.as_ref()) {
        macrpo::outln!(
            "final eval over {} episodes: mean {:.2} std {:.2} min {:.2} max {:.2}{}",
            e.episodes,
            e.mean,
            e.std,
            e.min,
            e.max,
            metrics_text(e)
        );
    }
    Ok(0)
}

/// Why `key` may not be overridden when `s`'s run resumes (`None`: it may). Only fields that
/// cannot change the run's outcome may: how long it goes on, how it is evaluated and watched,
/// how many threads step its envs, how many checkpoints are kept.
fn resume_refusal(key: &str, s: &scenario::Scenario) -> Option<String> {
    let metric_promotion = s.curriculum.iter().any(|st| st.promote.as_ref().is_some_and(|p| !p.metric.is_empty()));
    match key {
        "run.iterations" | "run.threads" | "run.non_finite" | "output.keep_checkpoints" => None,
        "run.eval_episodes" | "run.eval_every" | "run.eval_action" if metric_promotion => Some(
            "the scenario's curriculum promotes on an evaluation metric, so evaluations decide the run's stages".into(),
        ),
        "run.eval_episodes" | "run.eval_every" | "run.eval_action" => None,
        "run.seed" => {
            Some("the seed fixes the evaluation episodes and began the run's random stream; start a new run".into())
        }
        "run.envs" | "run.steps_per_iteration" => Some(
            "it changes what every later iteration collects, so the run would differ from the uninterrupted one".into(),
        ),
        "run.tensor_threads" => Some(
            "the learner splits its sums by thread, so later numbers would differ from the uninterrupted run".into(),
        ),
        "output.dir" | "output.name" => {
            Some("the run directory is where the run is; move the directory instead".into())
        }
        k if k.starts_with("env.") || k.starts_with("algorithm.") || k.starts_with("curriculum") => {
            Some("it changes what is learned; start a new run (or add a curriculum stage)".into())
        }
        _ => Some(
            "only run.iterations, run.eval_episodes, run.eval_every, run.eval_action, run.threads, run.non_finite \
             and output.keep_checkpoints can change on resume"
                .into(),
        ),
    }
}

/// The first Ctrl-C raises `STOP` (the work in progress ends cleanly, saying `what`); a second
/// one exits at once with 130.
fn on_interrupt(what: &'static str) -> Result<()> {
    ctrlc::set_handler(move || {
        if SIGNALS.fetch_add(1, Ordering::SeqCst) == 0 {
            eprintln!("\ninterrupt: {what} (press Ctrl-C again to quit at once)");
            STOP.store(true, Ordering::SeqCst);
        } else {
            std::process::exit(130);
        }
    })
    .context("installing the Ctrl-C handler")
}

fn record(target: PathBuf, episodes: usize, out: PathBuf, action: Option<ActionArg>, seed: u64) -> Result<i32> {
    if episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    let run = run::load_run(&target)?;
    on_interrupt("finishing the recording")?;
    let env = run.env()?;
    let policy = ActionArg::policy(action, &run.scenario);
    let opts = macrpo::record::RecordOptions { episodes, policy, seed };
    let report = macrpo::record::record(&run.learner, &run.scenario.algorithm, env, opts, &out, &STOP)?;
    let mean = report.scores.iter().sum::<f64>() / report.scores.len().max(1) as f64;
    macrpo::outln!(
        "{}: recorded {} episodes ({} steps) of {} (iteration {}) to {}; mean score {mean:.2}",
        if report.interrupted { "interrupted" } else { "done" },
        report.episodes,
        report.steps,
        run.checkpoint.display(),
        run.iteration,
        out.display()
    );
    Ok(if report.interrupted { 130 } else { 0 })
}

/// The env's episode metrics of an evaluation, e.g. ` | success 0.82 collision 0.03`.
fn metrics_text(e: &macrpo_core::EvalReport) -> String {
    if e.metrics.is_empty() {
        return String::new();
    }
    let parts: Vec<String> = e.metrics.iter().map(|(n, v, _)| format!("{n} {v:.2}")).collect();
    format!(" | {}", parts.join(" "))
}

/// What `macrpo eval` plays beside the policy: `--random-baseline`, `--untrained`, `--baseline`.
struct Compare {
    random: bool,
    untrained: bool,
    baselines: Vec<String>,
}

/// `--action` of `eval` and `record`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum ActionArg {
    /// The argmax or the Gaussian's mean (the paper's evaluation).
    Mode,
    /// The argmax, or a Gaussian's mean action after the env's clip, in expectation.
    Expected,
    /// Sampled from the policy.
    Sample,
}

impl ActionArg {
    /// The policy `arg` names, or the one `scenario` evaluates with (`run.eval_action`).
    fn policy(arg: Option<ActionArg>, scenario: &scenario::Scenario) -> EvalPolicy {
        match arg {
            Some(ActionArg::Mode) => EvalPolicy::Deterministic,
            Some(ActionArg::Expected) => EvalPolicy::Expected,
            Some(ActionArg::Sample) => EvalPolicy::Stochastic,
            None => scenario.run.eval_action.policy(),
        }
    }
}

fn eval(
    target: PathBuf,
    episodes: usize,
    action: Option<ActionArg>,
    compare: &Compare,
    overrides: &[String],
) -> Result<i32> {
    let (random_baseline, baselines) = (compare.random, &compare.baselines);
    if episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    let scenario_only = target.extension().is_some_and(|e| e == "toml");
    if !scenario_only && !overrides.is_empty() {
        bail!("--set applies only to a scenario file as the target (a checkpoint keeps its settings)");
    }
    let mut columns: Vec<(String, macrpo_core::EvalReport)> = Vec::new();
    let scenario = if scenario_only {
        if baselines.is_empty() && !random_baseline && !compare.untrained {
            bail!(
                "{}: a scenario file has no policy to evaluate; give --baseline NAME, --random-baseline or --untrained, or a run directory",
                target.display()
            );
        }
        let (s, _) = load_with(&target, overrides)?;
        configure_threads(&s)?;
        let policy = ActionArg::policy(action, &s);
        if random_baseline {
            let make = s.env_factory()?;
            let mut envs = macrpo_core::trainer::eval_envs(&s.run, &*make)?;
            let r = macrpo_core::trainer::evaluate_random(&mut envs, &s.algorithm, episodes, s.run.seed)?;
            columns.push(("random".into(), r));
        }
        if compare.untrained {
            let make = s.env_factory()?;
            let mut envs = macrpo_core::trainer::eval_envs(&s.run, &*make)?;
            columns.push(("untrained".into(), run::evaluate_untrained(&s, &mut envs, episodes, policy)?));
        }
        s
    } else {
        let run = run::load_run(&target)?;
        configure_threads(&run.scenario)?;
        let policy = ActionArg::policy(action, &run.scenario);
        if policy == EvalPolicy::Expected {
            eprintln!("playing the expected action after the env's clip (run.eval_action or --action expected)");
        }
        let mut envs = run.eval_envs()?;
        let r = run.evaluate(&mut envs, episodes, policy)?;
        macrpo::outln!(
            "{} (iteration {}): episodes {} mean {:.2} std {:.2} min {:.2} max {:.2}{}",
            run.checkpoint.display(),
            run.iteration,
            r.episodes,
            r.mean,
            r.std,
            r.min,
            r.max,
            metrics_text(&r)
        );
        columns.push((format!("learned (it {})", run.iteration), r));
        if random_baseline {
            let b = run.evaluate(&mut envs, episodes, EvalPolicy::Random)?;
            macrpo::outln!(
                "random policy: episodes {} mean {:.2} std {:.2} min {:.2} max {:.2}",
                b.episodes,
                b.mean,
                b.std,
                b.min,
                b.max
            );
            columns.push(("random".into(), b));
        }
        if compare.untrained {
            columns.push(("untrained".into(), run::evaluate_untrained(&run.scenario, &mut envs, episodes, policy)?));
        }
        drop(envs);
        // A baseline drives what it controls; the trained policy plays the rest.
        for name in baselines {
            let r = run.evaluate_baseline(name, episodes, policy).with_context(|| format!("--baseline {name}"))?;
            columns.push((name.clone(), r));
        }
        return finish_eval(&columns, scenario_only);
    };
    for name in baselines {
        let r = run::evaluate_baseline(&scenario, name, episodes).with_context(|| format!("--baseline {name}"))?;
        columns.push((name.clone(), r));
    }
    finish_eval(&columns, scenario_only)
}

/// Prints the columns side by side when there is more than one (or only baselines).
fn finish_eval(columns: &[(String, macrpo_core::EvalReport)], scenario_only: bool) -> Result<i32> {
    if columns.len() > 1 || scenario_only {
        macrpo::out!("{}", side_by_side(columns));
    }
    Ok(0)
}

/// Evaluations as a table: one column each, the score and every episode metric as rows.
fn side_by_side(columns: &[(String, macrpo_core::EvalReport)]) -> String {
    let mut rows: Vec<(String, Vec<String>)> = vec![
        ("episodes".into(), columns.iter().map(|(_, r)| r.episodes.to_string()).collect()),
        ("score".into(), columns.iter().map(|(_, r)| format!("{:.2} ± {:.2}", r.mean, r.std)).collect()),
    ];
    let mut names: Vec<&str> = Vec::new();
    for (_, r) in columns {
        for (n, _, _) in &r.metrics {
            if !names.contains(&n.as_str()) {
                names.push(n);
            }
        }
    }
    for n in names {
        let cells = columns
            .iter()
            .map(|(_, r)| r.metrics.iter().find(|(m, _, _)| m == n).map_or("-".into(), |(_, v, _)| format!("{v:.2}")))
            .collect();
        rows.push((n.to_string(), cells));
    }
    let first = rows.iter().map(|(n, _)| n.len()).max().unwrap_or(0);
    let widths: Vec<usize> = (0..columns.len())
        .map(|c| rows.iter().map(|(_, v)| v[c].chars().count()).chain([columns[c].0.len()]).max().unwrap_or(0))
        .collect();
    let mut out = format!("{:first$}", "");
    for (c, (name, _)) in columns.iter().enumerate() {
        out += &format!("  {name:>w$}", w = widths[c]);
    }
    out.push('\n');
    for (n, cells) in rows {
        out += &format!("{n:first$}");
        for (c, v) in cells.iter().enumerate() {
            out += &format!("  {v:>w$}", w = widths[c]);
        }
        out.push('\n');
    }
    out
}
