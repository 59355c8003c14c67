//! `macrpo doctor`: the kernels' instruction set, what the Python side of this machine has, and
//! what is missing with the fix.
//! The trainer does not link Python; the env worker reports on its interpreter (`--doctor`).

use anyhow::Result;

/// Simulator packages the scenarios use, by the PyPI name, with what needs each.
const PACKAGES: &[(&str, &str)] = &[
    ("pettingzoo", "PettingZoo envs (multiwalker, pursuit)"),
    ("Box2D", "multiwalker"),
    ("mpe2", "MPE envs (simple_spread)"),
    ("gymnasium", "every Python env"),
    ("numpy", "every Python env"),
    ("highway-env", "highway-env scenarios"),
    ("eclipse-sumo", "SUMO scenarios"),
    ("libsumo", "SUMO scenarios"),
    ("sumolib", "SUMO scenarios"),
    ("mcap", "the recording tests"),
    ("foxglove-sdk", "the recording tests"),
];

/// Prints the report; returns the exit code (0: nothing missing, 1: something is).
pub fn run() -> Result<i32> {
    let mut problems = Vec::new();
    let here: Vec<&str> = macrpo_core::fused::isa::InstructionSet::available().iter().map(|i| i.name()).collect();
    match macrpo_core::fused::isa::selected() {
        Ok(isa) => crate::outln!("kernels:     {isa} (this CPU runs {}; MACRPO_ISA forces one)", here.join(", ")),
        Err(e) => {
            crate::outln!("kernels:     {e}");
            problems.push("MACRPO_ISA".to_string());
        }
    }
    let venv = match macrpo_python::locate::find_venv() {
        Ok(v) => {
            let how = if std::env::var_os("VIRTUAL_ENV").is_some_and(|v| !v.is_empty()) {
                "from VIRTUAL_ENV"
            } else {
                "found above the current directory or this program"
            };
            crate::outln!("venv:        {} ({how})", v.display());
            Some(v)
        }
        Err(e) => {
            crate::outln!("venv:        missing: {e}");
            problems.push("venv".to_string());
            None
        }
    };
    let worker = match macrpo_python::locate::find_worker() {
        Ok(w) => {
            crate::outln!("env worker:  {}", w.display());
            Some(w)
        }
        Err(e) => {
            crate::outln!("env worker:  missing: {e}");
            problems.push("env worker".to_string());
            None
        }
    };
    if let (Some(venv), Some(worker)) = (&venv, &worker) {
        let out = std::process::Command::new(worker).arg("--venv").arg(venv).arg("--doctor").output()?;
        if !out.status.success() {
            crate::outln!(
                "python:      the env worker cannot start Python: {}",
                String::from_utf8_lossy(&out.stderr).trim()
            );
            problems.push("python".into());
        } else {
            let r: serde_json::Value = serde_json::from_slice(&out.stdout)?;
            let text = |k: &str| r[k].as_str().unwrap_or("?").to_string();
            crate::outln!(
                "python:      {} (sys.prefix {}, base {})",
                text("python"),
                text("prefix"),
                text("base_prefix")
            );
            if text("prefix") == text("base_prefix") {
                crate::outln!("             warning: the interpreter does not see the venv; rebuild the worker");
                problems.push("venv not active".into());
            }
            for (name, what) in PACKAGES {
                match r["packages"][name].as_str() {
                    Some(v) => crate::outln!("  {name:<14} {v:<10} {what}"),
                    None => {
                        crate::outln!("  {name:<14} {:<10} {what}: run scripts/setup-python.sh", "missing");
                        problems.push(name.to_string());
                    }
                }
            }
            match r["sumo_home"].as_str() {
                Some(h) => crate::outln!("SUMO_HOME:   {h}"),
                None => crate::outln!("SUMO_HOME:   not set and no `sumo` package (SUMO scenarios need eclipse-sumo)"),
            }
            let missing: Vec<&str> = ["X11", "Xext", "Xrender", "GL"]
                .into_iter()
                .filter(|l| r["libraries"][*l].as_str().is_none())
                .collect();
            if missing.is_empty() {
                crate::outln!("SUMO's system libraries: libX11 libXext libXrender libGL present");
            } else {
                crate::outln!(
                    "SUMO's system libraries: missing {}; install: apt install libx11-6 libxext6 libxrender1 libgl1",
                    missing.iter().map(|l| format!("lib{l}")).collect::<Vec<_>>().join(" ")
                );
                problems.push("system libraries".into());
            }
        }
    }
    if problems.is_empty() {
        crate::outln!("ok: everything the Python envs need is here");
        Ok(0)
    } else {
        crate::outln!("missing: {}", problems.join(", "));
        Ok(1)
    }
}
