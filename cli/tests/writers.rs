//! One writer per run directory: concurrent `train`s, a directory deleted under a run, and
//! `ablate`'s runs when `ablate` itself is killed.
#![allow(clippy::unwrap_used, clippy::expect_used)] // helpers of a test crate panic on failure by design

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

const TINY: [&str; 7] = [
    "run.envs=2",
    "run.steps_per_iteration=30",
    "run.eval_episodes=2",
    "algorithm.actor_hidden=8",
    "algorithm.critic_hidden=8",
    "algorithm.batch_windows=16",
    "algorithm.epochs=1",
];

fn scenario() -> String {
    format!("{}/../scenarios/navigation-quick.toml", env!("CARGO_MANIFEST_DIR"))
}

fn command(args: &[String]) -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_macrpo"));
    cmd.args(args).stdin(Stdio::null()).stdout(Stdio::piped()).stderr(Stdio::piped());
    cmd
}

/// `train` arguments of a tiny navigation run into `out` (a new run) or of its resume.
fn train_args(out: &Path, resume: bool, iterations: usize) -> Vec<String> {
    let mut a: Vec<String> = if resume {
        vec!["train".into(), "--resume".into(), out.display().to_string()]
    } else {
        vec!["train".into(), scenario(), "--out".into(), out.display().to_string()]
    };
    a.extend(["--set".into(), format!("run.iterations={iterations}")]);
    if !resume {
        for s in TINY {
            a.extend(["--set".into(), s.into()]);
        }
    }
    a
}

fn finish(child: Child) -> (i32, String) {
    let Output { status, stderr, .. } = child.wait_with_output().unwrap();
    (status.code().unwrap_or(-1), String::from_utf8_lossy(&stderr).into_owned())
}

/// The iterations of a run's metrics.csv, in order.
fn iterations(run: &Path) -> Vec<usize> {
    let text = std::fs::read_to_string(run.join("metrics.csv")).unwrap_or_default();
    text.lines().skip(1).filter_map(|l| l.split(',').next()?.parse().ok()).collect()
}

/// Waits until `run` has `rows` rows of metrics (the run trains), failing after a minute.
fn wait_for_rows(run: &Path, rows: usize) {
    let start = Instant::now();
    while iterations(run).len() < rows {
        assert!(start.elapsed() < Duration::from_secs(60), "{} never reached {rows} rows", run.display());
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// The PID written in a run directory's lock.
fn lock_pid(run: &Path) -> u32 {
    let text = std::fs::read_to_string(run.join("run.lock")).unwrap();
    text.lines().find_map(|l| l.strip_prefix("pid ")?.trim().parse().ok()).unwrap()
}

/// Whether `pid` is a process that still runs (a zombie that nobody reaped does not run).
fn running(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .is_ok_and(|s| s.rsplit_once(')').is_some_and(|(_, rest)| !rest.trim_start().starts_with('Z')))
}

fn kill(pid: u32, signal: &str) {
    assert!(Command::new("kill").arg(format!("-{signal}")).arg(pid.to_string()).status().unwrap().success());
}

fn wait_gone(pid: u32) {
    let start = Instant::now();
    while running(pid) {
        assert!(start.elapsed() < Duration::from_secs(20), "process {pid} outlived its parent");
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn a_second_train_of_a_run_directory_is_refused_naming_the_first_and_a_kill_leaves_no_stale_lock() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    let first = command(&train_args(&run, false, 100_000)).spawn().unwrap();
    wait_for_rows(&run, 1);
    for args in [train_args(&run, true, 100_000), train_args(&run, false, 3)] {
        let (code, err) = finish(command(&args).spawn().unwrap());
        assert_eq!(code, 1, "{err}");
        let named = err.contains(&format!("is in use: process {}", first.id())) || err.contains("already holds a run");
        assert!(named, "{err}");
    }
    let (code, err) = finish(command(&train_args(&run, true, 100_000)).spawn().unwrap());
    assert_eq!(code, 1);
    assert!(err.contains(&format!("process {} (`", first.id())) && err.contains("run.lock"), "{err}");
    let pid = first.id();
    kill(pid, "KILL");
    let _ = finish(first);
    // The kernel released the lock with the process: the run resumes, and no iteration is there twice.
    let done = iterations(&run).len() + 2;
    let (code, err) = finish(command(&train_args(&run, true, done)).spawn().unwrap());
    assert_eq!(code, 0, "{err}");
    assert_eq!(iterations(&run), (1..=done).collect::<Vec<_>>());
}

#[test]
fn two_new_runs_into_one_directory_at_once_make_one_run() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    let a = command(&train_args(&run, false, 2)).spawn().unwrap();
    let b = command(&train_args(&run, false, 2)).spawn().unwrap();
    let (ra, rb) = (finish(a), finish(b));
    let codes = [ra.0, rb.0];
    assert!(codes.contains(&0) && codes.contains(&1), "{ra:?} {rb:?}");
    let loser = if ra.0 == 1 { &ra.1 } else { &rb.1 };
    assert!(loser.contains("is in use: process") || loser.contains("already holds a run"), "{loser}");
    assert_eq!(iterations(&run), vec![1, 2]);
}

#[test]
fn a_run_directory_deleted_under_a_training_run_stops_it_and_is_not_made_again() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    let child = command(&train_args(&run, false, 100_000)).spawn().unwrap();
    wait_for_rows(&run, 1);
    // The run writes files meanwhile: a removal may meet one it has not seen yet.
    while run.exists() {
        let _ = std::fs::remove_dir_all(&run);
    }
    let (code, err) = finish(child);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("was deleted, emptied, moved or replaced while the run trained"), "{err}");
    assert!(!run.exists(), "the run directory was made again");

    // Moved away and another directory put in its place: the run does not write into it.
    let child = command(&train_args(&run, false, 100_000)).spawn().unwrap();
    wait_for_rows(&run, 1);
    let moved = tmp.path().join("moved");
    std::fs::rename(&run, &moved).unwrap();
    std::fs::create_dir(&run).unwrap();
    let (code, err) = finish(child);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("was deleted, emptied, moved or replaced while the run trained"), "{err}");
    // At most the files of the iteration under way when it was replaced: no run of its own.
    assert!(!run.join("scenario.toml").exists() && iterations(&run).len() <= 1);
}

fn ablate_args(grid: &Path, iterations: usize) -> Vec<String> {
    let mut a: Vec<String> = ["ablate", &scenario(), "--variants", "lstm-icf", "--betas", "1", "--seeds", "1"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    a.extend(["--out".into(), grid.display().to_string(), "--set".into(), format!("run.iterations={iterations}")]);
    for s in TINY {
        a.extend(["--set".into(), s.into()]);
    }
    a
}

#[test]
fn ablate_killed_takes_its_runs_with_it_and_a_grid_whose_run_still_trains_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let grid = tmp.path().join("grid");
    let cell: PathBuf = grid.join("lstm-icf-beta1-seed1");
    for signal in ["KILL", "TERM"] {
        let ablate = command(&ablate_args(&grid, 100_000)).spawn().unwrap();
        wait_for_rows(&cell, iterations(&cell).len() + 1);
        let child = lock_pid(&cell);
        assert_ne!(child, ablate.id());
        if signal == "KILL" {
            // The same grid again while the first one's run trains: refused, naming it.
            let (code, err) = finish(command(&ablate_args(&grid, 100_000)).spawn().unwrap());
            assert_eq!(code, 1, "{err}");
            assert!(err.contains(&format!("is in use: process {child}")) && err.contains("still training"), "{err}");
        }
        kill(ablate.id(), signal);
        let _ = finish(ablate);
        wait_gone(child);
    }
    // Run again, the grid resumes its run where the kills left it: every iteration once.
    let done = iterations(&cell).len() + 1;
    let (code, err) = finish(command(&ablate_args(&grid, done)).spawn().unwrap());
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("resumes at iteration"), "{err}");
    assert_eq!(iterations(&cell), (1..=done).collect::<Vec<_>>());
}
