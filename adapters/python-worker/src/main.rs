//! `macrpo-env-worker`: the only program of the project that links libpython.
//!
//! The trainer (crate `macrpo-python`) starts one per worker slot with `--venv DIR`; the worker
//! initialises CPython as if it were `DIR/bin/python`, so `sys.path` is exactly the venv's, and
//! hands the process over to the Python half in `worker.py`, which speaks the worker protocol
//! (see `macrpo_python::protocol`) on stdin and stdout; `--cpu N` pins it to CPU N. `--doctor`
//! prints a JSON report of the interpreter and the simulator packages instead.
//!
//! Exit codes: 0 when the trainer closed the pipe or sent CLOSE, 2 for bad arguments, 3 when the
//! interpreter cannot start, 4 when the Python half failed outside any request.

mod embed;

use pyo3::prelude::*;
use pyo3::types::PyModule;
use std::ffi::CString;
use std::path::PathBuf;

const WORKER_PY: &str = include_str!("worker.py");
/// The contract every adapter implements and imports as `macrpo_adapter`.
const ADAPTER_PY: &str = include_str!("macrpo_adapter.py");

fn usage() -> ! {
    eprintln!("usage: macrpo-env-worker --venv DIR [--cpu N] [--doctor]   (started by the macrpo trainer)");
    std::process::exit(2)
}

fn main() {
    let mut venv: Option<PathBuf> = None;
    let mut doctor = false;
    let mut cpu: Option<usize> = None;
    let mut args = std::env::args_os().skip(1);
    while let Some(arg) = args.next() {
        match arg.to_str() {
            Some("--venv") => venv = args.next().map(PathBuf::from),
            Some("--doctor") => doctor = true,
            Some("--cpu") => cpu = args.next().and_then(|c| c.to_str().and_then(|c| c.parse().ok())),
            Some("--version") => {
                println!("macrpo-env-worker {}", env!("CARGO_PKG_VERSION"));
                return;
            }
            _ => usage(),
        }
    }
    let Some(venv) = venv else { usage() };
    if let Err(message) = embed::initialize(&venv) {
        eprintln!("macrpo-env-worker: {message}");
        std::process::exit(3);
    }
    let code = Python::attach(|py| -> PyResult<i32> {
        let code = |text: &str| CString::new(text).map_err(|e| pyo3::exceptions::PyValueError::new_err(e.to_string()));
        let module =
            PyModule::from_code(py, code(WORKER_PY)?.as_c_str(), c"macrpo_env_worker.py", c"macrpo_env_worker")?;
        if doctor {
            let report: String = module.getattr("doctor")?.call0()?.extract()?;
            println!("{report}");
            Ok(0)
        } else {
            module.getattr("main")?.call1((cpu, ADAPTER_PY))?.extract()
        }
    });
    match code {
        Ok(code) => std::process::exit(code),
        Err(err) => {
            Python::attach(|py| err.print(py));
            std::process::exit(4);
        }
    }
}
