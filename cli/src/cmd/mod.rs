//! The bodies of the `macrpo` subcommands, one module each; `main.rs` parses the command
//! line and dispatches here. What several commands share (loading a scenario with `--set`,
//! thread counts, Ctrl-C) is below.

pub mod ablate;
pub mod bench;
pub mod eval;
pub mod plot;
pub mod record;
pub mod scenario;
pub mod train;

use anyhow::{Context, Result};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

pub static STOP: AtomicBool = AtomicBool::new(false);
pub static SIGNALS: AtomicUsize = AtomicUsize::new(0);

pub fn default_bench_scenario() -> PathBuf {
    PathBuf::from("scenarios/navigation-paper.toml")
}

pub fn load_with(file: &std::path::Path, overrides: &[String]) -> Result<(macrpo::scenario::Scenario, String)> {
    let (_, text) = macrpo::scenario::load(file)?;
    Ok(macrpo::scenario::apply_overrides(file, &text, overrides)?)
}

/// Sets env and tensor thread counts once, before any thread pool starts; every env thread
/// runs the env kind's start hook (Python envs with `pin_cpus` pin env thread k to the CPU of
/// worker k).
pub fn configure_threads(s: &macrpo::scenario::Scenario) -> Result<()> {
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

/// The first Ctrl-C raises `STOP` (the work in progress ends cleanly, saying `what`); a second
/// one exits at once with 130.
pub fn on_interrupt(what: &'static str) -> Result<()> {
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
