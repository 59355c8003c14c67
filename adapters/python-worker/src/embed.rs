//! Starting CPython as the venv's interpreter. The one place of this crate with `unsafe`: the
//! PyConfig C API has no safe wrapper in pyo3.
//!
//! Setting `PyConfig.executable` (and `program_name`) to `<venv>/bin/python` before
//! initialisation makes CPython find `<venv>/pyvenv.cfg` and compute `sys.prefix`, `sys.path`
//! and site-packages exactly as the venv's own `python` would; PYTHONPATH would instead leak the
//! base installation's site-packages.
#![allow(unsafe_code)]

use pyo3::ffi;
use std::ffi::{CStr, CString};
use std::mem::MaybeUninit;
use std::os::unix::ffi::OsStrExt;
use std::path::Path;

/// Initialises the interpreter for `venv` and releases the GIL, so that `Python::attach`
/// works afterwards. Errors are one-line messages.
pub fn initialize(venv: &Path) -> Result<(), String> {
    let python = venv.join("bin").join("python");
    if !python.exists() {
        return Err(format!(
            "no Python venv at {} ({} is missing); run scripts/setup-python.sh",
            venv.display(),
            python.display()
        ));
    }
    let executable = CString::new(python.as_os_str().as_bytes())
        .map_err(|_| format!("the venv path {} contains a NUL byte", venv.display()))?;
    // SAFETY: `config` is initialised by PyConfig_InitPythonConfig before any field is read or
    // written; the strings passed are NUL-terminated and outlive the calls (CPython copies them);
    // PyConfig_Clear frees what CPython allocated; all of this happens once, on the main thread,
    // before anything else touches Python.
    unsafe {
        let mut uninit = MaybeUninit::<ffi::PyConfig>::uninit();
        ffi::PyConfig_InitPythonConfig(uninit.as_mut_ptr());
        let mut config = uninit.assume_init();
        // The worker's own arguments are not Python's, and Ctrl-C is the trainer's to handle.
        config.parse_argv = 0;
        config.install_signal_handlers = 0;
        let status = ffi::PyConfig_SetBytesString(&mut config, &mut config.executable, executable.as_ptr());
        check(status, &mut config)?;
        let status = ffi::PyConfig_SetBytesString(&mut config, &mut config.program_name, executable.as_ptr());
        check(status, &mut config)?;
        let status = ffi::Py_InitializeFromConfig(&config);
        check(status, &mut config)?;
        ffi::PyConfig_Clear(&mut config);
        // pyo3 attaches through PyGILState_Ensure; the initialising thread must let go first.
        ffi::PyEval_SaveThread();
    }
    Ok(())
}

/// Turns a failed PyStatus into its message (and frees the config).
///
/// # Safety
/// `config` must be an initialised PyConfig.
unsafe fn check(status: ffi::PyStatus, config: &mut ffi::PyConfig) -> Result<(), String> {
    // SAFETY: the caller guarantees `config` is initialised; `err_msg` is NULL or a static C string.
    unsafe {
        if ffi::PyStatus_Exception(status) == 0 {
            return Ok(());
        }
        let message = if status.err_msg.is_null() {
            "unknown error".to_string()
        } else {
            CStr::from_ptr(status.err_msg).to_string_lossy().into_owned()
        };
        ffi::PyConfig_Clear(config);
        Err(format!("cannot start Python: {message}"))
    }
}
