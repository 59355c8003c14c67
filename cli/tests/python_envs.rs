//! `macrpo` with Python envs in env workers, end to end: a short multiwalker run that resumes,
//! a Python exception, a worker killed mid-run, a missing module, venv or worker binary.
//! The envs of tests/python/macrpo_test_envs.py are made to fail on purpose.
#![allow(clippy::unwrap_used, clippy::expect_used)] // helpers of a test crate panic on failure by design

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn run(args: &[&str], envs: &[(&str, &str)]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_macrpo")).args(args).envs(envs.iter().copied()).output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A scenario of the failing test env in `dir`, with extra `[env.pettingzoo.kwargs]` lines.
fn faulty_scenario(dir: &Path, kwargs: &str, iterations: usize) -> String {
    let text = format!(
        "name = \"faulty\"\n[env]\nkind = \"pettingzoo\"\n[env.pettingzoo]\nmodule = \"macrpo_test_envs\"\n\
         python_path = [\"{}\"]\nworkers = 1\n[env.pettingzoo.kwargs]\n{kwargs}\n\
         [algorithm]\nactor_hidden = 8\ncritic_hidden = 8\nbatch_windows = 8\nepochs = 1\nsequence_length = 5\n\
         [run]\nenvs = 2\nsteps_per_iteration = 20\neval_episodes = 2\niterations = {iterations}\n",
        repo().join("tests/python").display()
    );
    let path = dir.join("faulty.toml");
    std::fs::write(&path, text).unwrap();
    path.to_str().unwrap().to_string()
}

/// The numbered checkpoints (not `best.safetensors`).
fn checkpoints(run: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(run.join("checkpoints"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with("iter-"))
        .collect();
    names.sort();
    names
}

fn metric_rows(run: &Path) -> usize {
    std::fs::read_to_string(run.join("metrics.csv")).map_or(0, |t| t.lines().count().saturating_sub(1))
}

#[test]
fn multiwalker_trains_two_iterations_through_workers_and_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("mw");
    let sc = repo().join("scenarios/multiwalker.toml");
    // Every iteration evaluated (the scenario evaluates every tenth); episodes are carried
    // across iterations as the scenario ships, and a resume starts new ones.
    let small = [
        "--set",
        "run.envs=4",
        "--set",
        "run.steps_per_iteration=100",
        "--set",
        "run.eval_episodes=4",
        "--set",
        "run.eval_every=1",
    ];
    let mut args = vec!["train", sc.to_str().unwrap(), "--out", out.to_str().unwrap(), "--set", "run.iterations=2"];
    args.extend_from_slice(&small);
    let (code, _, err) = run(&args, &[]);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("iteration 2/2"), "{err}");
    assert!(err.contains("package_distance"), "evaluation reports the package distance: {err}");
    assert_eq!(metric_rows(&out), 2);
    let (code, _, err) = run(&["train", "--resume", out.to_str().unwrap(), "--set", "run.iterations=3"], &[]);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("iteration 3/3"), "{err}");
    assert_eq!(metric_rows(&out), 3);
    let eval = std::fs::read_to_string(out.join("eval_metrics.csv")).unwrap();
    assert!(eval.lines().filter(|l| l.contains(",package_distance,")).count() == 3, "{eval}");
    // The scene hook makes the run recordable; Foxglove's SDK accepts every scene message.
    let mcap = dir.path().join("mw.mcap");
    let (code, _, err) =
        run(&["record", out.to_str().unwrap(), "--episodes", "2", "--out", mcap.to_str().unwrap()], &[]);
    assert_eq!(code, 0, "{err}");
    let check = Command::new(repo().join(".venv/bin/python"))
        .arg(repo().join("tests/python/check_recording.py"))
        .arg(&mcap)
        .output()
        .unwrap();
    let report = String::from_utf8_lossy(&check.stdout);
    assert!(check.status.success(), "{report}{}", String::from_utf8_lossy(&check.stderr));
    let v: serde_json::Value = serde_json::from_str(&report).unwrap();
    let steps = v["counts"]["/agents/walker_0"].as_u64().unwrap();
    assert!(steps > 0, "{report}");
    // One scene per step plus the start of each of the 2 episodes.
    assert_eq!(v["counts"]["/scene"].as_u64().unwrap(), steps + 2, "{report}");
    assert!(v["entities"].as_u64().unwrap() > 10 * steps, "terrain, 3 x (hull + 4 legs), package: {report}");
}

#[test]
fn a_moved_run_directory_keeps_its_hooks_and_eval_builds_only_the_evaluation_envs() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir_all(dir.path().join("hooks")).unwrap();
    std::fs::write(
        dir.path().join("hooks/t.py"),
        "def episode_metrics(env):\n    return {\"steps\": float(env.unwrapped.t)}\n",
    )
    .unwrap();
    let log = dir.path().join("created.log");
    let sc = faulty_scenario(dir.path(), &format!("created_log = \"{}\"", log.display()), 1);
    let text = std::fs::read_to_string(&sc)
        .unwrap()
        .replace("workers = 1\n", "workers = 1\nepisode_metrics = \"hooks/t.py:episode_metrics\"\n");
    std::fs::write(&sc, text).unwrap();
    let out = dir.path().join("run");
    let (code, _, err) = run(&["train", &sc, "--out", out.to_str().unwrap()], &[]);
    assert_eq!(code, 0, "{err}");
    // The run directory holds its copy of the hook and names it relative to itself.
    let resolved = std::fs::read_to_string(out.join("scenario.toml")).unwrap();
    assert!(resolved.contains("episode_metrics = \"hooks/t.py:episode_metrics\""), "{resolved}");
    // Moved, with the scenario's own hook gone: training's 2 envs and 2 evaluation envs were
    // made; eval makes the 2 evaluation envs only, and the hook still reports.
    let moved = dir.path().join("moved/run");
    std::fs::create_dir_all(moved.parent().unwrap()).unwrap();
    std::fs::rename(&out, &moved).unwrap();
    std::fs::remove_dir_all(dir.path().join("hooks")).unwrap();
    assert_eq!(std::fs::read_to_string(&log).unwrap().lines().count(), 4);
    std::fs::remove_file(&log).unwrap();
    let (code, stdout, err) = run(&["eval", moved.to_str().unwrap(), "--episodes", "2"], &[]);
    assert_eq!(code, 0, "{err}");
    assert!(stdout.contains("steps 20.00"), "{stdout}");
    assert_eq!(std::fs::read_to_string(&log).unwrap().lines().count(), 2);
}

#[test]
fn a_python_exception_stops_training_with_its_traceback_and_keeps_the_checkpoints() {
    let dir = tempfile::tempdir().unwrap();
    // Each env instance raises at its 50th step: in the third iteration's rollout (20 steps each).
    let sc = faulty_scenario(dir.path(), "raise_at = 50", 3);
    let out = dir.path().join("run");
    let (code, _, err) = run(&["train", &sc, "--out", out.to_str().unwrap()], &[]);
    assert_ne!(code, 0);
    assert!(err.contains("ValueError in step: the simulator lost track of agent_1's vehicle"), "{err}");
    // A simulator's own exception names no agent (only an adapter's AgentError does): the
    // worker does not guess one from the message text.
    assert!(!err.contains("(agent "), "no agent is guessed: {err}");
    assert!(err.contains("pettingzoo macrpo_test_envs (worker 0 pid"), "the env kind and worker: {err}");
    assert!(err.contains("Python traceback:") && err.contains("macrpo_test_envs.py"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(checkpoints(&out), ["iter-000000.safetensors", "iter-000001.safetensors", "iter-000002.safetensors"]);
    // The run goes on from its last checkpoint (the new env instances count from zero again).
    let (code, _, err) = run(&["train", "--resume", out.to_str().unwrap()], &[]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(metric_rows(&out), 3);
}

/// The macrpo process's child processes (its env workers).
fn children(pid: u32) -> Vec<u32> {
    // Each thread's own children: the workers are started by the threads that make the envs.
    let mut found: Vec<u32> = std::fs::read_dir(format!("/proc/{pid}/task"))
        .map(|tasks| {
            tasks
                .flatten()
                .flat_map(|t| {
                    std::fs::read_to_string(t.path().join("children"))
                        .unwrap_or_default()
                        .split_whitespace()
                        .filter_map(|p| p.parse().ok())
                        .collect::<Vec<u32>>()
                })
                .collect()
        })
        .unwrap_or_default();
    found.sort_unstable();
    found
}

/// The faulty scenario's 20-step episodes carried across iterations of 15 steps, as the shipped
/// multiwalker scenario carries its episodes.
const CARRIED: [&str; 4] = ["--set", "run.carry_episodes=true", "--set", "run.steps_per_iteration=15"];

#[test]
fn a_worker_killed_mid_run_is_restarted_and_training_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let iterations = 12;
    let sc = faulty_scenario(dir.path(), "sleep_s = 0.004", iterations);
    let out = dir.path().join("run");
    let err = kill_a_worker_mid_run(&["train", &sc, "--out", out.to_str().unwrap()], &out, iterations, 1, 0);
    assert!(err.contains("env worker 0 killed by signal 9 (SIGKILL); restarting it"), "{err}");
    // The same with episodes carried across iterations shorter than an episode (the shipped
    // multiwalker scenario's way): the restarted worker's envs start new episodes and the run
    // goes on carrying them.
    let out = dir.path().join("carried");
    let mut args = vec!["train", sc.as_str(), "--out", out.to_str().unwrap()];
    args.extend_from_slice(&CARRIED);
    let err = kill_a_worker_mid_run(&args, &out, iterations, 1, 0);
    assert!(err.contains("env worker 0 killed by signal 9 (SIGKILL); restarting it"), "{err}");
}

/// Runs `macrpo args` (a training into `out` of `iterations`), kills worker `victim` of its
/// `workers` with SIGKILL after the second iteration, checks that the run still finishes every
/// iteration with exit code 0, and returns its stderr.
fn kill_a_worker_mid_run(args: &[&str], out: &Path, iterations: usize, workers: usize, victim: usize) -> String {
    let mut child = Command::new(env!("CARGO_BIN_EXE_macrpo"))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let pid = child.id();
    let deadline = Instant::now() + Duration::from_secs(120);
    while metric_rows(out) < 2 {
        if child.try_wait().unwrap().is_some() {
            let result = child.wait_with_output().unwrap();
            panic!("training ended before the kill: {}", String::from_utf8_lossy(&result.stderr));
        }
        assert!(Instant::now() < deadline, "training made no progress");
        std::thread::sleep(Duration::from_millis(20));
    }
    let found = children(pid);
    assert_eq!(found.len(), workers, "worker processes: {found:?}");
    let rows_at_kill = metric_rows(out);
    assert!(Command::new("kill").args(["-9", &found[victim].to_string()]).status().unwrap().success());
    let result = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&result.stderr).into_owned();
    assert_eq!(result.status.code(), Some(0), "{err}");
    assert!(rows_at_kill < iterations, "the kill came after the run");
    assert_eq!(metric_rows(out), iterations);
    err
}

/// Adds `line` to the `[env.pettingzoo]` table of the scenario file `sc` (before its kwargs).
fn set_worker_field(sc: &str, line: &str) {
    let text = std::fs::read_to_string(sc).unwrap().replace("workers = 1\n", &format!("workers = 1\n{line}\n"));
    std::fs::write(sc, text).unwrap();
}

#[test]
fn a_hung_worker_is_killed_after_its_reply_timeout_restarted_and_training_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let flag = dir.path().join("hung-once");
    let sc = faulty_scenario(dir.path(), &format!("hang_at = 30\nhang_flag = \"{}\"", flag.display()), 4);
    set_worker_field(&sc, "reply_timeout_s = 1.0");
    let out = dir.path().join("run");
    let started = Instant::now();
    let (code, _, err) = run(&["train", &sc, "--out", out.to_str().unwrap()], &[]);
    assert_eq!(code, 0, "{err}");
    assert!(flag.exists(), "the env never hung");
    assert!(
        err.contains("env worker 0 did not answer within 1 s (a hung simulator?) and was killed; restarting it"),
        "{err}"
    );
    assert_eq!(metric_rows(&out), 4);
    assert!(started.elapsed() < Duration::from_secs(600), "the hang was waited out");
}

#[test]
fn an_env_that_hangs_while_it_is_made_is_killed_after_its_create_timeout() {
    let dir = tempfile::tempdir().unwrap();
    let sc = faulty_scenario(dir.path(), "create_sleep_s = 3600.0", 2);
    // The step limit stays at its default: making the env has its own limit.
    set_worker_field(&sc, "create_timeout_s = 1.0");
    let out = dir.path().join("run");
    let started = Instant::now();
    let (code, _, err) = run(&["train", &sc, "--out", out.to_str().unwrap()], &[]);
    assert_eq!(code, 1, "{err}");
    assert!(
        err.contains("did not make its env within 1 s (env.pettingzoo.create_timeout_s; a hung simulator?) and was killed while creating the env"),
        "{err}"
    );
    assert!(started.elapsed() < Duration::from_secs(600), "the hang was waited out");
}

/// The sum of a metrics.csv column over its rows.
fn column_sum(run: &Path, column: &str) -> f64 {
    let mut r = csv::Reader::from_path(run.join("metrics.csv")).unwrap();
    let k = r.headers().unwrap().iter().position(|h| h == column).unwrap();
    r.records().map(|rec| rec.unwrap()[k].parse::<f64>().unwrap()).sum()
}

/// An env whose settings leave an agent nothing to observe (or an action box without finite
/// bounds) is refused by `scenario check` and by `train` before any network is built, naming the
/// agent and the space; the directory `train` made is taken by a corrected run.
#[test]
fn a_space_nothing_can_be_learned_from_is_refused_before_training() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    for (kwargs, words) in [
        ("obs_width = 0", "agent agent_0: its observation space has no numbers (width 0)"),
        ("action_high = \"inf\"", "agent agent_0: its action space has an infinite bound in dimension 0"),
    ] {
        let sc = faulty_scenario(dir.path(), kwargs, 1);
        let (code, _, err) = run(&["scenario", "check", &sc], &[]);
        assert_eq!(code, 1, "{err}");
        assert!(err.contains(words) && !err.contains("panicked"), "{err}");
        let (code, _, err) = run(&["train", &sc, "--out", out.to_str().unwrap()], &[]);
        assert_eq!(code, 1, "{err}");
        assert!(err.contains(words) && !err.contains("panicked"), "{err}");
    }
    let (code, _, err) = run(&["train", "--resume", out.to_str().unwrap()], &[]);
    assert_eq!(code, 1);
    assert!(err.contains("--out") && err.contains("(it holds nothing of a run to lose)"), "{err}");
    let sc = faulty_scenario(dir.path(), "obs_width = 2", 1);
    let (code, _, err) = run(&["train", &sc, "--out", out.to_str().unwrap()], &[]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(metric_rows(&out), 1);
}

#[test]
fn a_nan_reward_from_a_python_env_discards_its_episode_or_stops_the_run() {
    let dir = tempfile::tempdir().unwrap();
    let sc = faulty_scenario(dir.path(), "nan_at = 15", 3);
    let out = dir.path().join("discard");
    let (code, _, err) = run(&["train", &sc, "--out", out.to_str().unwrap()], &[]);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("agent agent_0: reward is NaN at step 15 of its episode; the episode is discarded"), "{err}");
    assert_eq!(metric_rows(&out), 3);
    assert_eq!(column_sum(&out, "discarded_episodes"), 2.0, "one episode of each training env");
    let out = dir.path().join("stop");
    let (code, _, err) = run(&["train", &sc, "--out", out.to_str().unwrap(), "--set", "run.non_finite=stop"], &[]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("agent agent_0: reward is NaN at step 15 of its episode"), "{err}");
    assert_eq!(metric_rows(&out), 0);
    assert_eq!(checkpoints(&out), ["iter-000000.safetensors"], "the run's start is kept");
}

#[test]
fn a_nan_reward_discards_an_episode_carried_across_iterations() {
    // Episodes of 20 steps in iterations of 15, carried on (`run.carry_episodes`, as the shipped
    // multiwalker scenario trains): the NaN comes at step 18 of each env's first episode, three
    // steps into the second iteration. That episode is discarded, the env starts a new one and
    // the third iteration plays on from it.
    let dir = tempfile::tempdir().unwrap();
    let sc = faulty_scenario(dir.path(), "nan_at = 18", 3);
    let out = dir.path().join("carried");
    let mut args = vec!["train", sc.as_str(), "--out", out.to_str().unwrap()];
    args.extend_from_slice(&CARRIED);
    let (code, _, err) = run(&args, &[]);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("agent agent_0: reward is NaN at step 18 of its episode; the episode is discarded"), "{err}");
    assert!(!err.contains("outlast"), "carried episodes lose nothing to warn of: {err}");
    assert_eq!(metric_rows(&out), 3);
    assert_eq!(column_sum(&out, "discarded_episodes"), 2.0, "one episode of each training env");
}

#[test]
fn a_corrupt_frame_restarts_the_worker_and_training_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let flag = dir.path().join("corrupted-once");
    let sc = faulty_scenario(dir.path(), &format!("corrupt_at = 12\ncorrupt_flag = \"{}\"", flag.display()), 3);
    let out = dir.path().join("run");
    let (code, _, err) = run(&["train", &sc, "--out", out.to_str().unwrap()], &[]);
    assert_eq!(code, 0, "{err}");
    assert!(flag.exists(), "no frame was corrupted");
    assert!(
        err.contains("env worker 0 sent a corrupt frame (bad frame length") && err.contains("restarting it"),
        "{err}"
    );
    assert_eq!(metric_rows(&out), 3);
    assert!(column_sum(&out, "discarded_episodes") >= 1.0);
}

#[test]
fn a_missing_module_venv_or_worker_is_a_one_line_fix() {
    let dir = tempfile::tempdir().unwrap();
    let sc = dir.path().join("missing.toml");
    std::fs::write(&sc, "[env]\nkind = \"pettingzoo\"\n[env.pettingzoo]\nmodule = \"no_such_simulator\"\n").unwrap();
    let sc = sc.to_str().unwrap();
    let one_line = |err: &str| {
        let lines: Vec<&str> =
            err.lines().filter(|l| !l.trim().is_empty() && !l.starts_with("run directory:")).collect();
        assert_eq!(lines.len(), 1, "{err}");
        assert!(!err.contains("panicked") && !err.contains("Traceback"), "{err}");
    };
    let (code, _, err) = run(&["train", sc, "--out", dir.path().join("r").to_str().unwrap()], &[]);
    assert_ne!(code, 0);
    assert!(
        err.contains("Python cannot import `no_such_simulator`") && err.contains("scripts/setup-python.sh"),
        "{err}"
    );
    one_line(&err);
    let (code, _, err) = run(&["scenario", "check", sc], &[("VIRTUAL_ENV", "/nonexistent/venv")]);
    assert_ne!(code, 0);
    assert!(
        err.contains("VIRTUAL_ENV=/nonexistent/venv is not a venv") && err.contains("scripts/setup-python.sh"),
        "{err}"
    );
    one_line(&err);
    let (code, _, err) = run(&["scenario", "check", sc], &[("MACRPO_ENV_WORKER", "/nonexistent/worker")]);
    assert_ne!(code, 0);
    assert!(err.contains("MACRPO_ENV_WORKER=/nonexistent/worker does not exist"), "{err}");
    one_line(&err);
}

#[test]
fn doctor_reports_the_venv_packages_and_what_is_missing() {
    let (code, out, err) = run(&["doctor"], &[]);
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.contains("pettingzoo     1.28.0"), "{out}");
    assert!(out.contains("SUMO_HOME:") && out.contains("ok: everything"), "{out}");
    let (code, out, _) = run(&["doctor"], &[("VIRTUAL_ENV", "/nonexistent/venv")]);
    assert_eq!(code, 1);
    assert!(out.contains("venv:        missing: VIRTUAL_ENV=/nonexistent/venv is not a venv"), "{out}");
    assert!(out.contains("missing: venv"), "{out}");
}

/// The columns of metrics.csv that do not depend on timing.
fn learning_columns(run: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(run.join("metrics.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let keep: Vec<usize> = header.iter().enumerate().filter(|(_, h)| !h.ends_with("_s")).map(|(i, _)| i).collect();
    lines
        .map(|l| {
            let cells: Vec<&str> = l.split(',').collect();
            keep.iter().map(|&i| cells[i]).collect::<Vec<_>>().join(",")
        })
        .collect()
}

#[test]
fn the_same_seed_gives_the_same_multiwalker_run_through_two_workers() {
    let dir = tempfile::tempdir().unwrap();
    let sc = repo().join("scenarios/multiwalker.toml");
    let mut runs = Vec::new();
    for name in ["a", "b"] {
        let out = dir.path().join(name);
        let args = [
            "train",
            sc.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--set",
            "run.iterations=1",
            "--set",
            "run.envs=4",
            "--set",
            "run.steps_per_iteration=80",
            "--set",
            "run.eval_episodes=4",
            "--set",
            "env.pettingzoo.workers=2",
        ];
        let (code, _, err) = run(&args, &[]);
        assert_eq!(code, 0, "{err}");
        runs.push(learning_columns(&out));
    }
    assert_eq!(runs[0].len(), 1);
    assert_eq!(runs[0], runs[1]);
}

/// A SUMO simulation whose worker is killed mid-run: restarted, its episode discarded, and the
/// run finishes.
#[test]
fn a_sumo_worker_killed_mid_run_is_restarted_and_training_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let scenario = repo().join("scenarios/sumo-grid2x2.toml");
    let iterations = 8;
    let args = [
        "train",
        scenario.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--set",
        "env.sumo.simulation.warmup=0",
        "--set",
        "env.sumo.simulation.horizon=200",
        "--set",
        "run.envs=2",
        "--set",
        "run.steps_per_iteration=40",
        "--set",
        "run.eval_episodes=0",
        "--set",
        "run.iterations=8",
    ];
    // One worker per simulation (the two training envs' and the evaluation env's), started at
    // once: which of them has the second pid is not fixed.
    let err = kill_a_worker_mid_run(&args, &out, iterations, 3, 1);
    let restarted =
        (0..3).filter(|w| err.contains(&format!("env worker {w} killed by signal 9 (SIGKILL); restarting it")));
    assert_eq!(restarted.count(), 1, "{err}");
}

/// `macrpo bench --bridge` on each kind with env workers: the env timed inside its worker and
/// through the protocol, a start and a reset, 1 and 2 envs together (rates are not checked:
/// only that every part runs and reports); a native kind is refused.
#[test]
fn bench_bridge_runs_for_every_kind_with_env_workers() {
    for (scenario, steps) in [
        ("scenarios/speaker-listener.toml", "200"),
        ("scenarios/sumo-intersection.toml", "20"),
        ("scenarios/highway-intersection.toml", "4"),
    ] {
        let file = repo().join(scenario);
        let (code, out, err) =
            run(&["bench", file.to_str().unwrap(), "--bridge", "--steps", steps, "--rounds", "1"], &[]);
        assert_eq!(code, 0, "{scenario}: {err}");
        for part in ["inside the worker", "through the protocol", "a reset", "2 envs stepped together"] {
            assert!(out.contains(part), "{scenario}: no `{part}` in\n{out}");
        }
    }
    let (code, _, err) =
        run(&["bench", repo().join("scenarios/navigation-quick.toml").to_str().unwrap(), "--bridge"], &[]);
    assert_ne!(code, 0);
    assert!(err.contains("runs its envs inside the trainer"), "{err}");
}
