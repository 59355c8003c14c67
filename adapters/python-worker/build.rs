//! Links the worker against the venv's libpython with an rpath to its directory, so the binary
//! loads the very library it was built for (without it, the loader may pick the system's
//! libpython of another patch release, which does not see the venv).
fn main() {
    let config = pyo3_build_config::get();
    if let Some(dir) = config.lib_dir() {
        println!("cargo:rustc-link-arg-bins=-Wl,-rpath,{dir}");
    }
    println!("cargo:rerun-if-env-changed=PYO3_PYTHON");
}
