//! Env workers as Ray actors (`[run.cluster]`, docs/cluster.md) on a two-node Ray cluster that
//! the test starts on this machine (`scripts/ray_local_cluster.py`: every server on
//! 127.0.0.1, token authentication on) and stops: a PettingZoo and a SUMO scenario train with
//! simulations on both nodes and the same metrics as with local workers; a run whose files
//! are uploaded with the job (`run.cluster.upload`) trains from the nodes' copies; an actor killed
//! mid-run is replaced and the run goes on; an unreachable cluster, too large a request and a
//! kind without env workers are clear errors before iteration 1. Runs the `macrpo` binary of
//! `target/debug` (scripts/test.sh builds it), as a user would.
#![allow(clippy::unwrap_used, clippy::expect_used)] // helpers of a test crate panic on failure by design

mod common;
use std::io::{BufRead, BufReader};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// The two-node cluster, stopped (both nodes) when dropped.
struct LocalCluster {
    child: Child,
    address: String,
    token: String,
}

impl LocalCluster {
    fn start() -> LocalCluster {
        let python = common::repo().join(".venv/bin/python");
        assert!(python.exists(), "{} is missing: run scripts/setup-python.sh --ray", python.display());
        let token: String =
            (0..32).map(|i| format!("{:02x}", (std::process::id() as usize * 31 + i * 7919) % 251)).collect();
        let mut child = Command::new(&python)
            .arg(common::repo().join("scripts/ray_local_cluster.py"))
            .args(["--cpus-per-node", "2"])
            .env("RAY_AUTH_TOKEN", &token)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .process_group(0)
            .spawn()
            .unwrap();
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).unwrap();
        let reply: serde_json::Value = serde_json::from_str(line.trim()).unwrap_or_else(|e| {
            panic!(
                "the local Ray cluster did not start ({e}): {line:?}; is Ray installed (scripts/setup-python.sh --ray)?"
            )
        });
        let address = reply["address"].as_str().unwrap().to_string();
        assert!(address.starts_with("127.0.0.1:"), "the test cluster must listen on 127.0.0.1 only: {address}");
        LocalCluster { child, address, token }
    }
}

impl Drop for LocalCluster {
    fn drop(&mut self) {
        drop(self.child.stdin.take());
        let deadline = Instant::now() + Duration::from_secs(60);
        while Instant::now() < deadline {
            if let Ok(Some(_)) = self.child.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        let _ = Command::new("kill").args(["-KILL", "--", &format!("-{}", self.child.id())]).status();
        let _ = self.child.wait();
    }
}

fn binary() -> PathBuf {
    let bin = common::repo().join("target/debug/macrpo");
    assert!(bin.is_file(), "{} is missing: cargo build --workspace (scripts/test.sh does)", bin.display());
    bin
}

/// `macrpo train SCENARIO --out OUT ARGS...` with the cluster's token.
fn train<A: AsRef<std::ffi::OsStr>>(cluster: &LocalCluster, scenario: &str, out: &Path, args: &[A]) -> Output {
    Command::new(binary())
        .arg("train")
        .arg(common::repo().join("scenarios").join(scenario))
        .arg("--out")
        .arg(out)
        .args(args)
        .env("RAY_AUTH_TOKEN", &cluster.token)
        .env("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
        .env("RUST_LOG", "info")
        .output()
        .unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Trains `scenario` with local workers and on the cluster; both succeed, the cluster's
/// simulations are spread over both nodes, and the metrics are equal.
fn same_on_the_cluster(cluster: &LocalCluster, tmp: &Path, scenario: &str, args: &[String]) {
    let local = tmp.join(format!("{scenario}-local"));
    let remote = tmp.join(format!("{scenario}-ray"));
    let o = train(cluster, scenario, &local, args);
    assert!(o.status.success(), "{scenario} with local workers: {}", stderr(&o));
    let with_cluster = [args, &["--cluster".to_string(), cluster.address.clone()]].concat();
    let o = train(cluster, scenario, &remote, &with_cluster);
    let text = stderr(&o);
    assert!(o.status.success(), "{scenario} on the cluster: {text}");
    assert!(text.contains("env workers on 2 nodes of the Ray cluster"), "{scenario}: not on both nodes: {text}");
    assert_eq!(common::metrics(&local), common::metrics(&remote), "{scenario}: metrics differ");
    let eval = |d: &Path| std::fs::read_to_string(d.join("eval_metrics.csv")).unwrap();
    assert_eq!(eval(&local), eval(&remote), "{scenario}: evaluation metrics differ");
}

/// `--set` arguments of a short run: `iterations` iterations, 2 envs of 60 decisions, 2
/// evaluation episodes.
fn short(iterations: usize) -> Vec<String> {
    [
        format!("run.iterations={iterations}"),
        "run.envs=2".into(),
        "run.eval_episodes=2".into(),
        "run.steps_per_iteration=60".into(),
    ]
    .into_iter()
    .flat_map(|kv| ["--set".to_string(), kv])
    .collect()
}

#[test]
fn env_workers_on_a_two_node_local_ray_cluster() {
    let cluster = LocalCluster::start();
    let tmp = tempfile::tempdir().unwrap();
    let t = tmp.path();

    same_on_the_cluster(
        &cluster,
        t,
        "speaker-listener.toml",
        &[short(2), vec!["--set".into(), "env.pettingzoo.workers=2".into()]].concat(),
    );
    same_on_the_cluster(&cluster, t, "sumo-intersection.toml", &short(2));

    // `upload`: the run directory's copies of the scenario's files (tee's plain-XML network)
    // go with the job, and the workers read them from their node's copy.
    let up = t.join("upload");
    let args = [
        "--set",
        "run.iterations=1",
        "--set",
        "run.envs=1",
        "--set",
        "run.eval_episodes=1",
        "--set",
        "run.steps_per_iteration=30",
        "--cluster",
        &cluster.address,
        "--set",
        "run.cluster.upload=true",
    ];
    let o = train(&cluster, "benchmark/tee.toml", &up, &args);
    assert!(o.status.success(), "tee with upload: {}", stderr(&o));
    assert_eq!(common_rows(&up), 1);

    // An actor killed (SIGKILL) while the run goes on is replaced and the run finishes.
    let out = t.join("killed");
    let mut args = short(4);
    args.extend(["--cluster".to_string(), cluster.address.clone()]);
    let mut command = Command::new(binary());
    command
        .arg("train")
        .arg(common::repo().join("scenarios/sumo-intersection.toml"))
        .arg("--out")
        .arg(&out)
        .args(args)
        .env("RAY_AUTH_TOKEN", &cluster.token)
        .env("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    let run = command.spawn().unwrap();
    let deadline = Instant::now() + Duration::from_secs(240);
    while common_rows(&out) < 1 {
        assert!(Instant::now() < deadline, "the run made no iteration in time");
        std::thread::sleep(Duration::from_millis(100));
    }
    let pids = Command::new("pgrep").args(["-f", "ray::EnvWorker"]).output().unwrap();
    let pid =
        String::from_utf8_lossy(&pids.stdout).lines().next().map(str::to_string).expect("no EnvWorker actor process");
    assert!(Command::new("kill").args(["-KILL", &pid]).status().unwrap().success());
    let o = run.wait_with_output().unwrap();
    let text = stderr(&o);
    assert!(o.status.success(), "the run stopped after its actor was killed: {text}");
    assert!(text.contains("lost its connection") && text.contains("restarting it"), "{text}");
    assert_eq!(common_rows(&out), 4, "{text}");

    // A cluster that does not answer, a request larger than the cluster, a native kind.
    let free = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let nobody = free.local_addr().unwrap().to_string();
    drop(free);
    let o = train(
        &cluster,
        "sumo-intersection.toml",
        &t.join("unreachable"),
        &[short(2), vec!["--cluster".into(), nobody.clone(), "--set".into(), "run.cluster.start_timeout_s=5".into()]]
            .concat(),
    );
    assert!(!o.status.success());
    assert!(stderr(&o).contains("run.cluster.address: cannot join the Ray cluster at"), "{}", stderr(&o));
    let o = train(
        &cluster,
        "sumo-intersection.toml",
        &t.join("large"),
        &[
            short(2),
            vec![
                "--cluster".into(),
                cluster.address.clone(),
                "--set".into(),
                "run.cluster.cpus_per_simulation=64".into(),
            ],
        ]
        .concat(),
    );
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("run.cluster.cpus_per_simulation: 4 simulations x 64 CPU need 256 CPU"),
        "{}",
        stderr(&o)
    );
    let o = train(&cluster, "navigation-quick.toml", &t.join("native"), &["--cluster", &cluster.address]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("runs its envs inside the trainer"), "{}", stderr(&o));
    assert!(!t.join("native").exists(), "a refused run leaves no run directory");
}

/// Rows of a run directory's metrics.csv (0 before it has one).
fn common_rows(dir: &Path) -> usize {
    std::fs::read_to_string(dir.join("metrics.csv")).map_or(0, |t| t.lines().count().saturating_sub(1))
}
