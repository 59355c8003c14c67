//! The `macrpo` binary end to end: exit codes and messages a user sees.
#![allow(clippy::unwrap_used, clippy::expect_used)] // helpers of a test crate panic on failure by design

use std::process::Command;

fn macrpo(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_macrpo")).args(args).output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn scenario(name: &str) -> String {
    format!("{}/../scenarios/{name}", env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn scenario_check_accepts_good_files_and_rejects_bad_ones() {
    let (code, out, _) = macrpo(&["scenario", "check", &scenario("navigation.toml")]);
    assert_eq!(code, 0);
    assert!(out.contains("variant lstm-icf"), "{out}");
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "[env]\nkind = \"navigation\"\n[algorithm]\nclip = -0.2\n").unwrap();
    let (code, _, err) = macrpo(&["scenario", "check", bad.to_str().unwrap()]);
    assert_eq!(code, 1);
    assert!(err.contains("bad.toml:4:1: `algorithm.clip`: must be a positive number"), "{err}");
    let (code, _, err) = macrpo(&["scenario", "check", &scenario("navigation.toml"), "--set", "run.envs=zero"]);
    assert_eq!(code, 1);
    assert!(err.contains("--set run.envs=zero: `run.envs`: invalid type"), "{err}");
}

#[test]
fn train_then_eval_then_resume() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let run_s = run.to_str().unwrap();
    let small = [
        "--set",
        "run.envs=2",
        "--set",
        "run.steps_per_iteration=30",
        "--set",
        "run.eval_episodes=4",
        "--set",
        "algorithm.actor_hidden=8",
        "--set",
        "algorithm.critic_hidden=8",
        "--set",
        "algorithm.batch_windows=16",
        "--set",
        "algorithm.epochs=1",
    ];
    let sc = scenario("navigation-quick.toml");
    let mut args = vec!["train", &sc, "--out", run_s, "--set", "run.iterations=1"];
    args.extend_from_slice(&small);
    let (code, out, err) = macrpo(&args);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("final eval over 4 episodes"), "{out}");
    let (code, out, err) = macrpo(&["eval", run_s, "--episodes", "5", "--random-baseline"]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("episodes 5 mean") && out.contains("random policy: episodes 5"), "{out}");
    // The untrained policy is the networks the run started from: the same numbers from the
    // run's checkpoint as from its scenario file, other numbers than the trained ones and than
    // another seed's untrained networks.
    let score_row =
        |out: &str| out.lines().find(|l| l.starts_with("score")).unwrap_or_else(|| panic!("{out}")).to_string();
    let (code, from_run, err) = macrpo(&["eval", run_s, "--episodes", "5", "--untrained"]);
    assert_eq!(code, 0, "{err}");
    let row: Vec<String> =
        score_row(&from_run).split("  ").filter(|c| !c.trim().is_empty()).map(|c| c.trim().to_string()).collect();
    assert!(from_run.contains("untrained") && row.len() == 3, "{from_run}");
    assert_ne!(row[1], row[2], "trained and untrained play alike:\n{from_run}");
    let mut args = vec!["eval", &sc, "--episodes", "5", "--untrained"];
    let sets: Vec<String> = small.chunks(2).map(|p| p[1].to_string()).collect();
    for set in &sets {
        args.extend_from_slice(&["--set", set]);
    }
    let (code, from_file, err) = macrpo(&args);
    assert_eq!(code, 0, "{err}");
    assert!(score_row(&from_file).ends_with(&row[2]), "{from_file}\nagainst\n{from_run}");
    args.extend_from_slice(&["--set", "run.seed=2"]);
    let (code, other_seed, err) = macrpo(&args);
    assert_eq!(code, 0, "{err}");
    assert!(!score_row(&other_seed).ends_with(&row[2]), "{other_seed}");
    // The navigation env's own planner (`--baseline planner`) on the same episodes, its
    // metrics beside the policy's and the random policy's; a planner of -96 or so against
    // random's -164 (README, "Results"), so far above random even over 5 episodes.
    let (code, out, err) = macrpo(&["eval", run_s, "--episodes", "5", "--random-baseline", "--baseline", "planner"]);
    assert_eq!(code, 0, "{err}");
    let means: Vec<f64> = score_row(&out)
        .split("  ")
        .filter(|c| !c.trim().is_empty())
        .skip(1)
        .map(|c| c.split_whitespace().next().unwrap().parse().unwrap())
        .collect();
    assert!(out.lines().any(|l| l.contains("random") && l.trim_end().ends_with("planner")), "{out}");
    assert_eq!(means.len(), 3, "{out}");
    assert!(means[2] > means[1] + 30.0, "planner {} against random {}:\n{out}", means[2], means[1]);
    assert!(out.lines().any(|l| l.starts_with("contacts")), "{out}");
    let (code, _, err) = macrpo(&["train", "--resume", run_s, "--set", "run.iterations=2"]);
    assert_eq!(code, 0, "{err}");
    assert!(run.join("checkpoints/iter-000002.safetensors").exists());
    // Fields that would change the run's outcome are refused on resume, each with its reason,
    // and the resolved scenario is left as it was.
    let before = std::fs::read_to_string(run.join("scenario.toml")).unwrap();
    for (set, why) in [
        ("algorithm.beta=0", "changes what is learned"),
        ("env.navigation.max_steps=10", "changes what is learned"),
        ("run.seed=7", "the seed fixes the evaluation episodes"),
        ("run.envs=3", "changes what every later iteration collects"),
        ("run.steps_per_iteration=10", "changes what every later iteration collects"),
        ("run.tensor_threads=1", "splits its sums by thread"),
        ("output.name=x", "move the directory instead"),
        ("run.bogus=1", "only run.iterations, run.eval_episodes"),
    ] {
        let (code, _, err) = macrpo(&["train", "--resume", run_s, "--set", set, "--set", "run.iterations=3"]);
        assert_eq!(code, 1, "{set}: {err}");
        let key = set.split('=').next().unwrap();
        assert!(err.contains(&format!("{key} cannot change when a run resumes")) && err.contains(why), "{set}: {err}");
    }
    assert_eq!(std::fs::read_to_string(run.join("scenario.toml")).unwrap(), before);
    assert!(!run.join("checkpoints/iter-000003.safetensors").exists());
    // A run directory whose checkpoints are gone does not start again from iteration 0.
    for entry in std::fs::read_dir(run.join("checkpoints")).unwrap() {
        std::fs::remove_file(entry.unwrap().path()).unwrap();
    }
    let (code, _, err) = macrpo(&["train", "--resume", run_s]);
    assert_eq!(code, 1);
    assert!(
        err.contains("cannot resume") && err.contains("no checkpoint") && err.contains("2 rows of metrics"),
        "{err}"
    );
    let (code, _, err) = macrpo(&["eval", dir.path().join("nothing").to_str().unwrap()]);
    assert_eq!(code, 1);
    assert!(err.contains("nothing"), "{err}");
}

/// A tiny trained run made by the binary.
fn tiny_run(dir: &std::path::Path) -> String {
    let run = dir.join("run");
    let run_s = run.to_str().unwrap().to_string();
    let sc = scenario("navigation-quick.toml");
    let args = [
        "train",
        &sc,
        "--out",
        &run_s,
        "--set",
        "run.iterations=1",
        "--set",
        "run.envs=2",
        "--set",
        "run.steps_per_iteration=30",
        "--set",
        "run.eval_episodes=2",
        "--set",
        "algorithm.actor_hidden=8",
        "--set",
        "algorithm.critic_hidden=8",
        "--set",
        "algorithm.batch_windows=16",
        "--set",
        "algorithm.epochs=1",
    ];
    let (code, _, err) = macrpo(&args);
    assert_eq!(code, 0, "{err}");
    run_s
}

#[test]
fn eval_and_record_work_from_a_checkpoint_file_alone() {
    let dir = tempfile::tempdir().unwrap();
    let run = tiny_run(dir.path());
    let (code, logged, err) = macrpo(&["eval", &run, "--episodes", "6"]);
    assert_eq!(code, 0, "{err}");
    // Only the checkpoint file, moved away from its deleted run directory.
    let alone = dir.path().join("elsewhere/policy.safetensors");
    std::fs::create_dir_all(alone.parent().unwrap()).unwrap();
    std::fs::copy(std::path::Path::new(&run).join("checkpoints/iter-000001.safetensors"), &alone).unwrap();
    std::fs::remove_dir_all(&run).unwrap();
    let alone_s = alone.to_str().unwrap();
    let (code, out, err) = macrpo(&["eval", alone_s, "--episodes", "6"]);
    assert_eq!(code, 0, "{err}");
    let scores = |s: &str| s.split_once("episodes 6").map(|(_, r)| r.to_string()).unwrap_or_default();
    assert_eq!(scores(&out), scores(&logged), "the same scores as from the run directory");
    let mcap = dir.path().join("alone.mcap");
    let (code, out, err) = macrpo(&["record", alone_s, "--episodes", "1", "--out", mcap.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("recorded 1 episodes"), "{out}");
    assert!(!readable_messages(&mcap).is_empty());
}

/// Overrides that make a navigation-quick run take a fraction of a second.
const TINY: [&str; 7] = [
    "run.envs=2",
    "run.steps_per_iteration=30",
    "run.eval_episodes=4",
    "algorithm.actor_hidden=8",
    "algorithm.critic_hidden=8",
    "algorithm.batch_windows=16",
    "algorithm.epochs=1",
];

/// The iteration of the highest evaluation mean in a run's metrics.csv (the first of equal ones).
fn best_iteration(run: &std::path::Path) -> usize {
    let text = std::fs::read_to_string(run.join("metrics.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let at = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (it, mean) = (at("iteration"), at("eval_mean"));
    let mut best = (f64::NEG_INFINITY, 0);
    for l in lines {
        let f: Vec<&str> = l.split(',').collect();
        let m: f64 = f[mean].parse().unwrap();
        if m > best.0 {
            best = (m, f[it].parse().unwrap());
        }
    }
    best.1
}

#[test]
fn the_best_evaluation_keeps_its_checkpoint_beside_the_newest() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let run_s = run.to_str().unwrap();
    let sc = scenario("navigation-quick.toml");
    let mut args =
        vec!["train", &sc, "--out", run_s, "--set", "run.iterations=5", "--set", "output.keep_checkpoints=1"];
    for set in TINY {
        args.extend(["--set", set]);
    }
    let (code, _, err) = macrpo(&args);
    assert_eq!(code, 0, "{err}");
    let best = run.join("checkpoints/best.safetensors");
    let stored = |p: &std::path::Path| macrpo_core::checkpoint::load(p).unwrap().meta.iteration;
    assert_eq!(stored(&best), best_iteration(&run));
    let mut names: Vec<String> = std::fs::read_dir(run.join("checkpoints"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, ["best.safetensors", "iter-000005.safetensors"], "pruning keeps the best one");
    let (code, out, err) = macrpo(&["eval", best.to_str().unwrap(), "--episodes", "4"]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("episodes 4 mean"), "{out}");
    // Resumed, it goes on comparing with the evaluations before the resume.
    let (code, _, err) = macrpo(&["train", "--resume", run_s, "--set", "run.iterations=9"]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(stored(&best), best_iteration(&run));
    // `macrpo summary` names the same best iteration as `checkpoints/best` holds.
    let (code, out, err) = macrpo(&["summary", run_s, "--markdown"]);
    assert_eq!(code, 0, "{err}");
    let cells: Vec<&str> = out.trim().trim_matches('|').split('|').map(str::trim).collect();
    assert_eq!(cells.len(), 6, "{out}");
    assert_eq!(cells[0], "9", "{out}");
    assert!(cells[3].ends_with(&format!("(iteration {})", stored(&best))), "{out}");
}

#[test]
fn bench_from_a_run_times_its_trained_weights() {
    let dir = tempfile::tempdir().unwrap();
    let run = tiny_run(dir.path());
    let (code, out, err) = macrpo(&["bench", "--from", &run, "--subnormals"]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("trained weights of") && out.contains("iter-000001.safetensors (iteration 1)"), "{out}");
    // The checkpoint's own sizes (hidden 8, batch 16), not the shipped scenario's.
    assert!(out.contains("PPO minibatch update (16 windows x") && out.contains("actor 8 / critic 8 hidden"), "{out}");
    assert!(out.contains("subnormal census"), "{out}");
    let (code, _, err) = macrpo(&["bench", &scenario("navigation.toml"), "--from", &run]);
    assert_eq!(code, 1);
    assert!(err.contains("not both"), "{err}");
    for (args, why) in [
        (vec!["bench", "--torch-cases", "--subnormals"], "--torch-cases does not go with --subnormals"),
        (vec!["bench", "--bridge", "--from", &run], "--bridge does not go with --from"),
    ] {
        let (code, _, err) = macrpo(&args);
        assert_eq!(code, 1, "{args:?}");
        assert!(err.contains(why), "{err}");
    }
    let (code, _, err) = macrpo(&["bench", "--torch-cases", "--from", &run, "--threads", "1"]);
    assert_eq!(code, 1);
    assert!(err.contains("no reference case has this checkpoint's network shapes"), "{err}");
}

/// Messages readable from the start of an MCAP file, up to the first error (a file cut short
/// ends with one).
fn readable_messages(path: &std::path::Path) -> Vec<(String, u64)> {
    let bytes = std::fs::read(path).unwrap();
    let mut out = Vec::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        match m {
            Ok(m) => out.push((m.channel.topic.clone(), m.log_time)),
            Err(_) => break,
        }
    }
    out
}

#[test]
fn record_writes_an_mcap_and_a_recording_cut_by_sigkill_stays_readable() {
    let dir = tempfile::tempdir().unwrap();
    let run = tiny_run(dir.path());
    let done = dir.path().join("done.mcap");
    let (code, out, err) = macrpo(&["record", &run, "--episodes", "2", "--out", done.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("recorded 2 episodes (50 steps)"), "{out}");
    let all = readable_messages(&done);
    assert_eq!(all.iter().filter(|(t, _)| t == "/scene").count(), 2 * 26);

    // A long recording killed with SIGKILL once a few episodes are on disk.
    let cut = dir.path().join("cut.mcap");
    let log = dir.path().join("cut.log");
    let mut child = Command::new(env!("CARGO_BIN_EXE_macrpo"))
        .args(["record", &run, "--episodes", "1000000", "--out", cut.to_str().unwrap()])
        .stdout(std::process::Stdio::null())
        .stderr(std::fs::File::create(&log).unwrap())
        .spawn()
        .unwrap();
    let t0 = std::time::Instant::now();
    while std::fs::metadata(&cut).map(|m| m.len()).unwrap_or(0) < 64 * 1024 {
        assert!(t0.elapsed().as_secs() < 120, "the recording did not grow");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.kill().unwrap(); // SIGKILL on Unix
    child.wait().unwrap();
    // A million episodes of ~18 kB: said after the first one.
    let said = std::fs::read_to_string(&log).unwrap();
    assert!(said.contains("warning: 1000000 episodes will take about") && said.contains(" GB in "), "{said}");
    let msgs = readable_messages(&cut);
    let scenes: Vec<u64> = msgs.iter().filter(|(t, _)| t == "/scene").map(|(_, t)| *t).collect();
    // Every chunk closed before the kill is readable: at least the first episodes, whole.
    assert!(scenes.len() >= 26, "only {} scene messages readable", scenes.len());
    assert!(scenes.windows(2).all(|w| w[0] < w[1]));
    assert_eq!(msgs.iter().filter(|(t, _)| t == "/agents/agent_0").count() % 25, 0);
    // An indexed reader finds nothing in it; `macrpo recover` writes the same messages into a
    // file with a summary and an index.
    assert!(!matches!(mcap::Summary::read(&std::fs::read(&cut).unwrap()), Ok(Some(_))));
    let (code, out, err) = macrpo(&["recover", cut.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    let recovered = dir.path().join("cut.recovered.mcap");
    assert!(out.contains(&format!("recovered {} messages on", msgs.len())), "{out}");
    let summary = mcap::Summary::read(&std::fs::read(&recovered).unwrap()).unwrap().expect("a summary");
    assert_eq!(summary.stats.expect("statistics").message_count, msgs.len() as u64);
    assert_eq!(readable_messages(&recovered), msgs);
    let (code, _, err) = macrpo(&["recover", recovered.to_str().unwrap()]);
    assert_eq!(code, 1);
    assert!(err.contains("is complete (it has its summary and index): nothing to recover"), "{err}");

    // Ctrl-C (SIGINT) finishes the file: exit 130, summary and footer written.
    let stopped = dir.path().join("stopped.mcap");
    let mut child = Command::new(env!("CARGO_BIN_EXE_macrpo"))
        .args(["record", &run, "--episodes", "1000000", "--out", stopped.to_str().unwrap()])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let t0 = std::time::Instant::now();
    while std::fs::metadata(&stopped).map(|m| m.len()).unwrap_or(0) < 64 * 1024 {
        assert!(t0.elapsed().as_secs() < 120, "the recording did not grow");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let sent = Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap();
    assert!(sent.success());
    assert_eq!(child.wait().unwrap().code(), Some(130));
    let bytes = std::fs::read(&stopped).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a finished file has a summary");
    let stats = summary.stats.expect("statistics record");
    assert!(stats.message_count > 0);
    assert_eq!(readable_messages(&stopped).len() as u64, stats.message_count);

    // Unknown outputs and bad targets are clear errors.
    let (code, _, err) = macrpo(&["record", dir.path().to_str().unwrap(), "--out", cut.to_str().unwrap()]);
    assert_eq!(code, 1);
    assert!(err.contains("not a run directory"), "{err}");
}

#[test]
fn ablate_runs_the_grid_resumes_it_and_writes_results() {
    let dir = tempfile::tempdir().unwrap();
    let grid = dir.path().join("grid");
    let grid_s = grid.to_str().unwrap();
    let sc = scenario("navigation-quick.toml");
    let args = |iterations: &str| -> Vec<String> {
        let mut a: Vec<String> = ["ablate", &sc, "--variants", "ff-nic,lstm-icf", "--betas", "0,1", "--seeds", "2"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        a.extend(["--out".into(), grid_s.into(), "--set".into(), format!("run.iterations={iterations}")]);
        for set in TINY {
            a.extend(["--set".into(), set.into()]);
        }
        a
    };
    let run = |a: Vec<String>| macrpo(&a.iter().map(String::as_str).collect::<Vec<_>>());
    let (code, _, err) = run(args("2"));
    assert_eq!(code, 0, "{err}");
    // ff-nic ignores beta: 2 seeds; lstm-icf: 2 betas x 2 seeds.
    let runs = [
        "ff-nic-beta0-seed1",
        "ff-nic-beta0-seed2",
        "lstm-icf-beta0-seed1",
        "lstm-icf-beta0-seed2",
        "lstm-icf-beta1-seed1",
        "lstm-icf-beta1-seed2",
    ];
    let rows = |name: &str| std::fs::read_to_string(grid.join(name).join("metrics.csv")).unwrap();
    for r in runs {
        assert_eq!(rows(r).lines().count(), 3, "{r}: header and 2 iterations");
    }
    assert!(!grid.join("ff-nic-beta1-seed1").exists());
    let csv = std::fs::read_to_string(grid.join("results.csv")).unwrap();
    assert_eq!(csv.lines().count(), 4, "{csv}");
    assert!(csv.lines().any(|l| l.starts_with("lstm-icf,0,2,2,2,")), "{csv}");
    let md = std::fs::read_to_string(grid.join("results.md")).unwrap();
    assert!(md.contains("| lstm-icf | 1 | 2 (2) | 2 |") && md.contains("--seeds 2"), "{md}");
    assert!(md.contains("--set 'run.iterations=2'"), "{md}");
    assert!(grid.join("curves.png").metadata().unwrap().len() > 0);
    // A longer budget resumes every run where it stopped; a run that is gone starts again.
    let before = rows("ff-nic-beta0-seed1");
    let gone = rows("lstm-icf-beta1-seed2");
    std::fs::remove_dir_all(grid.join("lstm-icf-beta1-seed2")).unwrap();
    let (code, _, err) = run(args("3"));
    assert_eq!(code, 0, "{err}");
    assert!(
        err.contains("ff-nic-beta0-seed1 resumes at iteration 2") && err.contains("lstm-icf-beta1-seed2 starts"),
        "{err}"
    );
    assert!(rows("ff-nic-beta0-seed1").starts_with(&before), "resumed, not restarted");
    assert_eq!(rows("ff-nic-beta0-seed1").lines().count(), 4);
    let again = rows("lstm-icf-beta1-seed2");
    assert_eq!(again.lines().count(), 4);
    assert!(again.starts_with(gone.lines().next().unwrap()));
    // Nothing left to run: the results are written again, nothing restarts.
    let (code, _, err) = run(args("3"));
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("6 already finished") && !err.contains("starts"), "{err}");
    // A started run is not resumed under other settings, and ablate's own keys are its own.
    let mut other = args("4");
    other.extend(["--set".into(), "algorithm.entropy_coef=0.5".into()]);
    let (code, _, err) = run(other);
    assert_eq!(code, 1);
    assert!(err.contains("was started with other settings") && err.contains("algorithm.entropy_coef=0.5"), "{err}");
    let mut own = args("4");
    own.extend(["--set".into(), "algorithm.beta=0.5".into()]);
    let (code, _, err) = run(own);
    assert_eq!(code, 1);
    assert!(err.contains("ablate sets algorithm.beta itself"), "{err}");
    assert_eq!(rows("ff-nic-beta0-seed1").lines().count(), 4, "nothing ran");
}

/// The mean score on the line `macrpo eval` prints for the policy: `... mean X std ...`.
fn eval_mean(out: &str) -> f64 {
    let line = out.lines().find(|l| l.contains("(iteration")).unwrap_or_else(|| panic!("{out}"));
    line.split_once(" mean ").and_then(|(_, r)| r.split_whitespace().next()).unwrap().parse().unwrap()
}

#[test]
fn eval_action_expected_is_what_training_evaluated_and_eval_plays_it_by_default() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let run_s = run.to_str().unwrap();
    let sc = scenario("unprotected-left.toml");
    let args = [
        "train",
        &sc,
        "--out",
        run_s,
        "--set",
        "run.iterations=1",
        "--set",
        "run.envs=2",
        "--set",
        "run.steps_per_iteration=40",
        "--set",
        "run.eval_episodes=2",
        "--set",
        "run.eval_action=\"expected\"",
        "--set",
        "algorithm.actor_hidden=8",
        "--set",
        "algorithm.critic_hidden=8",
        "--set",
        "algorithm.batch_windows=8",
        "--set",
        "algorithm.epochs=1",
        "--set",
        "algorithm.initial_log_std=1.0",
    ];
    let (code, out, err) = macrpo(&args);
    assert_eq!(code, 0, "{err}");
    let logged: f64 = out
        .split_once("final eval over 2 episodes: mean ")
        .and_then(|(_, r)| r.split_whitespace().next())
        .unwrap_or_else(|| panic!("{out}"))
        .parse()
        .unwrap();
    let play = |extra: &[&str]| {
        let mut a = vec!["eval", run_s, "--episodes", "2"];
        a.extend_from_slice(extra);
        let (code, out, err) = macrpo(&a);
        assert_eq!(code, 0, "{err}");
        eval_mean(&out)
    };
    let by_default = play(&[]);
    assert!((by_default - logged).abs() < 0.006, "eval {by_default} against the run's own {logged}");
    assert_eq!(play(&["--action", "expected"]), by_default);
    // The raw mean steers and accelerates harder: a different score on the same episodes.
    assert_ne!(play(&["--action", "mode"]), by_default);
    let (code, _, err) = macrpo(&["eval", run_s, "--stochastic", "--action", "mode"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("cannot be used with"), "{err}");
}

/// Navigation's episodes are 25 steps: an iteration of 20 steps (each iteration starts new
/// episodes) never trains on their last 5, and `train` says so once; 30 steps say nothing.
#[test]
fn train_warns_once_when_episodes_outlast_the_iteration() {
    let dir = tempfile::tempdir().unwrap();
    let sc = scenario("navigation-quick.toml");
    // Episodes carried across iterations (`run.carry_episodes`) lose nothing: no warning.
    for (steps, carry, warned) in [
        ("run.steps_per_iteration=20", "run.carry_episodes=false", true),
        ("run.steps_per_iteration=30", "run.carry_episodes=false", false),
        ("run.steps_per_iteration=20", "run.carry_episodes=true", false),
    ] {
        let out = dir.path().join(format!("{steps}-{carry}"));
        let mut args = vec!["train", &sc, "--out", out.to_str().unwrap(), "--set", "run.iterations=2"];
        for set in TINY {
            args.extend(["--set", set]);
        }
        args.extend(["--set", steps, "--set", carry]);
        let (code, _, err) = macrpo(&args);
        assert_eq!(code, 0, "{err}");
        let said = err.matches("outlasted the whole iteration (20 steps)").count();
        assert_eq!(said, usize::from(warned), "{steps} {carry}: {err}");
        if warned {
            assert!(err.contains("iteration 1: in 2 of 2 envs"), "{err}");
            assert!(err.contains("set run.steps_per_iteration above the episode length"), "{err}");
            assert!(err.contains("or run.carry_episodes = true"), "{err}");
        }
        // A resume says that the episodes under way start anew, only when they are carried.
        let (code, _, err) = macrpo(&["train", "--resume", out.to_str().unwrap(), "--set", "run.iterations=3"]);
        assert_eq!(code, 0, "{err}");
        assert_eq!(err.contains("the training envs start new episodes"), carry.ends_with("true"), "{carry}: {err}");
    }
}

#[test]
fn a_reader_that_stops_early_ends_the_command_quietly() {
    // `macrpo scenario schema | head -1`: the schema is larger than a pipe's buffer (64 KiB on
    // Linux), so with the reading end closed unread the writer must see EPIPE. Unhandled, that
    // panics in `println!` ("failed printing to stdout: Broken pipe", exit 101).
    let mut child = Command::new(env!("CARGO_BIN_EXE_macrpo"))
        .args(["scenario", "schema"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{err}");
    assert!(err.is_empty(), "nothing to say to the user: {err}");
    // The schema really is larger than the pipe, so the test above cannot pass by the writes fitting.
    let (code, schema, _) = macrpo(&["scenario", "schema"]);
    assert_eq!(code, 0);
    assert!(schema.len() > 64 * 1024, "{} bytes", schema.len());
}

#[test]
fn macrpo_isa_forces_each_instruction_set_the_cpu_runs_and_refuses_others() {
    let isas = |env: &[(&str, &str)], args: &[&str]| {
        let out = Command::new(env!("CARGO_BIN_EXE_macrpo")).envs(env.iter().copied()).args(args).output().unwrap();
        let text = |b: &[u8]| String::from_utf8_lossy(b).into_owned();
        (out.status.code().unwrap_or(-1), text(&out.stdout), text(&out.stderr))
    };
    let (code, listed, err) = isas(&[], &["doctor", "--isas"]);
    assert_eq!(code, 0, "{err}");
    let listed: Vec<&str> = listed.lines().collect();
    assert_eq!(listed.last(), Some(&"portable"), "{listed:?}");
    assert!(listed.iter().all(|i| ["avx512", "avx2", "portable"].contains(i)), "{listed:?}");
    let dir = tempfile::tempdir().unwrap();
    for isa in &listed {
        let (_, report, _) = isas(&[("MACRPO_ISA", isa)], &["doctor"]);
        assert!(report.lines().any(|l| l.starts_with(&format!("kernels:     {isa} ("))), "{isa}: {report}");
        let run = dir.path().join(isa);
        let sc = scenario("navigation-quick.toml");
        let args = ["train", &sc, "--out", run.to_str().unwrap(), "--set", "run.iterations=1", "--set", "run.envs=2"];
        let (code, _, err) =
            isas(&[("MACRPO_ISA", isa)], &[&args[..], &["--set", "run.steps_per_iteration=30"]].concat());
        assert_eq!(code, 0, "MACRPO_ISA={isa}: {err}");
    }
    // A name that is no instruction set, and one this CPU lacks (where it lacks one), stop
    // training before it writes anything, with an error that says what the CPU runs.
    let mut refused = vec![("sse9", "names no instruction set".to_string())];
    for isa in ["avx512", "avx2"].into_iter().filter(|i| !listed.contains(i)) {
        refused.push((isa, format!("MACRPO_ISA={isa}: this CPU lacks")));
    }
    for (isa, want) in refused {
        let run = dir.path().join(format!("refused-{isa}"));
        let sc = scenario("navigation-quick.toml");
        let (code, _, err) = isas(&[("MACRPO_ISA", isa)], &["train", &sc, "--out", run.to_str().unwrap()]);
        assert_eq!(code, 1, "{err}");
        assert!(err.contains(&want) && err.contains(&format!("runs {}", listed.join(", "))), "{err}");
        assert!(!run.exists(), "MACRPO_ISA={isa} wrote {}", run.display());
    }
}

/// A `--baseline` name the env does not have is refused before any episode is played, and a
/// `MACRPO_KEEP_SUBNORMALS` value that is neither on nor off before anything runs.
#[test]
fn a_wrong_baseline_or_subnormals_setting_is_refused_before_anything_is_played() {
    let dir = tempfile::tempdir().unwrap();
    let run = tiny_run(dir.path());
    let (code, out, err) = macrpo(&["eval", &run, "--episodes", "100000", "--baseline", "nonsense"]);
    assert_eq!(code, 1);
    assert!(out.is_empty(), "no episode was played: {out}");
    assert!(err.contains("--baseline nonsense: `nonsense` is not a baseline of env kind `navigation`"), "{err}");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_macrpo"))
        .args(["eval", &run, "--episodes", "1"])
        .env("MACRPO_KEEP_SUBNORMALS", "off")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(out.stdout.is_empty() && err.contains("MACRPO_KEEP_SUBNORMALS=off: takes 1 or true"), "{err}");
    for value in ["false", "0", "true"] {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_macrpo"))
            .args(["eval", &run, "--episodes", "1"])
            .env("MACRPO_KEEP_SUBNORMALS", value)
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(0), "{value}: {}", String::from_utf8_lossy(&out.stderr));
    }
}

#[test]
fn rust_log_that_names_no_level_is_refused() {
    let out =
        Command::new(env!("CARGO_BIN_EXE_macrpo")).env("RUST_LOG", "loud").args(["doctor", "--isas"]).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("RUST_LOG=\"loud\" is no log level"), "{err}");
    assert!(out.stdout.is_empty(), "ran anyway: {}", String::from_utf8_lossy(&out.stdout));
}

#[test]
fn scenario_needs_names_the_env_worker_for_python_hosted_kinds_only() {
    for (file, want) in [
        ("navigation.toml", ""),
        ("unprotected-left.toml", ""),
        ("multiwalker.toml", "env-worker\n"),
        ("sumo-grid2x2.toml", "env-worker\n"),
        ("highway-intersection.toml", "env-worker\n"),
    ] {
        let out =
            Command::new(env!("CARGO_BIN_EXE_macrpo")).args(["scenario", "needs", &scenario(file)]).output().unwrap();
        assert_eq!(out.status.code(), Some(0), "{file}: {}", String::from_utf8_lossy(&out.stderr));
        assert_eq!(String::from_utf8_lossy(&out.stdout), want, "{file}");
    }
    let out = Command::new(env!("CARGO_BIN_EXE_macrpo")).args(["scenario", "needs", "no-such.toml"]).output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no-such.toml"));
}
