//! `macrpo ablate`: the paper's ablation grid (variants x betas x seeds) of one scenario, run as
//! child `macrpo train` processes, as many at once as the cores allow, each in its own run
//! directory under the grid's directory. Resumable: a finished run is skipped, a stopped one
//! resumes from its checkpoint, so running the same command again continues a killed grid.
//! At the end (and whenever the command is run on a finished grid) it writes `results.csv`,
//! `results.md` and `curves.png`: per cell (variant, beta) the best and final evaluation mean,
//! the mean of the last 10 evaluations, each as mean ± std over the seeds, env steps and compute
//! time, and the cells' curves with a band of one std over the seeds.

use crate::plot::{Curve, XAxis};
use crate::run::{METRICS_FILE, RunDir, read_metrics};
use crate::scenario::{self, Scenario};
use anyhow::{Context, Result, bail};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::sync::atomic::{AtomicUsize, Ordering};

/// What to run.
#[derive(Debug, Clone)]
pub struct Grid {
    /// The scenario file.
    pub scenario: PathBuf,
    /// `algorithm.variant` values (e.g. `lstm-icf`).
    pub variants: Vec<String>,
    /// `algorithm.beta` values.
    pub betas: Vec<f64>,
    /// Seeds per cell: `run.seed`, `run.seed + 1`, ...
    pub seeds: usize,
    /// Runs at once (0: one per core).
    pub jobs: usize,
    /// The grid's directory.
    pub out: PathBuf,
    /// `--set` overrides for every run.
    pub overrides: Vec<String>,
}

/// One run of the grid.
#[derive(Debug, Clone)]
struct Cell {
    variant: String,
    beta: f64,
    seed: u64,
    /// The run's `--set` overrides (the grid's, then this cell's).
    sets: Vec<String>,
    /// Its iterations when finished.
    iterations: usize,
    dir: PathBuf,
}

impl Cell {
    fn name(&self) -> String {
        format!("{}-beta{}-seed{}", self.variant, self.beta, self.seed)
    }

    /// Rows of metrics it has written (0 without a metrics file).
    fn rows(&self) -> usize {
        crate::run::metric_rows(&self.dir)
    }
}

/// The binary running now, to start the children with.
fn this_binary() -> Result<PathBuf> {
    std::env::current_exe().context("finding the macrpo binary to start the grid's runs with")
}

/// Keys ablate sets itself for every run (a `--set` of one of them would be overridden).
const OWN_KEYS: [&str; 5] = ["algorithm.variant", "algorithm.beta", "run.seed", "run.threads", "run.tensor_threads"];

/// Runs the grid (or what is left of it) and writes the results. `signals` counts the
/// interrupts (Ctrl-C) so far: the first stops starting runs and passes one SIGINT to each
/// running one (it stops after its iteration), a second passes another (they stop at once).
/// Returns whether every run has finished. The children never outlive this call.
pub fn ablate(g: &Grid, signals: &AtomicUsize) -> Result<bool> {
    if g.variants.is_empty() || g.betas.is_empty() || g.seeds == 0 {
        bail!("ablate needs at least one variant, one beta and one seed");
    }
    for o in &g.overrides {
        let key = o.split_once('=').map_or(o.as_str(), |(k, _)| k).trim();
        if OWN_KEYS.contains(&key) {
            bail!(
                "--set {o}: ablate sets {key} itself for each run (--variants, --betas, --seeds from the scenario's \
                 run.seed, --jobs for the threads)"
            );
        }
    }
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let jobs = if g.jobs == 0 { cores } else { g.jobs };
    let threads = (cores / jobs).max(1);
    let (_, text) = scenario::load(&g.scenario)?;
    let mut cells: Vec<Cell> = Vec::new();
    for variant in &g.variants {
        for (b, &beta) in g.betas.iter().enumerate() {
            for k in 0..g.seeds {
                let mut sets = g.overrides.clone();
                sets.push(format!("run.threads={threads}"));
                sets.push(format!("run.tensor_threads={threads}"));
                sets.push(format!("algorithm.variant=\"{variant}\""));
                sets.push(format!("algorithm.beta={beta}"));
                // Checked here, so a bad variant or override fails before any run starts.
                let (s, _) = scenario::apply_overrides(&g.scenario, &text, &sets)?;
                if b > 0 && !s.algorithm.variant.combines_advantage() {
                    // Beta weighs the others' rewards in the joint advantage, which this
                    // variant does not use: its runs at the first beta stand for every beta.
                    continue;
                }
                let seed = s.run.seed + k as u64;
                sets.push(format!("run.seed={seed}"));
                let mut cell = Cell {
                    variant: variant.clone(),
                    beta,
                    seed,
                    sets,
                    iterations: s.run.iterations,
                    dir: PathBuf::new(),
                };
                cell.dir = g.out.join(cell.name());
                // A value given twice (`--betas 0.5,0.50`) is one cell.
                if !cells.iter().any(|c| c.name() == cell.name()) {
                    cells.push(cell);
                }
            }
        }
    }
    std::fs::create_dir_all(&g.out).with_context(|| format!("creating {}", g.out.display()))?;
    let exe = this_binary()?;
    let mut waiting: Vec<&Cell> = cells.iter().filter(|c| c.rows() < c.iterations).collect();
    for c in &waiting {
        check_resumable(g, c)?;
    }
    let done = cells.len() - waiting.len();
    eprintln!(
        "ablate: {} runs ({} variants x {} betas x {} seeds) in {}; {done} already finished; {jobs} at once, {threads} thread(s) each",
        cells.len(),
        g.variants.len(),
        g.betas.len(),
        g.seeds,
        g.out.display()
    );
    waiting.reverse();
    let mut running: Vec<(&Cell, Child)> = Vec::new();
    let mut failed = Vec::new();
    let result = drive(g, &exe, jobs, &mut waiting, &mut running, &mut failed, signals);
    if let Err(e) = result {
        // Nothing keeps training unwatched: the running children are stopped and waited for.
        for (cell, child) in running.iter_mut() {
            interrupt(cell, child);
            let _ = child.wait();
        }
        return Err(e);
    }
    let complete = cells.iter().all(|c| c.rows() >= c.iterations);
    write_results(g, &cells)?;
    if !failed.is_empty() && signals.load(Ordering::SeqCst) == 0 {
        bail!("{} of the grid's runs failed: {} (their logs are beside them)", failed.len(), failed.join(", "));
    }
    Ok(complete)
}

/// One SIGINT to a child (they run in process groups of their own, which a terminal's Ctrl-C
/// does not reach).
fn interrupt(cell: &Cell, child: &Child) {
    let sent = Command::new("kill").arg("-INT").arg(child.id().to_string()).status();
    if !sent.is_ok_and(|s| s.success()) {
        eprintln!("ablate: could not pass the interrupt to {} (pid {})", cell.name(), child.id());
    }
}

/// Starts the waiting runs, `jobs` at once, until none is left or running.
fn drive<'c>(
    g: &Grid,
    exe: &Path,
    jobs: usize,
    waiting: &mut Vec<&'c Cell>,
    running: &mut Vec<(&'c Cell, Child)>,
    failed: &mut Vec<String>,
    signals: &AtomicUsize,
) -> Result<()> {
    let mut forwarded = 0;
    loop {
        let now = signals.load(Ordering::SeqCst);
        while forwarded < now {
            for (cell, child) in running.iter() {
                interrupt(cell, child);
            }
            forwarded += 1;
        }
        while running.len() < jobs && now == 0 {
            let Some(cell) = waiting.pop() else { break };
            let child = start(exe, g, cell)?;
            running.push((cell, child));
        }
        if running.is_empty() {
            return Ok(());
        }
        std::thread::sleep(std::time::Duration::from_millis(200));
        let mut k = 0;
        while k < running.len() {
            let (cell, child) = &mut running[k];
            match child.try_wait().with_context(|| format!("waiting for {}", cell.name()))? {
                Some(status) if status.success() => {
                    eprintln!("ablate: {} finished ({} iterations)", cell.name(), cell.rows());
                }
                Some(status) => {
                    eprintln!(
                        "ablate: {} stopped ({status}) after {} iterations; its log: {}",
                        cell.name(),
                        cell.rows(),
                        log_path(g, cell).display()
                    );
                    failed.push(cell.name());
                }
                None => {
                    k += 1;
                    continue;
                }
            }
            running.remove(k);
        }
    }
}

/// The `--set` list a run was started with, kept beside it so that a later command with other
/// settings does not resume it silently under them.
fn sets_path(g: &Grid, cell: &Cell) -> PathBuf {
    g.out.join(format!("{}.sets", cell.name()))
}

/// The settings a resume would keep: every `--set` but `run.iterations`.
fn fixed_sets(sets: &[String]) -> Vec<String> {
    sets.iter().filter(|s| !s.trim_start().starts_with("run.iterations")).cloned().collect()
}

/// A started run may be resumed only with the settings it was started with; a directory may be
/// replaced only when it holds nothing of a run (a kill before its first checkpoint).
fn check_resumable(g: &Grid, cell: &Cell) -> Result<()> {
    if !cell.dir.exists() {
        return Ok(());
    }
    if let Some(held) = crate::run::RunLock::holder(&cell.dir)? {
        bail!("{held} (the grid's run {} is still training; an earlier `ablate` of this grid?)", cell.name());
    }
    let dir = RunDir::open(&cell.dir);
    let has_checkpoint = dir.as_ref().ok().and_then(|d| d.latest_checkpoint().ok().flatten()).is_some();
    if has_checkpoint {
        let stored = std::fs::read_to_string(sets_path(g, cell)).unwrap_or_default();
        let stored: Vec<String> = stored.lines().map(str::to_string).collect();
        if fixed_sets(&stored) != fixed_sets(&cell.sets) {
            bail!(
                "{} was started with other settings ({}: {}); this command would resume it with {}. Use another --out, or the same --set options",
                cell.dir.display(),
                sets_path(g, cell).display(),
                fixed_sets(&stored).join(" "),
                fixed_sets(&cell.sets).join(" ")
            );
        }
        return Ok(());
    }
    let empty_run = dir.is_ok()
        && cell.rows() == 0
        && std::fs::read_dir(cell.dir.join("checkpoints")).map_or(true, |mut d| d.next().is_none());
    if !empty_run {
        bail!(
            "{} is in the way: it is not a run of this grid that can resume (no loadable checkpoint, but metrics, \
             damaged checkpoints or other files); move it away or use another --out",
            cell.dir.display()
        );
    }
    Ok(())
}

fn log_path(g: &Grid, cell: &Cell) -> PathBuf {
    g.out.join(format!("{}.log", cell.name()))
}

/// The child of `cmd` gets SIGTERM when this process ends, however it ends (a SIGKILL, or a
/// SIGTERM such as `timeout` sends, included): a grid's runs never train on unwatched, and a
/// killed run resumes from its newest checkpoint as after any kill. The children run in process
/// groups of their own, which a terminal's Ctrl-C does not reach, so nothing else would stop them.
fn die_with_this_process(cmd: &mut Command) {
    // The parent's pid before the fork: a parent that died before `prctl` took effect shows as
    // a different parent afterwards.
    let parent = std::process::id() as libc::pid_t;
    #[allow(unsafe_code)]
    // SAFETY: the closure runs in the forked child before exec and calls only async-signal-safe
    // functions (prctl, getppid, _exit), allocating nothing.
    unsafe {
        std::os::unix::process::CommandExt::pre_exec(cmd, move || {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM, 0, 0, 0) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            if libc::getppid() != parent {
                libc::_exit(143);
            }
            Ok(())
        });
    }
}

/// Starts a cell's `macrpo train`: afresh, or resumed from its checkpoint.
fn start(exe: &Path, g: &Grid, cell: &Cell) -> Result<Child> {
    let log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(log_path(g, cell))
        .with_context(|| format!("opening {}", log_path(g, cell).display()))?;
    let mut cmd = Command::new(exe);
    // `check_resumable` has vouched for the directory: a run with a checkpoint, or nothing.
    let resumable = RunDir::open(&cell.dir).and_then(|d| d.latest_checkpoint()).ok().flatten().is_some();
    if resumable {
        cmd.arg("train").arg("--resume").arg(&cell.dir).arg("--set").arg(format!("run.iterations={}", cell.iterations));
        eprintln!("ablate: {} resumes at iteration {}", cell.name(), cell.rows());
    } else {
        if cell.dir.exists() {
            // Started but killed before its first checkpoint: nothing in it to keep.
            std::fs::remove_dir_all(&cell.dir).with_context(|| format!("removing {}", cell.dir.display()))?;
        }
        cmd.arg("train").arg(&g.scenario).arg("--out").arg(&cell.dir);
        for s in &cell.sets {
            cmd.arg("--set").arg(s);
        }
        crate::run::write_atomic(&sets_path(g, cell), cell.sets.join("\n").as_bytes())?;
        eprintln!("ablate: {} starts", cell.name());
    }
    cmd.stdin(std::process::Stdio::null()).stdout(log.try_clone()?).stderr(log);
    std::os::unix::process::CommandExt::process_group(&mut cmd, 0);
    die_with_this_process(&mut cmd);
    cmd.spawn().with_context(|| format!("starting {} for {}", exe.display(), cell.name()))
}

/// One cell's figures over its seeds.
#[derive(Debug, Clone, Default)]
struct Summary {
    best: Vec<f64>,
    last: Vec<f64>,
    last10: Vec<f64>,
    env_steps: Vec<f64>,
    wall_s: Vec<f64>,
    iterations: Vec<f64>,
    /// Seeds whose run has done all its iterations.
    finished: usize,
    /// Per seed, its (iteration, evaluation mean) points.
    evals: Vec<Vec<(f64, f64)>>,
}

fn mean_std(v: &[f64]) -> (f64, f64) {
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let m = v.iter().sum::<f64>() / v.len() as f64;
    let var = if v.len() > 1 { v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (v.len() - 1) as f64 } else { 0.0 };
    (m, var.sqrt())
}

/// results.csv, results.md and curves.png from the runs' metrics (finished or not).
fn write_results(g: &Grid, cells: &[Cell]) -> Result<()> {
    // Cells in the command line's order.
    let mut order: Vec<(String, String)> = Vec::new();
    let mut by_cell: BTreeMap<(String, String), Summary> = BTreeMap::new();
    for c in cells {
        let path = c.dir.join(METRICS_FILE);
        if !path.is_file() {
            continue;
        }
        let rows = read_metrics(&path)?;
        let evals: Vec<(f64, f64)> = rows
            .iter()
            .filter(|r| r.get("eval_episodes").is_some_and(|e| *e > 0.0))
            .filter_map(|r| Some((*r.get("iteration")?, *r.get("eval_mean")?)))
            .filter(|(_, m)| m.is_finite())
            .collect();
        if evals.is_empty() {
            continue;
        }
        let key = (c.variant.clone(), format!("{}", c.beta));
        if !order.contains(&key) {
            order.push(key.clone());
        }
        let s = by_cell.entry(key).or_default();
        let scores: Vec<f64> = evals.iter().map(|e| e.1).collect();
        s.best.push(scores.iter().copied().fold(f64::NEG_INFINITY, f64::max));
        s.last.push(*scores.last().unwrap_or(&f64::NAN));
        let tail = &scores[scores.len().saturating_sub(10)..];
        s.last10.push(tail.iter().sum::<f64>() / tail.len() as f64);
        let last = rows.last();
        s.env_steps.push(last.and_then(|r| r.get("env_steps").copied()).unwrap_or(f64::NAN));
        s.iterations.push(rows.len() as f64);
        s.finished += usize::from(rows.len() >= c.iterations);
        let wall: f64 = rows
            .iter()
            .map(|r| ["rollout_s", "advantage_s", "update_s", "eval_s"].iter().filter_map(|k| r.get(*k)).sum::<f64>())
            .sum();
        s.wall_s.push(wall);
        s.evals.push(evals);
    }
    let mut csv = String::from(
        "variant,beta,seeds,finished_seeds,iterations_mean,best_mean,best_std,final_mean,final_std,last10_mean,last10_std,env_steps_mean,compute_s_mean\n",
    );
    // Single-quoted for a POSIX shell, so TOML strings keep their quotes when pasted.
    let sets: String = g.overrides.iter().map(|o| format!(" --set '{}'", o.replace('\'', "'\\''"))).collect();
    let mut md = format!(
        "# Ablation grid: {}\n\nEvaluation means (mean ± std over seeds). Best: the highest evaluation of a run; final: its last; last 10: the mean of its last 10 evaluations; compute time: the sum of a run's rollout, advantage, update and evaluation times (checkpoints, metrics files and start-up not counted). Variants that do not combine the agents' advantages (the NIC ones) ignore beta and run at the first one only. Regenerate (finished runs are skipped):\n\n```sh\nmacrpo ablate {} --variants {} --betas {} --seeds {} --out {}{sets}\n```\n\nSeeds: the runs with metrics, and of them how many have finished (a grid still running, or stopped, is summarised as far as it got).\n\n| variant | beta | seeds (finished) | iterations | best | final | last 10 | env steps | compute time (min) |\n|---|---|---|---|---|---|---|---|---|\n",
        g.scenario.display(),
        g.scenario.display(),
        g.variants.join(","),
        g.betas.iter().map(|b| b.to_string()).collect::<Vec<_>>().join(","),
        g.seeds,
        g.out.display()
    );
    let mut curves = Vec::new();
    for key in &order {
        let (variant, beta) = key;
        let s = &by_cell[key];
        let evals = &s.evals;
        let (bm, bs) = mean_std(&s.best);
        let (fm, fs) = mean_std(&s.last);
        let (lm, ls) = mean_std(&s.last10);
        let (it, _) = mean_std(&s.iterations);
        let (steps, _) = mean_std(&s.env_steps);
        let (wall, _) = mean_std(&s.wall_s);
        let n = s.best.len();
        let fin = s.finished;
        csv.push_str(&format!("{variant},{beta},{n},{fin},{it},{bm},{bs},{fm},{fs},{lm},{ls},{steps},{wall}\n"));
        md.push_str(&format!(
            "| {variant} | {beta} | {n} ({fin}) | {it:.0} | {bm:.1} ± {bs:.1} | {fm:.1} ± {fs:.1} | {lm:.1} ± {ls:.1} | {steps:.0} | {:.1} |\n",
            wall / 60.0
        ));
        // The seeds' mean and std at each iteration every seed evaluated.
        let mut at: BTreeMap<u64, Vec<f64>> = BTreeMap::new();
        for e in evals {
            for &(it, m) in e {
                at.entry(it as u64).or_default().push(m);
            }
        }
        let points: Vec<(f64, f64, f64)> = at
            .iter()
            .filter(|(_, v)| v.len() == evals.len())
            .map(|(it, v)| {
                let (m, sd) = mean_std(v);
                (*it as f64, m, sd)
            })
            .collect();
        if !points.is_empty() {
            curves.push(Curve {
                label: format!("{variant}, beta {beta} ({n} seeds)"),
                points,
                stage_starts: Vec::new(),
                ramp_ends: Vec::new(),
            });
        }
    }
    crate::run::write_atomic(&g.out.join("results.csv"), csv.as_bytes())?;
    crate::run::write_atomic(&g.out.join("results.md"), md.as_bytes())?;
    if !curves.is_empty() {
        crate::plot::draw_curves(
            &curves,
            &g.out.join("curves.png"),
            XAxis::Iterations,
            (900, 540),
            "evaluation score (mean ± std over seeds)",
        )?;
    }
    eprintln!("ablate: wrote {} (results.csv, results.md, curves.png)", g.out.display());
    Ok(())
}

/// The grid's default directory: `output.dir/ablate-<scenario name>`, relative to where macrpo
/// runs (as run directories are).
pub fn default_out(s: &Scenario) -> PathBuf {
    PathBuf::from(&s.output.dir).join(format!("ablate-{}", s.name))
}
