//! Env workers on a Ray cluster (`[run.cluster]`): a [`Driver`] per worker pool, the venv's
//! python running `python/macrpo_ray.py`, places one Ray actor per worker and says where each
//! listens; a worker then talks to its actor over TCP with the protocol of the pipes.

use crate::{BridgeError, Result};
use macrpo_env::ClusterConfig;
use std::io::{BufRead, BufReader, Write};
use std::net::TcpStream;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::sync::{Mutex, OnceLock};

const DRIVER_PY: &str = include_str!("../python/macrpo_ray.py");
const WORKER_PY: &str = include_str!("../../python-worker/src/worker.py");
const CONTRACT_PY: &str = include_str!("../../python-worker/src/macrpo_adapter.py");

/// The cluster the pools made from now on run their workers on, and the run directory that
/// `upload` sends; set once by the driver of the run (`macrpo train`).
static CLUSTER: OnceLock<Mutex<Option<(ClusterConfig, PathBuf)>>> = OnceLock::new();

/// Runs the workers of every pool made from now on on `cluster` (None or an empty address:
/// local processes); `run_dir` is the run directory (absolute), uploaded with `upload`.
pub fn set_cluster(cluster: Option<ClusterConfig>, run_dir: &Path) {
    let slot = CLUSTER.get_or_init(|| Mutex::new(None));
    *slot.lock().unwrap_or_else(|e| e.into_inner()) =
        cluster.filter(ClusterConfig::is_remote).map(|c| (c, run_dir.to_path_buf()));
}

/// The cluster of [`set_cluster`] and the run directory, if any.
pub(crate) fn current() -> Option<(ClusterConfig, PathBuf)> {
    CLUSTER.get().and_then(|c| c.lock().unwrap_or_else(|e| e.into_inner()).clone())
}

/// Where one worker's actor listens.
#[derive(Debug, Clone, serde::Deserialize)]
pub(crate) struct Endpoint {
    host: String,
    port: u16,
    secret: String,
    /// The actor's process id on its node.
    pub(crate) pid: u32,
    /// The Ray node it runs on.
    pub(crate) node: String,
}

impl Endpoint {
    /// Connects and presents the secret; the actor's HELLO comes next.
    pub(crate) fn connect(&self) -> Result<TcpStream> {
        let host = if self.host.contains(':') { format!("[{}]", self.host) } else { self.host.clone() };
        let mut stream = TcpStream::connect(format!("{host}:{}", self.port)).map_err(|e| {
            BridgeError::Cluster(format!("cannot connect to the env worker actor at {host}:{}: {e}", self.port))
        })?;
        stream.set_nodelay(true)?;
        stream.write_all(self.secret.as_bytes())?;
        Ok(stream)
    }
}

/// The driver process of one pool and the endpoints of its workers.
pub(crate) struct Driver {
    child: Child,
    stdin: Option<ChildStdin>,
    stdout: BufReader<ChildStdout>,
    endpoints: Vec<Endpoint>,
    /// The temporary directory holding the driver's and the worker's Python sources.
    dir: PathBuf,
    address: String,
}

#[derive(serde::Deserialize)]
struct Reply {
    workers: Option<Vec<Endpoint>>,
    worker: Option<Endpoint>,
    error: Option<String>,
}

impl Driver {
    /// Starts the driver and its `simulations` actors; an unreachable cluster, too few
    /// resources or a start that takes longer than `start_timeout_s` is an error naming the
    /// `run.cluster` field.
    pub(crate) fn start(cluster: &ClusterConfig, run_dir: &Path, venv: &Path, simulations: usize) -> Result<Driver> {
        static NEXT: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
        let n = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let dir = std::env::temp_dir().join(format!("macrpo-ray-{}-{n}", std::process::id()));
        std::fs::create_dir_all(&dir)?;
        for (name, text) in [("macrpo_ray.py", DRIVER_PY), ("worker.py", WORKER_PY), ("macrpo_adapter.py", CONTRACT_PY)]
        {
            std::fs::write(dir.join(name), text)?;
        }
        let python = venv.join("bin").join("python");
        let resources = serde_json::to_string(&cluster.resources).map_err(|e| BridgeError::Protocol(e.to_string()))?;
        let mut command = Command::new(&python);
        command
            .arg(dir.join("macrpo_ray.py"))
            .args(["--address", &cluster.address])
            .args(["--simulations", &simulations.to_string()])
            .args(["--cpus", &cluster.cpus_per_simulation.to_string()])
            .args(["--resources", &resources])
            .arg("--worker")
            .arg(dir.join("worker.py"))
            .arg("--contract")
            .arg(dir.join("macrpo_adapter.py"))
            .arg("--upload")
            .arg(if cluster.upload { run_dir.as_os_str() } else { std::ffi::OsStr::new("") })
            .args(["--start-timeout", &cluster.start_timeout_s.to_string()])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            // Ctrl-C is the trainer's; the driver goes when its stdin closes.
            .process_group(0);
        let mut child =
            command.spawn().map_err(|source| BridgeError::Spawn { program: python.display().to_string(), source })?;
        let (Some(stdin), Some(stdout)) = (child.stdin.take(), child.stdout.take()) else {
            return Err(BridgeError::Protocol("the Ray driver's pipes are missing".into()));
        };
        let mut driver = Driver {
            child,
            stdin: Some(stdin),
            stdout: BufReader::new(stdout),
            endpoints: Vec::new(),
            dir,
            address: cluster.address.clone(),
        };
        let reply = driver.read_reply()?;
        driver.endpoints =
            reply.workers.ok_or_else(|| BridgeError::Protocol("the Ray driver sent no workers".into()))?;
        if driver.endpoints.len() != simulations {
            return Err(BridgeError::Protocol(format!(
                "the Ray driver started {} workers, {simulations} asked",
                driver.endpoints.len()
            )));
        }
        let nodes: std::collections::BTreeSet<&str> = driver.endpoints.iter().map(|e| e.node.as_str()).collect();
        log::info!("{simulations} env workers on {} nodes of the Ray cluster at {}", nodes.len(), driver.address);
        Ok(driver)
    }

    fn read_reply(&mut self) -> Result<Reply> {
        let mut line = String::new();
        let n = self.stdout.read_line(&mut line)?;
        if n == 0 {
            let status = self.child.wait().map(|s| s.to_string()).unwrap_or_default();
            return Err(BridgeError::Cluster(format!(
                "the Ray driver ({}) exited ({status}) before its workers started; is Ray installed in the venv \
                 (scripts/setup-python.sh --ray)? See its message above",
                self.dir.join("macrpo_ray.py").display()
            )));
        }
        let reply: Reply = serde_json::from_str(line.trim())
            .map_err(|e| BridgeError::Protocol(format!("the Ray driver said {line:?}: {e}")))?;
        match reply.error {
            Some(error) => Err(BridgeError::Cluster(error)),
            None => Ok(reply),
        }
    }

    /// The endpoint of worker `index`.
    pub(crate) fn endpoint(&self, index: usize) -> Option<&Endpoint> {
        self.endpoints.get(index)
    }

    /// Ends worker `index`'s actor and starts another in its place (wherever Ray finds room:
    /// a node that left is replaced by another).
    pub(crate) fn replace(&mut self, index: usize) -> Result<Endpoint> {
        let stdin = self.stdin.as_mut().ok_or_else(|| BridgeError::Cluster("the Ray driver is closed".into()))?;
        writeln!(stdin, "{}", serde_json::json!({ "replace": index }))?;
        stdin.flush()?;
        let endpoint =
            self.read_reply()?.worker.ok_or_else(|| BridgeError::Protocol("the Ray driver sent no worker".into()))?;
        self.endpoints[index] = endpoint.clone();
        Ok(endpoint)
    }
}

impl Drop for Driver {
    fn drop(&mut self) {
        // Closing stdin ends the driver, and with it its actors.
        drop(self.stdin.take());
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(10);
        while std::time::Instant::now() < deadline {
            if let Ok(Some(_)) = self.child.try_wait() {
                break;
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}
