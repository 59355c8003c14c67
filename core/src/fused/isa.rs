//! Which instruction set the fused kernels' own vector passes (the LSTM cell's activations,
//! state update and backward, [`super::simd`]) run on, for the whole process.
//!
//! By default the widest the CPU has: AVX-512, else AVX2 with FMA, else the
//! portable passes of [`super::math`] and `cell.rs` (plain Rust that the compiler vectorises
//! for the build's baseline target). `MACRPO_ISA` forces one of them: `portable`, `avx2` or
//! `avx512` (`auto`, empty or unset: the default). A value the CPU cannot run is refused with
//! an error naming the variable and what the CPU has, never quietly replaced.
//!
//! Why forcing exists: each path has its own rounding and its own width-dependent code (whole
//! vectors, tails), and a machine only exercises the path it detects. With the variable, one
//! machine tests every path it can run (`scripts/test.sh` runs the ISA-dependent tests once
//! per instruction set), and a run can be reproduced on the rounding of another CPU.
//!
//! The same choice compiles the loops around them ([`arch`]): the window passes, the one-step
//! inference and Adam's update run inside a function built for the chosen set, so the compiler's
//! own vectorisation of their plain loops follows it too (`portable`: the build's baseline).
//!
//! The matrix products are the `gemm` crate's: it picks its kernels (AVX-512, FMA or scalar)
//! from the CPU by itself, and offers no way to force one, so `MACRPO_ISA` does not change them.

use crate::{CoreError, Result};
use std::sync::OnceLock;

/// The environment variable that forces the instruction set.
pub const ISA_ENV: &str = "MACRPO_ISA";

/// An instruction set of the fused kernels' vector passes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InstructionSet {
    /// The portable passes (no explicit vector instructions).
    Portable,
    /// AVX2 with FMA (x86-64-v3): 8 floats a vector.
    Avx2,
    /// AVX-512 (x86-64-v4: `avx512f`, `bw`, `cd`, `dq`, `vl`): 16 floats a vector.
    Avx512,
}

impl InstructionSet {
    /// Every instruction set, widest first.
    pub const ALL: [InstructionSet; 3] = [InstructionSet::Avx512, InstructionSet::Avx2, InstructionSet::Portable];

    /// The name `MACRPO_ISA` takes: `portable`, `avx2` or `avx512`.
    pub fn name(self) -> &'static str {
        match self {
            InstructionSet::Portable => "portable",
            InstructionSet::Avx2 => "avx2",
            InstructionSet::Avx512 => "avx512",
        }
    }

    /// The CPU features it needs (pulp's `V3` and `V4` levels; `/proc/cpuinfo` names).
    fn needs(self) -> &'static str {
        match self {
            InstructionSet::Portable => "nothing",
            InstructionSet::Avx2 => "x86-64-v3 (avx2, fma, bmi1, bmi2, lzcnt)",
            InstructionSet::Avx512 => "x86-64-v4 (avx512f, avx512bw, avx512cd, avx512dq, avx512vl)",
        }
    }

    /// Whether this CPU can run it.
    pub fn runs_here(self) -> bool {
        match self {
            InstructionSet::Portable => true,
            #[cfg(target_arch = "x86_64")]
            InstructionSet::Avx2 => pulp::x86::V3::try_new().is_some(),
            #[cfg(target_arch = "x86_64")]
            InstructionSet::Avx512 => pulp::x86::V4::try_new().is_some(),
            #[cfg(not(target_arch = "x86_64"))]
            InstructionSet::Avx2 | InstructionSet::Avx512 => false,
        }
    }

    /// The instruction sets this CPU can run, widest first (`portable` always last).
    pub fn available() -> Vec<InstructionSet> {
        InstructionSet::ALL.into_iter().filter(|isa| isa.runs_here()).collect()
    }
}

impl std::fmt::Display for InstructionSet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The instruction set for a value of `MACRPO_ISA` (`None`: unset) on a CPU that can run
/// `available` (widest first): the widest for `auto`, empty or unset, else the one named.
pub fn choose(value: Option<&str>, available: &[InstructionSet]) -> Result<InstructionSet> {
    let widest = available.first().copied().unwrap_or(InstructionSet::Portable);
    let value = match value.map(str::trim) {
        None | Some("") => return Ok(widest),
        Some(v) => v,
    };
    if value.eq_ignore_ascii_case("auto") {
        return Ok(widest);
    }
    let names = || available.iter().map(|isa| isa.name()).collect::<Vec<_>>().join(", ");
    let Some(isa) = InstructionSet::ALL.into_iter().find(|isa| value.eq_ignore_ascii_case(isa.name())) else {
        return Err(CoreError::InstructionSet(format!(
            "{ISA_ENV}={value:?} names no instruction set; use one of auto, portable, avx2, avx512 (this CPU runs {})",
            names()
        )));
    };
    if !available.contains(&isa) {
        return Err(CoreError::InstructionSet(format!(
            "{ISA_ENV}={value}: this CPU lacks {} (it runs {}); unset {ISA_ENV} or choose one of those",
            isa.needs(),
            names()
        )));
    }
    Ok(isa)
}

/// The instruction set of this process: `MACRPO_ISA` read once, on the first call, and checked
/// against the CPU ([`choose`]). Every later call returns the same answer.
pub fn selected() -> Result<InstructionSet> {
    static SELECTED: OnceLock<std::result::Result<InstructionSet, String>> = OnceLock::new();
    SELECTED
        .get_or_init(|| {
            let value = std::env::var_os(ISA_ENV).map(|v| v.to_string_lossy().into_owned());
            choose(value.as_deref(), &InstructionSet::available()).map_err(|e| match e {
                CoreError::InstructionSet(m) => m,
                other => other.to_string(),
            })
        })
        .clone()
        .map_err(CoreError::InstructionSet)
}

/// The `pulp` level that runs the vectorised loops ([`pulp::Arch::dispatch`]) for the process's
/// instruction set: AVX-512 is `V4`, AVX2 `V3`, `portable` the scalar baseline. Where
/// `MACRPO_ISA` is unusable it is the widest level of the CPU: the entry points that build
/// networks ([`selected`] through `HostNet`, and the CLI) refuse such a value before anything runs.
pub fn arch() -> pulp::Arch {
    #[cfg(target_arch = "x86_64")]
    {
        let isa = selected().unwrap_or_else(|_| InstructionSet::available()[0]);
        let level = match isa {
            InstructionSet::Avx512 => pulp::x86::V4::try_new().map(pulp::Arch::V4),
            InstructionSet::Avx2 => pulp::x86::V3::try_new().map(pulp::Arch::V3),
            InstructionSet::Portable => None,
        };
        level.unwrap_or(pulp::Arch::Scalar)
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        pulp::Arch::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use InstructionSet::*;

    #[test]
    fn unset_empty_and_auto_choose_the_widest() {
        for value in [None, Some(""), Some("auto"), Some(" AUTO ")] {
            assert_eq!(choose(value, &[Avx512, Avx2, Portable]).unwrap(), Avx512, "{value:?}");
            assert_eq!(choose(value, &[Avx2, Portable]).unwrap(), Avx2, "{value:?}");
            assert_eq!(choose(value, &[Portable]).unwrap(), Portable, "{value:?}");
        }
    }

    #[test]
    fn a_named_set_is_chosen_when_the_cpu_runs_it() {
        assert_eq!(choose(Some("portable"), &[Avx512, Avx2, Portable]).unwrap(), Portable);
        assert_eq!(choose(Some("avx2"), &[Avx512, Avx2, Portable]).unwrap(), Avx2);
        assert_eq!(choose(Some("AVX512"), &[Avx512, Avx2, Portable]).unwrap(), Avx512);
    }

    #[test]
    fn a_set_the_cpu_lacks_is_refused_with_what_it_has() {
        let e = choose(Some("avx512"), &[Avx2, Portable]).unwrap_err().to_string();
        assert!(e.contains("MACRPO_ISA=avx512") && e.contains("avx512f,") && e.contains("avx2, portable"), "{e}");
        let e = choose(Some("avx2"), &[Portable]).unwrap_err().to_string();
        assert!(e.contains("lacks x86-64-v3 (avx2, fma") && e.contains("runs portable"), "{e}");
    }

    #[test]
    fn an_unknown_name_is_refused_with_the_names() {
        let e = choose(Some("sse4"), &[Avx2, Portable]).unwrap_err().to_string();
        assert!(e.contains("\"sse4\"") && e.contains("auto, portable, avx2, avx512"), "{e}");
    }

    #[test]
    fn the_cpu_always_runs_portable_and_lists_it_last() {
        let here = InstructionSet::available();
        assert_eq!(here.last(), Some(&Portable));
        // AVX-512 implies AVX2 on every CPU that has it, and `available` keeps the widest first.
        if here.contains(&Avx512) {
            assert_eq!(here, [Avx512, Avx2, Portable]);
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_loops_are_compiled_for_the_selected_set() {
        // Under `scripts/test.sh` this runs once per MACRPO_ISA the CPU has.
        let level = match arch() {
            pulp::Arch::V4(_) => Avx512,
            pulp::Arch::V3(_) => Avx2,
            _ => Portable,
        };
        assert_eq!(level, selected().unwrap());
    }
}
