//! The trainer's side of the workers: [`WorkerPool`] starts and restarts worker processes,
//! [`PythonEnv`] is one env hosted by a worker.

use crate::cluster::{self, Driver};
use crate::config::PettingZooConfig;
use crate::locate;
use crate::protocol::{
    self, CREATE, ERROR, HELLO, MAGIC, PROTOCOL_VERSION, RATE, RESET, SCENE, SCENE_REQUEST, SPEC, STEP, TIME_STEPS,
    TRANSITION,
};
use crate::watchdog::Target;
use crate::watchdog::Watchdog;
use crate::{BridgeError, Result};
use macrpo_env::{EnvSpec, MultiAgentEnv, Scene, Transition};
use std::io::{BufReader, BufWriter, Read, Write};
use std::net::TcpStream;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

/// How the trainer reaches a running worker.
enum Link {
    /// A local process, the leader of its own process group.
    Local(Child),
    /// A Ray actor, over TCP (`[run.cluster]`): its process id on its node and the node.
    Remote { stream: Arc<TcpStream>, pid: u32, node: String },
}

/// A running worker: its link and the two directions of the protocol.
struct Process {
    link: Link,
    stdin: BufWriter<Box<dyn Write + Send>>,
    stdout: BufReader<Box<dyn Read + Send>>,
}

impl Process {
    /// The worker's process id (on its node, for an actor).
    fn pid(&self) -> u32 {
        match &self.link {
            Link::Local(child) => child.id(),
            Link::Remote { pid, .. } => *pid,
        }
    }

    /// What the watchdog ends when a reply is overdue.
    fn target(&self) -> Target {
        match &self.link {
            Link::Local(child) => Target::Group(child.id()),
            Link::Remote { stream, .. } => Target::Stream(Arc::clone(stream)),
        }
    }

    /// Ends the worker now: kills the process, or drops the connection (the actor then exits,
    /// and the driver replaces it at the restart).
    fn kill(&mut self) {
        match &mut self.link {
            Link::Local(child) => {
                let _ = child.kill();
                let _ = child.wait();
            }
            Link::Remote { stream, .. } => {
                let _ = stream.shutdown(std::net::Shutdown::Both);
            }
        }
    }
}

/// The Ray side of a pool whose workers are actors: the cluster, the pool's size and the
/// driver, started with the first worker.
struct Remote {
    cluster: macrpo_env::ClusterConfig,
    /// The run directory (`upload` sends its copies of the scenario's files).
    run_dir: PathBuf,
    workers: usize,
    venv: PathBuf,
    /// The driver once started; the reason when it could not start (every worker then fails
    /// at once with it, rather than trying again).
    driver: Mutex<std::result::Result<Option<Driver>, String>>,
}

/// What went wrong with a request.
enum Failure {
    /// The worker is gone (closed pipe); the text says how it ended.
    Died(String),
    /// Anything else: a Python exception, a protocol error.
    Error(BridgeError),
}

/// One worker process and the envs it hosts.
struct Worker {
    index: usize,
    /// The CPU the worker pins itself to.
    cpu: Option<usize>,
    program: PathBuf,
    venv: PathBuf,
    process: Option<Process>,
    /// CREATE bodies of the hosted envs, by slot: replayed after a restart.
    creates: Vec<String>,
    /// Per slot: the env was recreated by a restart while its episode was under way.
    lost: Vec<bool>,
    restarts: usize,
    max_restarts: usize,
    /// The scenario table of the env's settings (`env.sumo`), for messages.
    table: String,
    request: Vec<u8>,
    reply: Vec<u8>,
    /// Kills the process when a request goes unanswered for too long (None: no time limits).
    watchdog: Option<Watchdog>,
    /// The time a step, reset or scene request may take (None: no limit).
    reply_timeout: Option<Duration>,
    /// The time making an env may take (None: no limit).
    create_timeout: Option<Duration>,
    /// The tag of the request in flight or last sent (what a watchdog kill interrupted).
    pending: u8,
    /// Set when the worker is a Ray actor.
    remote: Option<Arc<Remote>>,
    /// The worker has been started before (a remote one is then a replacement).
    started: bool,
}

/// The directory the workers of this process keep their simulators' logs in (a run
/// directory's `logs/`), set once by the driver of the run; workers see it as
/// `MACRPO_LOG_DIR` (the SUMO adapter writes SUMO's warnings there, `simulation.warnings`).
static LOG_DIR: std::sync::OnceLock<std::path::PathBuf> = std::sync::OnceLock::new();

/// Sets the directory of [`LOG_DIR`] (created if missing) for every worker started from now on;
/// a second call keeps the first directory.
pub fn set_log_dir(dir: &std::path::Path) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    let _ = LOG_DIR.set(dir.to_path_buf());
    Ok(())
}

impl Worker {
    fn label(&self) -> String {
        let pid = match self.process.as_ref().map(|p| &p.link) {
            None => String::new(),
            Some(Link::Local(child)) => format!(" pid {}", child.id()),
            Some(Link::Remote { pid, node, .. }) => format!(" (Ray actor pid {pid} on node {})", short(node)),
        };
        format!("worker {}{pid}", self.index)
    }

    /// Starts the process (or connects to its actor) and checks its HELLO.
    fn spawn(&mut self) -> Result<()> {
        let again = std::mem::replace(&mut self.started, true);
        let (link, stdin, stdout): (Link, Box<dyn Write + Send>, Box<dyn Read + Send>) = match self.remote.clone() {
            Some(remote) => {
                let mut guard = remote.driver.lock().unwrap_or_else(|e| e.into_inner());
                if matches!(*guard, Ok(None)) {
                    *guard = Driver::start(&remote.cluster, &remote.run_dir, &remote.venv, remote.workers)
                        .map(Some)
                        .map_err(|e| e.to_string());
                }
                let driver = match &mut *guard {
                    Ok(Some(d)) => d,
                    Ok(None) => return Err(BridgeError::Cluster("the Ray driver did not start".into())),
                    Err(why) => return Err(BridgeError::Cluster(why.clone())),
                };
                let endpoint = match (again, driver.endpoint(self.index)) {
                    (false, Some(e)) => e.clone(),
                    _ => driver.replace(self.index)?,
                };
                drop(guard);
                let stream = endpoint.connect()?;
                let reader = stream.try_clone()?;
                let control = Arc::new(stream.try_clone()?);
                let link = Link::Remote { stream: control, pid: endpoint.pid, node: endpoint.node.clone() };
                (link, Box::new(stream), Box::new(reader))
            }
            None => {
                let (child, stdin, stdout) = self.spawn_local()?;
                (Link::Local(child), Box::new(stdin), Box::new(stdout))
            }
        };
        let mut p = Process { link, stdin: BufWriter::new(stdin), stdout: BufReader::new(stdout) };
        let mut body = Vec::new();
        let what = if self.remote.is_some() {
            "the env worker's Ray actor".to_string()
        } else {
            format!("the env worker {}", self.program.display())
        };
        match protocol::read_frame(&mut p.stdout, &mut body)? {
            Some(HELLO) if body.starts_with(MAGIC) && body.len() >= MAGIC.len() + 4 => {
                let v = &body[MAGIC.len()..MAGIC.len() + 4];
                let version = u32::from_le_bytes([v[0], v[1], v[2], v[3]]);
                if version != PROTOCOL_VERSION {
                    p.kill();
                    return Err(BridgeError::Setup(format!(
                        "{what} speaks protocol {version}, this trainer {PROTOCOL_VERSION}; rebuild both (cargo build --release -p macrpo -p macrpo-env-worker)"
                    )));
                }
            }
            Some(tag) => {
                p.kill();
                return Err(BridgeError::Protocol(format!("the worker greeted with message {tag:#x}, not HELLO")));
            }
            None => {
                let status = match &mut p.link {
                    Link::Local(child) => child.wait().map(|s| s.to_string()).unwrap_or_default(),
                    Link::Remote { .. } => "closed the connection".into(),
                };
                return Err(BridgeError::Setup(format!("{what} exited at start ({status}); see its message above")));
            }
        }
        if let Some(w) = &self.watchdog {
            w.reset();
        }
        self.process = Some(p);
        Ok(())
    }

    /// Starts a local worker process.
    fn spawn_local(&mut self) -> Result<(Child, ChildStdin, ChildStdout)> {
        let mut command = Command::new(&self.program);
        command.arg("--venv").arg(&self.venv);
        if let Some(cpu) = self.cpu {
            command.arg("--cpu").arg(cpu.to_string());
        }
        if let Some(dir) = LOG_DIR.get() {
            command.env("MACRPO_LOG_DIR", dir);
        }
        let mut child = command
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            // Its own process group: Ctrl-C in the terminal is the trainer's to handle, which
            // then closes the workers.
            .process_group(0)
            .spawn()
            .map_err(|source| BridgeError::Spawn { program: self.program.display().to_string(), source })?;
        let (Some(stdin), Some(stdout)) = (child.stdin.take(), child.stdout.take()) else {
            return Err(BridgeError::Protocol("the worker's pipes are missing".into()));
        };
        Ok((child, stdin, stdout))
    }

    /// Sends one request and reads its reply into `self.reply`, returning the reply's tag.
    fn call(&mut self, tag: u8) -> std::result::Result<u8, Failure> {
        let Some(p) = self.process.as_mut() else {
            return Err(Failure::Died("it is not running".into()));
        };
        self.pending = tag;
        let limit = if tag == CREATE { self.create_timeout } else { self.reply_timeout };
        if let (Some(w), Some(limit)) = (&self.watchdog, limit) {
            w.arm(p.target(), limit);
        }
        let sent = protocol::write_frame(&mut p.stdin, tag, &self.request);
        let got = match sent {
            Ok(()) => protocol::read_frame(&mut p.stdout, &mut self.reply),
            Err(e) => Err(e),
        };
        if let Some(w) = &self.watchdog {
            w.disarm();
        }
        match got {
            Ok(Some(ERROR)) => Err(Failure::Error(protocol::python_error(&self.reply))),
            Ok(Some(t)) => Ok(t),
            Ok(None) => Err(Failure::Died(self.reap())),
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::BrokenPipe
                        | std::io::ErrorKind::UnexpectedEof
                        | std::io::ErrorKind::ConnectionReset
                        | std::io::ErrorKind::ConnectionAborted
                ) =>
            {
                Err(Failure::Died(self.reap()))
            }
            Err(e) if e.kind() == std::io::ErrorKind::InvalidData => Err(Failure::Died(self.corrupt(&e.to_string()))),
            Err(e) => Err(Failure::Error(BridgeError::Io(e))),
        }
    }

    /// Kills a worker whose reply could not be read (a corrupt frame: a simulator that wrote
    /// to the protocol's pipe, a torn write) and says so; it is then restarted like a crashed one.
    fn corrupt(&mut self, what: &str) -> String {
        if let Some(mut p) = self.process.take() {
            p.kill();
        }
        format!("sent a corrupt frame ({what}) and was killed")
    }

    /// `reply` of [`Worker::call`] read as a TRANSITION into `out`: any other tag or an
    /// undecodable body is a corrupt frame.
    fn transition(
        &mut self,
        reply: std::result::Result<u8, Failure>,
        request: &str,
        out: &mut Transition,
        metrics: &mut Vec<(String, f64)>,
    ) -> std::result::Result<(), Failure> {
        match reply? {
            TRANSITION => match protocol::decode_transition(&self.reply, out, metrics) {
                Ok(()) => Ok(()),
                Err(e) => Err(Failure::Died(self.corrupt(&format!("{request} reply: {e}")))),
            },
            t => Err(Failure::Died(self.corrupt(&format!("{request} answered with tag {t:#x}")))),
        }
    }

    /// Collects a dead (or dying) worker and says how it ended.
    fn reap(&mut self) -> String {
        let Some(mut p) = self.process.take() else { return "it was not running".into() };
        if let Some(limit) = self.watchdog.as_ref().and_then(Watchdog::take_fired) {
            p.kill();
            let secs = limit.as_secs_f64();
            return if self.pending == CREATE {
                format!(
                    "did not make its env within {secs} s ({}.create_timeout_s; a hung simulator?) and was killed",
                    self.table
                )
            } else {
                format!("did not answer within {secs} s (a hung simulator?) and was killed")
            };
        }
        let child = match &mut p.link {
            Link::Local(child) => child,
            Link::Remote { pid, node, .. } => {
                return format!(
                    "lost its connection (its Ray actor, pid {pid} on node {}, or that node died)",
                    short(node)
                );
            }
        };
        let deadline = Instant::now() + Duration::from_secs(5);
        loop {
            match child.try_wait() {
                Ok(Some(status)) => {
                    use std::os::unix::process::ExitStatusExt;
                    return match status.signal() {
                        Some(9) => "killed by signal 9 (SIGKILL)".to_string(),
                        Some(s) => format!("killed by signal {s}"),
                        None => format!("exited with {status}"),
                    };
                }
                Ok(None) if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(5)),
                _ => {
                    p.kill();
                    return "closed its pipe and was killed".into();
                }
            }
        }
    }

    /// Starts a new process after a death and recreates every hosted env; all their episodes are lost.
    fn restart(&mut self, how: &str) -> Result<()> {
        self.restarts += 1;
        if self.restarts > self.max_restarts {
            return Err(BridgeError::Died(format!(
                "worker {} {how}; it died {} times, more than {}.max_restarts = {}",
                self.index, self.restarts, self.table, self.max_restarts
            )));
        }
        log::warn!(
            "env worker {} {how}; restarting it (restart {} of at most {}), its {} envs' episodes are discarded",
            self.index,
            self.restarts,
            self.max_restarts,
            self.creates.len()
        );
        self.spawn()?;
        for slot in 0..self.creates.len() {
            self.request.clear();
            self.request.extend_from_slice(self.creates[slot].as_bytes());
            match self.call(CREATE) {
                Ok(SPEC) => {}
                Ok(t) => return Err(BridgeError::Protocol(format!("CREATE answered with {t:#x}"))),
                // Killed again before it was back (a kill or an OOM during its start): another
                // restart, within the same bound.
                Err(Failure::Died(how)) => return self.restart(&format!("died again while restarting ({how})")),
                Err(Failure::Error(e)) => return Err(e),
            }
            self.lost[slot] = true;
        }
        Ok(())
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        if let Some(mut p) = self.process.take() {
            let _ = protocol::write_frame(&mut p.stdin, protocol::CLOSE, &[]);
            let _ = p.stdin.flush();
            let child = match &mut p.link {
                Link::Local(child) => child,
                Link::Remote { stream, .. } => {
                    // The actor closes its envs and exits at CLOSE; wait for that a moment.
                    let _ = stream.set_read_timeout(Some(Duration::from_secs(2)));
                    let _ = p.stdout.read(&mut [0u8; 1]);
                    return;
                }
            };
            let deadline = Instant::now() + Duration::from_secs(2);
            while Instant::now() < deadline {
                if let Ok(Some(_)) = child.try_wait() {
                    return;
                }
                std::thread::sleep(Duration::from_millis(5));
            }
            p.kill();
        }
    }
}

/// The first characters of a Ray node id, enough to tell nodes apart in a message.
fn short(node: &str) -> &str {
    &node[..node.len().min(8)]
}

/// What the workers of a pool host: the CREATE message of each env and how the trainer names
/// and treats the envs. Made by an env kind from its config ([`Hosted::pettingzoo`],
/// [`Hosted::adapter`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Hosted {
    /// The CREATE body (UTF-8 JSON) of every env of the pool.
    pub create_json: String,
    /// The env kind in messages, e.g. `pettingzoo pettingzoo.sisl.multiwalker_v10`.
    pub label: String,
    /// The scenario table of the env's settings, e.g. `env.sumo`: a config error the adapter
    /// raises names its field below it.
    pub table: String,
    /// The env answers SCENE requests (recordings).
    pub has_scene: bool,
    /// How its workers are placed and watched.
    pub supervision: Supervision,
}

impl Hosted {
    /// A PettingZoo Parallel env, hosted by this crate's adapter ([`PETTINGZOO_ADAPTER`]).
    pub fn pettingzoo(config: &PettingZooConfig) -> Result<Self> {
        Self::adapter(PETTINGZOO_ADAPTER, config, config.kind_label(), "env.pettingzoo".into(), config.supervision())
            .map(|hosted| Hosted { has_scene: !config.scene.is_empty(), ..hosted })
    }

    /// An env of an adapter written in Python that ships with its kind's crate: the worker runs
    /// `source` as module `module` (once per process) and makes each env as
    /// `module.class(config)`, `config` being the serde form of `config`; the class implements
    /// the contract of `adapters/python-worker/src/macrpo_adapter.py`.
    pub fn adapter(
        adapter: PythonAdapter,
        config: &impl serde::Serialize,
        label: String,
        table: String,
        supervision: Supervision,
    ) -> Result<Self> {
        let config = serde_json::to_value(config).map_err(|e| BridgeError::Protocol(e.to_string()))?;
        let body = serde_json::json!({
            "adapter": {
                "module": adapter.module,
                "class": adapter.class,
                "source": adapter.source,
                "modules": adapter.modules.iter().map(|(name, source)| serde_json::json!({"name": name, "source": source})).collect::<Vec<_>>(),
            },
            "config": config,
        });
        Ok(Hosted { create_json: body.to_string(), label, table, has_scene: adapter.has_scene, supervision })
    }
}

/// How a kind's workers are placed and watched: its config's fields of the same names.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Supervision {
    /// Pin worker k to CPU k (see [`PettingZooConfig::pin_cpus`]).
    pub pin_cpus: bool,
    /// Restarts after crashes allowed per worker before the run stops with an error.
    pub max_restarts: usize,
    /// Seconds one step, reset or scene request may take (0: no limit).
    pub reply_timeout_s: f64,
    /// Seconds making one env may take (0: no limit).
    pub create_timeout_s: f64,
}

/// Gives a Python-hosted kind's config (a struct with the fields `pin_cpus`,
/// `max_restarts`, `reply_timeout_s` and `create_timeout_s`) its
/// `fn supervision(&self) -> Supervision`. The fields stay the config's own: serde's
/// `flatten` does not go with `deny_unknown_fields`.
#[macro_export]
macro_rules! supervision_of {
    ($config:ty) => {
        impl $config {
            /// How the workers are placed and watched (the four fields of the same names).
            pub fn supervision(&self) -> $crate::Supervision {
                $crate::Supervision {
                    pin_cpus: self.pin_cpus,
                    max_restarts: self.max_restarts,
                    reply_timeout_s: self.reply_timeout_s,
                    create_timeout_s: self.create_timeout_s,
                }
            }
        }
    };
}

impl Default for Supervision {
    /// What every Python-hosted kind's table defaults to.
    fn default() -> Self {
        Supervision { pin_cpus: true, max_restarts: 10, reply_timeout_s: 300.0, create_timeout_s: 600.0 }
    }
}

impl Supervision {
    /// The range checks of the four fields, named as every Python-hosted kind's table names
    /// them (`reply_timeout_s`, ...), relative to that table.
    pub fn validate(&self) -> std::result::Result<(), macrpo_env::FieldError> {
        for (field, seconds) in [("reply_timeout_s", self.reply_timeout_s), ("create_timeout_s", self.create_timeout_s)]
        {
            if !(0.0..=1e7).contains(&seconds) {
                return Err(macrpo_env::FieldError::new(field, "must be 0 (no limit) to 1e7 seconds"));
            }
        }
        Ok(())
    }
}

/// The adapter of `kind = "pettingzoo"`: any PettingZoo Parallel env.
pub const PETTINGZOO_ADAPTER: PythonAdapter = PythonAdapter {
    module: "macrpo_pettingzoo",
    class: "PettingZooAdapter",
    source: include_str!("../python/macrpo_pettingzoo.py"),
    modules: &[],
    has_scene: false,
};

/// A Python adapter that a kind's crate carries as source text (`include_str!`); it implements
/// the contract of `adapters/python-worker/src/macrpo_adapter.py`, which every worker provides
/// as module `macrpo_adapter`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PythonAdapter {
    /// The module name it runs as, e.g. `macrpo_sumo`.
    pub module: &'static str,
    /// The class that makes one env from the config dict.
    pub class: &'static str,
    /// The module's source.
    pub source: &'static str,
    /// Modules it imports, as (module name, source), run first (once per process) in this
    /// order so that `import <name>` finds them.
    pub modules: &'static [(&'static str, &'static str)],
    /// Its envs answer SCENE requests.
    pub has_scene: bool,
}

/// Worker processes hosting the envs of one env configuration.
pub struct WorkerPool {
    hosted: Hosted,
    venv: PathBuf,
    program: PathBuf,
    workers: Vec<Arc<Mutex<Worker>>>,
}

impl std::fmt::Debug for WorkerPool {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("WorkerPool").field("env", &self.hosted.label).field("workers", &self.workers.len()).finish()
    }
}

fn lock(w: &Mutex<Worker>) -> MutexGuard<'_, Worker> {
    // A panic while holding the lock leaves a worker whose state is still consistent enough to
    // be restarted or closed.
    w.lock().unwrap_or_else(|e| e.into_inner())
}

impl WorkerPool {
    /// A pool of `workers` processes (started when their first env is made) for `config`,
    /// with the venv and worker binary found by [`locate`].
    pub fn new(hosted: Hosted, workers: usize) -> Result<Self> {
        let venv = locate::find_venv()?;
        let program = locate::find_worker()?;
        Self::with_paths(hosted, workers, venv, program)
    }

    /// A pool of `workers` processes hosting the PettingZoo env of `config`.
    pub fn pettingzoo(config: &PettingZooConfig, workers: usize) -> Result<Self> {
        Self::new(Hosted::pettingzoo(config)?, workers)
    }

    /// Like [`WorkerPool::new`] with the venv and worker binary given.
    pub fn with_paths(hosted: Hosted, workers: usize, venv: PathBuf, program: PathBuf) -> Result<Self> {
        let count = workers.max(1);
        let remote = cluster::current().map(|(cluster, run_dir)| {
            Arc::new(Remote { cluster, run_dir, workers: count, venv: venv.clone(), driver: Mutex::new(Ok(None)) })
        });
        let pin = hosted.supervision.pin_cpus && remote.is_none();
        let cpus = if pin { allowed_cpus() } else { Vec::new() };
        let workers = (0..count)
            .map(|index| {
                Arc::new(Mutex::new(Worker {
                    index,
                    cpu: (!cpus.is_empty()).then(|| cpus[index % cpus.len()]),
                    program: program.clone(),
                    venv: venv.clone(),
                    process: None,
                    creates: Vec::new(),
                    lost: Vec::new(),
                    restarts: 0,
                    max_restarts: hosted.supervision.max_restarts,
                    table: hosted.table.clone(),
                    watchdog: (hosted.supervision.reply_timeout_s > 0.0 || hosted.supervision.create_timeout_s > 0.0)
                        .then(Watchdog::start),
                    reply_timeout: (hosted.supervision.reply_timeout_s > 0.0)
                        .then(|| Duration::from_secs_f64(hosted.supervision.reply_timeout_s)),
                    create_timeout: (hosted.supervision.create_timeout_s > 0.0)
                        .then(|| Duration::from_secs_f64(hosted.supervision.create_timeout_s)),
                    pending: 0,
                    request: Vec::new(),
                    reply: Vec::new(),
                    remote: remote.clone(),
                    started: false,
                }))
            })
            .collect();
        Ok(WorkerPool { hosted, venv, program, workers })
    }

    /// Number of worker processes.
    pub fn len(&self) -> usize {
        self.workers.len()
    }

    /// Always false: a pool has at least one worker.
    pub fn is_empty(&self) -> bool {
        self.workers.is_empty()
    }

    /// Puts worker `worker` (when it next starts) on the `slot`-th CPU of those this process
    /// may use ([`allowed_cpus`]), instead of the default `worker % cpus`; nothing without
    /// `pin_cpus`.
    pub fn place(&self, worker: usize, slot: usize) {
        let cpus = allowed_cpus();
        let mut w = lock(&self.workers[worker % self.workers.len()]);
        if self.hosted.supervision.pin_cpus && !cpus.is_empty() && w.remote.is_none() {
            w.cpu = Some(cpus[slot % cpus.len()]);
        }
    }

    /// The venv the workers run.
    pub fn venv(&self) -> &Path {
        &self.venv
    }

    /// Makes a new env on worker `worker % len()`, starting the worker if needed.
    pub fn make(&self, worker: usize) -> std::result::Result<PythonEnv, macrpo_env::EnvError> {
        let handle = Arc::clone(&self.workers[worker % self.workers.len()]);
        let mut w = lock(&handle);
        let label = format!("{} ({})", self.hosted.label, w.label());
        let fail = |e: BridgeError| e.within(&self.hosted.table).into_env_error(&label, &self.venv);
        if w.process.is_none() {
            w.spawn().map_err(fail)?;
        }
        w.request.clear();
        w.request.extend_from_slice(self.hosted.create_json.as_bytes());
        let (spec, notes) = match w.call(CREATE) {
            Ok(SPEC) => protocol::parse_spec(&w.reply).map_err(fail)?,
            Ok(t) => return Err(fail(BridgeError::Protocol(format!("CREATE answered with {t:#x}")))),
            Err(Failure::Died(how)) => {
                return Err(fail(BridgeError::Died(format!(
                    "the env worker {} {how} while creating the env",
                    self.program.display()
                ))));
            }
            Err(Failure::Error(e)) => return Err(fail(e)),
        };
        let slot = w.creates.len();
        w.creates.push(self.hosted.create_json.clone());
        w.lost.push(false);
        let kind = self.hosted.label.clone();
        drop(w);
        Ok(PythonEnv {
            worker: handle,
            slot,
            spec,
            notes,
            kind,
            venv: self.venv.clone(),
            metrics: Vec::new(),
            recover_seed: None,
            has_scene: self.hosted.has_scene,
        })
    }
}

/// The CPUs this process may run on, in order (empty when they cannot be read). Read once, at
/// the first call, and remembered: the set is read from the calling thread, which must not have
/// been pinned yet (the CLI calls this before it pins any thread).
pub fn allowed_cpus() -> Vec<usize> {
    static CPUS: std::sync::OnceLock<Vec<usize>> = std::sync::OnceLock::new();
    CPUS.get_or_init(|| core_affinity::get_core_ids().unwrap_or_default().into_iter().map(|c| c.id).collect()).clone()
}

/// Pins the calling thread to the `index`-th CPU of [`allowed_cpus`] (the CPU worker `index`
/// is pinned to); false when it cannot.
pub fn pin_current_thread(index: usize) -> bool {
    let cpus = allowed_cpus();
    match cpus.get(index % cpus.len().max(1)) {
        Some(&id) => core_affinity::set_for_current(core_affinity::CoreId { id }),
        None => false,
    }
}

/// One env hosted by a worker process.
pub struct PythonEnv {
    worker: Arc<Mutex<Worker>>,
    slot: usize,
    spec: EnvSpec,
    /// What the adapter's SPEC said for `macrpo scenario check`.
    notes: Vec<String>,
    kind: String,
    venv: PathBuf,
    metrics: Vec<(String, f64)>,
    /// After a restart: the seed its next unseeded reset uses (the recreated env has a fresh RNG).
    recover_seed: Option<u64>,
    /// The config names a scene hook.
    has_scene: bool,
}

impl std::fmt::Debug for PythonEnv {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PythonEnv").field("env", &self.spec.name).field("slot", &self.slot).finish()
    }
}

impl PythonEnv {
    /// The worker process's id (None while it is not running).
    pub fn worker_pid(&self) -> Option<u32> {
        lock(&self.worker).process.as_ref().map(Process::pid)
    }

    /// Restarts of this env's worker so far.
    pub fn worker_restarts(&self) -> usize {
        lock(&self.worker).restarts
    }

    fn label(&self, w: &Worker) -> String {
        format!("{} ({}, env slot {})", self.kind, w.label(), self.slot)
    }

    /// A bridge error as this env's error, naming the env kind, worker and slot.
    fn fail(&self, w: &Worker, e: BridgeError) -> macrpo_env::EnvError {
        e.within(&w.table).into_env_error(&self.label(w), &self.venv)
    }
}

/// A seed for an env recreated after a crash, derived from what it had (keeps runs repeatable).
fn recovery_seed(slot: usize, restarts: usize) -> u64 {
    (slot as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (restarts as u64).wrapping_mul(0xD1B5_4A32_D192_ED03)
}

impl MultiAgentEnv for PythonEnv {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, seed: Option<u64>, out: &mut Transition) -> macrpo_env::Result<()> {
        let handle = Arc::clone(&self.worker);
        let mut w = lock(&handle);
        if std::mem::take(&mut w.lost[self.slot]) && seed.is_none() {
            self.recover_seed = Some(recovery_seed(self.slot, w.restarts));
        }
        let mut seed = seed.or(self.recover_seed.take());
        let mut restarted = false;
        loop {
            protocol::reset_body(self.slot as u32, seed, &mut w.request);
            let reply = w.call(RESET);
            match w.transition(reply, "RESET", out, &mut self.metrics) {
                Ok(()) => {
                    out.aborted = false;
                    return Ok(());
                }
                Err(Failure::Error(e)) => return Err(self.fail(&w, e)),
                Err(Failure::Died(how)) if !restarted => {
                    // A reset has no episode to lose: restart the worker and try once more.
                    let label = self.label(&w);
                    w.restart(&how).map_err(|e| e.into_env_error(&label, &self.venv))?;
                    w.lost[self.slot] = false;
                    restarted = true;
                    // The recreated env has a fresh RNG: seed it so the run stays repeatable.
                    seed = seed.or(Some(recovery_seed(self.slot, w.restarts)));
                }
                Err(Failure::Died(how)) => {
                    return Err(self.fail(&w, BridgeError::Died(format!("the worker died again at once: {how}"))));
                }
            }
        }
    }

    fn step(&mut self, actions: &[f32], out: &mut Transition) -> macrpo_env::Result<()> {
        let handle = Arc::clone(&self.worker);
        let mut w = lock(&handle);
        let aborted = |out: &mut Transition, metrics: &mut Vec<(String, f64)>| {
            out.agents.iter_mut().for_each(|a| *a = Default::default());
            out.aborted = true;
            metrics.clear();
        };
        let expected = self.spec.num_agents() * self.spec.action_stride();
        if actions.len() != expected {
            return Err(macrpo_env::EnvError::Protocol {
                env: self.label(&w),
                detail: format!(
                    "{} action numbers, {expected} expected ({} agents, stride {})",
                    actions.len(),
                    self.spec.num_agents(),
                    self.spec.action_stride()
                ),
            });
        }
        if std::mem::take(&mut w.lost[self.slot]) {
            // The worker was restarted under this env: the episode it was in is gone.
            self.recover_seed = Some(recovery_seed(self.slot, w.restarts));
            aborted(out, &mut self.metrics);
            return Ok(());
        }
        protocol::step_body(self.slot as u32, actions, &mut w.request);
        let reply = w.call(STEP);
        match w.transition(reply, "STEP", out, &mut self.metrics) {
            Ok(()) => {
                out.aborted = false;
                Ok(())
            }
            Err(Failure::Error(e)) => Err(self.fail(&w, e)),
            Err(Failure::Died(how)) => {
                let label = self.label(&w);
                w.restart(&how).map_err(|e| e.into_env_error(&label, &self.venv))?;
                w.lost[self.slot] = false;
                self.recover_seed = Some(recovery_seed(self.slot, w.restarts));
                aborted(out, &mut self.metrics);
                Ok(())
            }
        }
    }

    fn episode_metrics(&self) -> Vec<(String, f64)> {
        self.metrics.clone()
    }

    fn scene(&self) -> Option<Scene> {
        if !self.has_scene {
            return None;
        }
        let mut w = lock(&self.worker);
        w.request.clear();
        w.request.extend_from_slice(&(self.slot as u32).to_le_bytes());
        let problem = match w.call(SCENE_REQUEST) {
            Ok(SCENE) => match serde_json::from_slice::<Option<Scene>>(&w.reply) {
                Ok(scene) => return scene,
                Err(e) => format!("its scene hook returned something that is not a scene: {e}"),
            },
            Ok(t) => format!("SCENE answered with {t:#x}"),
            Err(Failure::Error(e)) => self.fail(&w, e).to_string(),
            Err(Failure::Died(how)) => format!("the worker {how}"),
        };
        // scene() cannot fail by its signature: say why once here, the recorder then stops.
        log::warn!("{}: no scene: {problem}", self.label(&w));
        None
    }

    fn notes(&self) -> Vec<String> {
        self.notes.clone()
    }

    fn in_another_process(&self) -> bool {
        true
    }

    fn time_steps_inside(&mut self, steps: usize, seed: u64) -> Option<macrpo_env::Result<f64>> {
        let handle = Arc::clone(&self.worker);
        let mut w = lock(&handle);
        w.request.clear();
        w.request.extend_from_slice(&(self.slot as u32).to_le_bytes());
        w.request.extend_from_slice(&u32::try_from(steps).unwrap_or(u32::MAX).to_le_bytes());
        w.request.extend_from_slice(&seed.to_le_bytes());
        let failed = |e: BridgeError, w: &Worker| Some(Err(self.fail(w, e)));
        match w.call(TIME_STEPS) {
            Ok(RATE) => match serde_json::from_slice::<serde_json::Value>(&w.reply) {
                Ok(v) => match v["steps_per_s"].as_f64() {
                    Some(rate) => Some(Ok(rate)),
                    None => failed(BridgeError::Protocol("RATE without steps_per_s".into()), &w),
                },
                Err(e) => failed(BridgeError::Protocol(format!("RATE: {e}")), &w),
            },
            Ok(t) => failed(BridgeError::Protocol(format!("TIME_STEPS answered with {t:#x}")), &w),
            Err(Failure::Error(e)) => failed(e, &w),
            Err(Failure::Died(how)) => failed(BridgeError::Died(format!("the worker {how} while timing its env")), &w),
        }
    }
}
