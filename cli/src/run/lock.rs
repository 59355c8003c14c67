//! One writer per run directory: an exclusive OS file lock on `run.lock`, which the kernel
//! releases when the holder exits however it exits (a `kill -9` leaves no stale lock), and the
//! directory's identity, checked before every iteration writes into it.

use anyhow::{Context, Result, bail};
use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, Write};
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};

/// The lock file inside a run directory. It holds the holder's PID and command line, for the
/// error another writer gets.
pub const LOCK_FILE: &str = "run.lock";

/// The exclusive right to write a run directory, held while this value lives.
#[derive(Debug)]
pub struct RunLock {
    /// The locked file, open for as long as the lock is held.
    file: File,
    /// The run directory.
    dir: PathBuf,
    /// The directory's (device, inode) when the lock was taken.
    identity: (u64, u64),
}

impl RunLock {
    /// Takes the lock of `dir` (which must exist), or fails at once naming the process that
    /// holds it. Never waits.
    pub fn acquire(dir: &Path) -> Result<RunLock> {
        let path = dir.join(LOCK_FILE);
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .with_context(|| format!("opening the run directory's lock {}", path.display()))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(TryLockError::WouldBlock) => bail!("{}", held_message(dir, &read_holder(&mut file))),
            Err(TryLockError::Error(e)) => {
                return Err(e).with_context(|| format!("locking {}", path.display()));
            }
        }
        let holder = format!(
            "pid {}\ncommand {}\n",
            std::process::id(),
            std::env::args().map(|a| if a.contains(' ') { format!("'{a}'") } else { a }).collect::<Vec<_>>().join(" ")
        );
        file.set_len(0)
            .and_then(|_| file.rewind())
            .and_then(|_| file.write_all(holder.as_bytes()))
            .with_context(|| format!("writing the lock holder into {}", path.display()))?;
        let identity = identity(dir).with_context(|| format!("reading {}", dir.display()))?;
        Ok(RunLock { file, dir: dir.to_path_buf(), identity })
    }

    /// Who holds the lock of `dir` now (`None`: nobody, or `dir` has no lock file), as the
    /// error a writer would get. Takes and releases the lock when it is free.
    pub fn holder(dir: &Path) -> Result<Option<String>> {
        let path = dir.join(LOCK_FILE);
        let Ok(mut file) = File::open(&path) else { return Ok(None) };
        match file.try_lock() {
            Ok(()) => Ok(None),
            Err(TryLockError::WouldBlock) => Ok(Some(held_message(dir, &read_holder(&mut file)))),
            Err(TryLockError::Error(e)) => Err(e).with_context(|| format!("locking {}", path.display())),
        }
    }

    /// Fails when the directory the lock was taken in is gone or another stands in its place
    /// (deleted, moved away, replaced), so that the run never writes into a directory it did not
    /// start in.
    pub fn check(&self) -> Result<()> {
        let now = identity(&self.dir);
        let lock_file = identity(&self.dir.join(LOCK_FILE));
        let ours = self.file.metadata().map(|m| (m.dev(), m.ino())).ok();
        match (now, lock_file) {
            (Ok(d), Ok(l)) if d == self.identity && Some(l) == ours => Ok(()),
            _ => bail!(
                "the run directory {} was deleted, emptied, moved or replaced while the run trained: it is no longer \
                 the directory the run started in, so the run stops here rather than make or fill another (the \
                 iteration under way is lost)",
                self.dir.display()
            ),
        }
    }
}

/// The holder's text in a lock file held by another process. The holder writes it just after
/// it took the lock: an empty file is read again for a moment.
fn read_holder(file: &mut File) -> String {
    let mut holder = String::new();
    for _ in 0..20 {
        holder.clear();
        let _ = file.rewind().and_then(|_| file.read_to_string(&mut holder));
        if holder.ends_with('\n') {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(25));
    }
    holder
}

/// (device, inode) of a path.
fn identity(path: &Path) -> std::io::Result<(u64, u64)> {
    std::fs::metadata(path).map(|m| (m.dev(), m.ino()))
}

/// The error for a lock that `holder` (the lock file's text) holds.
fn held_message(dir: &Path, holder: &str) -> String {
    let field = |name: &str| {
        holder.lines().find_map(|l| l.strip_prefix(name).map(|v| v.trim().to_string())).filter(|v| !v.is_empty())
    };
    let who = match (field("pid "), field("command ")) {
        (Some(pid), Some(command)) => format!("process {pid} (`{command}`)"),
        (Some(pid), None) => format!("process {pid}"),
        _ => "another process".to_string(),
    };
    format!(
        "{} is in use: {who} is writing it (it holds {}); wait for it to end or stop it, then run this again",
        dir.display(),
        dir.join(LOCK_FILE).display()
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_lock_names_the_first_holder_and_is_free_once_it_is_dropped() {
        let tmp = tempfile::tempdir().unwrap();
        let first = RunLock::acquire(tmp.path()).unwrap();
        let e = RunLock::acquire(tmp.path()).unwrap_err().to_string();
        assert!(e.contains(&format!("process {}", std::process::id())), "{e}");
        assert!(e.contains("is in use"), "{e}");
        assert!(RunLock::holder(tmp.path()).unwrap().is_some_and(|h| h.contains("is in use")));
        first.check().unwrap();
        drop(first);
        assert!(RunLock::holder(tmp.path()).unwrap().is_none());
        RunLock::acquire(tmp.path()).unwrap();
    }

    #[test]
    fn a_deleted_or_replaced_directory_fails_the_check() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("run");
        std::fs::create_dir(&dir).unwrap();
        let lock = RunLock::acquire(&dir).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        let e = lock.check().unwrap_err().to_string();
        assert!(e.contains("was deleted, emptied, moved or replaced"), "{e}");
        std::fs::create_dir(&dir).unwrap();
        std::fs::write(dir.join(LOCK_FILE), "").unwrap();
        let e = lock.check().unwrap_err().to_string();
        assert!(e.contains("no longer the directory the run started in"), "{e}");
    }
}
