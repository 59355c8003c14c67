//! `macrpo ablate`: the paper's ablation grid (variants x betas x seeds) of one scenario, run as
//! child `macrpo train` processes, as many at once as the cores allow, each in its own run
//! directory under the grid's directory. Resumable: a finished run is skipped, a stopped one
//! resumes from its checkpoint, so running the same command again continues a killed grid.
//! At the end (and whenever the command is run on a finished grid) it writes `results.csv`,
//! `results.md` and `curves.png`: per cell (variant, beta) the best and final evaluation mean,
//! the mean of the last 10 evaluations, each as mean ± std over the seeds, env steps and wall
//! time, and the cells' curves with a band of one std over the seeds.

use crate::plot::{Curve, XAxis};
use crate::run::{METRICS_FILE, RunDir, read_metrics};
use crate::scenario::{self, Scenario};
use anyhow::{Context, Result, bail};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::sync::atomic::{AtomicBool, Ordering};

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
        std::fs::read_to_string(self.dir.join(METRICS_FILE)).map_or(0, |t| t.lines().count().saturating_sub(1))
    }
}

/// The binary running now, to start the children with.
fn this_binary() -> Result<PathBuf> {
    std::env::current_exe().context("finding the macrpo binary to start the grid's runs with")
}

/// Runs the grid (or what is left of it) and writes the results. `stop` (Ctrl-C) stops
/// starting runs; the running ones get the signal themselves and stop at their next iteration.
pub fn ablate(g: &Grid, stop: &AtomicBool) -> Result<bool> {
    if g.variants.is_empty() || g.betas.is_empty() || g.seeds == 0 {
        bail!("ablate needs at least one variant, one beta and one seed");
    }
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let jobs = if g.jobs == 0 { cores } else { g.jobs };
    let threads = (cores / jobs).max(1);
    let (_, text) = scenario::load(&g.scenario)?;
    let mut cells = Vec::new();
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
                cells.push(cell);
            }
        }
    }
    std::fs::create_dir_all(&g.out).with_context(|| format!("creating {}", g.out.display()))?;
    let exe = this_binary()?;
    let mut waiting: Vec<&Cell> = cells.iter().filter(|c| c.rows() < c.iterations).collect();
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
    let mut forwarded = false;
    loop {
        if stop.load(Ordering::SeqCst) && !forwarded {
            // The children run in process groups of their own (a terminal's Ctrl-C reaches
            // only this process): each gets one SIGINT and stops after its iteration.
            for (cell, child) in &running {
                let sent = Command::new("kill").arg("-INT").arg(child.id().to_string()).status();
                if !sent.is_ok_and(|s| s.success()) {
                    eprintln!("ablate: could not pass the interrupt to {} (pid {})", cell.name(), child.id());
                }
            }
            forwarded = true;
        }
        while running.len() < jobs && !stop.load(Ordering::SeqCst) {
            let Some(cell) = waiting.pop() else { break };
            let child = start(&exe, g, cell)?;
            running.push((cell, child));
        }
        if running.is_empty() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(200));
        let mut still = Vec::new();
        for (cell, mut child) in running {
            match child.try_wait()? {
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
                None => still.push((cell, child)),
            }
        }
        running = still;
    }
    let complete = cells.iter().all(|c| c.rows() >= c.iterations);
    write_results(g, &cells)?;
    if !failed.is_empty() && !stop.load(Ordering::SeqCst) {
        bail!("{} of the grid's runs failed: {} (their logs are beside them)", failed.len(), failed.join(", "));
    }
    Ok(complete)
}

fn log_path(g: &Grid, cell: &Cell) -> PathBuf {
    g.out.join(format!("{}.log", cell.name()))
}

/// Starts a cell's `macrpo train`: afresh, or resumed from its checkpoint.
fn start(exe: &Path, g: &Grid, cell: &Cell) -> Result<Child> {
    let log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(log_path(g, cell))
        .with_context(|| format!("opening {}", log_path(g, cell).display()))?;
    let mut cmd = Command::new(exe);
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
        eprintln!("ablate: {} starts", cell.name());
    }
    cmd.stdout(log.try_clone()?).stderr(log);
    std::os::unix::process::CommandExt::process_group(&mut cmd, 0);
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
        let s = by_cell.entry((c.variant.clone(), format!("{}", c.beta))).or_default();
        let scores: Vec<f64> = evals.iter().map(|e| e.1).collect();
        s.best.push(scores.iter().copied().fold(f64::NEG_INFINITY, f64::max));
        s.last.push(*scores.last().unwrap_or(&f64::NAN));
        let tail = &scores[scores.len().saturating_sub(10)..];
        s.last10.push(tail.iter().sum::<f64>() / tail.len() as f64);
        let last = rows.last();
        s.env_steps.push(last.and_then(|r| r.get("env_steps").copied()).unwrap_or(f64::NAN));
        s.iterations.push(rows.len() as f64);
        let wall: f64 = rows
            .iter()
            .map(|r| ["rollout_s", "advantage_s", "update_s", "eval_s"].iter().filter_map(|k| r.get(*k)).sum::<f64>())
            .sum();
        s.wall_s.push(wall);
        s.evals.push(evals);
    }
    let mut csv = String::from(
        "variant,beta,seeds,iterations_mean,best_mean,best_std,final_mean,final_std,last10_mean,last10_std,env_steps_mean,wall_s_mean\n",
    );
    let sets: String = g.overrides.iter().map(|o| format!(" --set {o}")).collect();
    let mut md = format!(
        "# Ablation grid: {}\n\nEvaluation means (mean ± std over seeds). Best: the highest evaluation of a run; final: its last; last 10: the mean of its last 10 evaluations; wall time: the run's rollout, advantage, update and evaluation time. Variants that do not combine the agents' advantages (the NIC ones) ignore beta and run at the first one only. Regenerate (finished runs are skipped):\n\n```sh\nmacrpo ablate {} --variants {} --betas {} --seeds {} --out {}{sets}\n```\n\n| variant | beta | seeds | iterations | best | final | last 10 | env steps | wall time (min) |\n|---|---|---|---|---|---|---|---|---|\n",
        g.scenario.display(),
        g.scenario.display(),
        g.variants.join(","),
        g.betas.iter().map(|b| b.to_string()).collect::<Vec<_>>().join(","),
        g.seeds,
        g.out.display()
    );
    let mut curves = Vec::new();
    for ((variant, beta), s) in &by_cell {
        let evals = &s.evals;
        let (bm, bs) = mean_std(&s.best);
        let (fm, fs) = mean_std(&s.last);
        let (lm, ls) = mean_std(&s.last10);
        let (it, _) = mean_std(&s.iterations);
        let (steps, _) = mean_std(&s.env_steps);
        let (wall, _) = mean_std(&s.wall_s);
        let n = s.best.len();
        csv.push_str(&format!("{variant},{beta},{n},{it},{bm},{bs},{fm},{fs},{lm},{ls},{steps},{wall}\n"));
        md.push_str(&format!(
            "| {variant} | {beta} | {n} | {it:.0} | {bm:.1} ± {bs:.1} | {fm:.1} ± {fs:.1} | {lm:.1} ± {ls:.1} | {steps:.0} | {:.1} |\n",
            wall / 60.0
        ));
        // The seeds' mean and std at each iteration all of them reached.
        let common = evals.iter().map(Vec::len).min().unwrap_or(0);
        let points: Vec<(f64, f64, f64)> = (0..common)
            .map(|i| {
                let (m, sd) = mean_std(&evals.iter().map(|e| e[i].1).collect::<Vec<_>>());
                (evals[0][i].0, m, sd)
            })
            .collect();
        if !points.is_empty() {
            curves.push(Curve { label: format!("{variant}, beta {beta} ({n} seeds)"), points });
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
