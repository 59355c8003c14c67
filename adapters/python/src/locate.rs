//! Finding the venv and the worker binary, with no environment variable needed.

use crate::{BridgeError, Result};
use std::path::{Path, PathBuf};

/// Name of the worker binary.
pub const WORKER_BINARY: &str = "macrpo-env-worker";

fn ancestors_with_venv(start: &Path) -> Option<PathBuf> {
    start.ancestors().map(|d| d.join(".venv")).find(|v| v.join("bin").join("python").exists())
}

/// The venv the workers run: `$VIRTUAL_ENV` if set, else the first `.venv` in the current
/// directory or its parents, else in the directory of this program or its parents (a build in
/// `target/release` of a checkout finds the checkout's `.venv`).
pub fn find_venv() -> Result<PathBuf> {
    if let Some(v) = std::env::var_os("VIRTUAL_ENV").filter(|v| !v.is_empty()) {
        let v = PathBuf::from(v);
        if !v.join("bin").join("python").exists() {
            return Err(BridgeError::Setup(format!(
                "VIRTUAL_ENV={} is not a venv (no bin/python); unset it or run scripts/setup-python.sh",
                v.display()
            )));
        }
        return Ok(std::path::absolute(&v).unwrap_or(v));
    }
    let cwd = std::env::current_dir().ok();
    let exe_dir = std::env::current_exe().ok().and_then(|e| e.parent().map(Path::to_path_buf));
    for start in cwd.iter().chain(exe_dir.iter()) {
        if let Some(v) = ancestors_with_venv(start) {
            return Ok(v);
        }
    }
    Err(BridgeError::Setup(format!(
        "no Python venv found (VIRTUAL_ENV is unset and there is no .venv above {} or {}); run scripts/setup-python.sh",
        cwd.as_deref().map_or("?".into(), |p| p.display().to_string()),
        exe_dir.as_deref().map_or("?".into(), |p| p.display().to_string()),
    )))
}

/// The worker binary: `$MACRPO_ENV_WORKER` if set, else `macrpo-env-worker` beside this program
/// or one directory up (test binaries live in `target/<profile>/deps`).
pub fn find_worker() -> Result<PathBuf> {
    if let Some(w) = std::env::var_os("MACRPO_ENV_WORKER").filter(|v| !v.is_empty()) {
        let w = PathBuf::from(w);
        if !w.is_file() {
            return Err(BridgeError::Setup(format!("MACRPO_ENV_WORKER={} does not exist", w.display())));
        }
        return Ok(w);
    }
    let exe = std::env::current_exe().map_err(|e| BridgeError::Setup(format!("cannot locate this program: {e}")))?;
    let dir = exe.parent().map(Path::to_path_buf).unwrap_or_default();
    let candidates = [dir.join(WORKER_BINARY), dir.parent().map(|p| p.join(WORKER_BINARY)).unwrap_or_default()];
    candidates.iter().find(|c| c.is_file()).cloned().ok_or_else(|| {
        BridgeError::Setup(format!(
            "the env worker `{WORKER_BINARY}` is not built (looked in {}); build it: scripts/setup-python.sh && cargo build --release -p {WORKER_BINARY}",
            dir.display()
        ))
    })
}
