//! The per-worker watchdog: a thread that kills a worker whose reply is overdue.

use std::net::TcpStream;
use std::process::Command;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// A thread that kills a worker whose reply is overdue (a simulator stuck in a loop): the
/// read then ends, and the worker is restarted like one that crashed.
pub(crate) struct Watchdog {
    state: Arc<(Mutex<WatchState>, std::sync::Condvar)>,
}

/// What an overdue reply ends.
#[derive(Clone)]
pub(crate) enum Target {
    /// A local worker: its process group (the worker's pid leads it).
    Group(u32),
    /// A worker on a Ray cluster: the connection, whose end makes the actor exit.
    Stream(Arc<TcpStream>),
}

#[derive(Default)]
struct WatchState {
    /// The request in flight: its deadline, what to end after it and the time it had.
    armed: Option<(Instant, Target, Duration)>,
    /// The time the request had when the watchdog killed the process (read and cleared when
    /// the dead process is reaped, and cleared when a new one starts).
    fired: Option<Duration>,
    /// The worker is gone: the thread ends.
    stop: bool,
}

impl Watchdog {
    pub(crate) fn start() -> Self {
        let state: Arc<(Mutex<WatchState>, std::sync::Condvar)> = Arc::default();
        let shared = Arc::clone(&state);
        std::thread::spawn(move || {
            let (lock, wake) = &*shared;
            let mut st = lock.lock().unwrap_or_else(|e| e.into_inner());
            while !st.stop {
                match st.armed.clone() {
                    None => st = wake.wait(st).unwrap_or_else(|e| e.into_inner()),
                    Some((deadline, target, timeout)) => {
                        let now = Instant::now();
                        if now >= deadline {
                            st.armed = None;
                            st.fired = Some(timeout);
                            match target {
                                // The pid is this worker's live child (disarmed before it is
                                // reaped), the leader of its own process group
                                // (`process_group(0)`): the group goes, with any tool the
                                // simulator had started.
                                Target::Group(pid) => {
                                    let _ = Command::new("kill").arg("-KILL").arg("--").arg(format!("-{pid}")).status();
                                }
                                Target::Stream(stream) => {
                                    let _ = stream.shutdown(std::net::Shutdown::Both);
                                }
                            }
                        } else {
                            st = wake.wait_timeout(st, deadline - now).unwrap_or_else(|e| e.into_inner()).0;
                        }
                    }
                }
            }
        });
        Watchdog { state }
    }

    /// Ends `target` unless it is disarmed within `timeout`.
    pub(crate) fn arm(&self, target: Target, timeout: Duration) {
        let (lock, wake) = &*self.state;
        lock.lock().unwrap_or_else(|e| e.into_inner()).armed = Some((Instant::now() + timeout, target, timeout));
        wake.notify_one();
    }

    pub(crate) fn disarm(&self) {
        self.state.0.lock().unwrap_or_else(|e| e.into_inner()).armed = None;
    }

    /// Forgets a kill (a new process starts).
    pub(crate) fn reset(&self) {
        self.state.0.lock().unwrap_or_else(|e| e.into_inner()).fired = None;
    }

    /// The time the request had, when it killed the process since the last call (and forgets it).
    pub(crate) fn take_fired(&self) -> Option<Duration> {
        self.state.0.lock().unwrap_or_else(|e| e.into_inner()).fired.take()
    }
}

impl Drop for Watchdog {
    fn drop(&mut self) {
        let (lock, wake) = &*self.state;
        lock.lock().unwrap_or_else(|e| e.into_inner()).stop = true;
        wake.notify_one();
    }
}
