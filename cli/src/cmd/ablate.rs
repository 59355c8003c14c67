//! `macrpo ablate`: the ablation grid, its runs as child trainers.

use super::{SIGNALS, load_with};
use anyhow::{Context, Result};
use std::path::PathBuf;
use std::sync::atomic::Ordering;

/// Runs the grid; 130 when Ctrl-C stopped it before the end.
#[allow(clippy::too_many_arguments)]
pub fn run(
    scenario: PathBuf,
    variants: Vec<String>,
    betas: Vec<f64>,
    seeds: usize,
    jobs: usize,
    out: Option<PathBuf>,
    overrides: Vec<String>,
) -> Result<i32> {
    let (s, _) = load_with(&scenario, &overrides)?;
    let out = out.unwrap_or_else(|| macrpo::ablate::default_out(&s));
    let grid = macrpo::ablate::Grid { scenario, variants, betas, seeds, jobs, out, overrides };
    // Every Ctrl-C is passed on to the running trainers (the first stops them after
    // their iteration, a second at once); this process waits for them either way.
    ctrlc::set_handler(|| {
        if SIGNALS.fetch_add(1, Ordering::SeqCst) == 0 {
            eprintln!("\ninterrupt: the grid's runs stop after their current iteration (Ctrl-C again: at once)");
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
