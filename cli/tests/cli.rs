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
    let (code, _, err) = macrpo(&["train", "--resume", run_s, "--set", "run.iterations=2"]);
    assert_eq!(code, 0, "{err}");
    assert!(run.join("checkpoints/iter-000002.safetensors").exists());
    let (code, _, err) = macrpo(&["train", "--resume", run_s, "--set", "algorithm.beta=0"]);
    assert_eq!(code, 1);
    assert!(err.contains("only run.* fields"), "{err}");
    let (code, _, err) = macrpo(&["eval", dir.path().join("nothing").to_str().unwrap()]);
    assert_eq!(code, 1);
    assert!(err.contains("nothing"), "{err}");
}
