//! Subnormal floats flushed to zero on every thread that computes (PyTorch's
//! `torch.set_flush_denormal(True)`): FTZ (results) and DAZ (inputs) in x86's MXCSR.
//!
//! As networks train, saturated gates, tiny gradients and Adam moments and peaked softmaxes
//! produce subnormal numbers (below 1.2e-38 in magnitude), and every operation on one takes a
//! slow microcode path: on this project's navigation run the update slowed from 12 s to 31 s
//! by iteration 84. Flushing them changes results only below f32's normal range.
//!
//! Where they arise ([`count_subnormals`], [`crate::ppo::Learner::subnormal_census`], `macrpo
//! bench --from RUN --subnormals`): on a trained navigation checkpoint nearly all are the
//! critic's, whose LSTM saturates: its gate gradients, its cell-state gradients, and Adam's
//! first moments of weights whose gradient has stayed exactly zero (m shrinks by 0.9 a step
//! and spends about 150 steps in the subnormal range before it reaches zero).
//!
//! The flags are per thread. [`flush_subnormals`] sets them on the calling thread; the CLI
//! calls it first thing in `main` and in the start handler of every thread pool it builds,
//! and the learner's pool does so too. `MACRPO_KEEP_SUBNORMALS=1` leaves them off (to
//! measure what they cost).

/// The environment variable that keeps subnormal numbers: `1` or `true` keeps them, `0`,
/// `false` or unset flushes them.
pub const KEEP_SUBNORMALS_ENV: &str = "MACRPO_KEEP_SUBNORMALS";

/// What a value of [`KEEP_SUBNORMALS_ENV`] says (`None`: unset); any value but `1`, `true`,
/// `0`, `false` (any case) or empty is an error, so that `=no` or `=off` do not mean "keep".
pub fn parse_keep_subnormals(value: Option<&str>) -> crate::Result<bool> {
    match value.map(|v| v.trim().to_ascii_lowercase()).as_deref() {
        None | Some("" | "0" | "false") => Ok(false),
        Some("1" | "true") => Ok(true),
        Some(other) => Err(crate::CoreError::Environment(format!(
            "{KEEP_SUBNORMALS_ENV}={other}: takes 1 or true (keep subnormal floats, for measuring) or 0 or false \
             (flush them, the default)"
        ))),
    }
}

/// Whether [`KEEP_SUBNORMALS_ENV`] asks to keep subnormal numbers; an error for a value it
/// does not take (the CLI refuses it before anything runs; [`keep_subnormals`] then flushes).
pub fn keep_subnormals_setting() -> crate::Result<bool> {
    let value = std::env::var_os(KEEP_SUBNORMALS_ENV).map(|v| v.to_string_lossy().into_owned());
    parse_keep_subnormals(value.as_deref())
}

/// Whether [`KEEP_SUBNORMALS_ENV`] asks to keep subnormal numbers (a value it does not take
/// keeps nothing: see [`keep_subnormals_setting`]).
pub fn keep_subnormals() -> bool {
    keep_subnormals_setting().unwrap_or(false)
}

/// Sets flush-to-zero and denormals-are-zero on the calling thread (unless
/// [`keep_subnormals`]); true when they are now set. Other architectures: false.
pub fn flush_subnormals() -> bool {
    if keep_subnormals() {
        return false;
    }
    set_ftz_daz()
}

/// Whether the calling thread flushes subnormals now.
pub fn flushing_subnormals() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        mxcsr() & FTZ_DAZ == FTZ_DAZ
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Subnormal numbers in `x`: nonzero and smaller in magnitude than f32's smallest normal
/// number (1.18e-38). A thread that flushes them ([`flush_subnormals`]) never makes one, so
/// count them with `MACRPO_KEEP_SUBNORMALS=1` to see where they would arise.
pub fn count_subnormals(x: &[f32]) -> usize {
    x.iter().filter(|v| v.is_subnormal()).count()
}

/// One buffer of a subnormal census ([`crate::ppo::Learner::subnormal_census`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Census {
    /// The network: `critic` or `actor <group>`.
    pub net: String,
    /// What the buffer holds, e.g. `Adam v lstm.weight_hh_l0` or `cell states`.
    pub buffer: String,
    /// Its subnormal numbers.
    pub subnormal: usize,
    /// Its numbers.
    pub total: usize,
}

#[cfg(target_arch = "x86_64")]
const FTZ_DAZ: u32 = (1 << 15) | (1 << 6);

#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code, deprecated)]
fn mxcsr() -> u32 {
    // SAFETY: reading MXCSR has no effect; SSE is part of x86_64.
    unsafe { std::arch::x86_64::_mm_getcsr() }
}

#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code, deprecated)]
fn set_ftz_daz() -> bool {
    // SAFETY: only the FTZ and DAZ bits change; rounding, exception masks and flags stay. The
    // Rust docs call changing MXCSR undefined behaviour because the compiler assumes the
    // default float environment: with FTZ/DAZ the only difference is that subnormal inputs and
    // results read as zero, which is the intent (as with PyTorch's set_flush_denormal).
    unsafe { std::arch::x86_64::_mm_setcsr(mxcsr() | FTZ_DAZ) };
    true
}

#[cfg(not(target_arch = "x86_64"))]
fn set_ftz_daz() -> bool {
    false
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keep_subnormals_takes_one_true_zero_false_and_refuses_the_rest() {
        for (value, keep) in [(None, false), (Some(""), false), (Some("0"), false), (Some("FALSE"), false)] {
            assert_eq!(parse_keep_subnormals(value).unwrap(), keep, "{value:?}");
        }
        for value in ["1", "true", "True"] {
            assert!(parse_keep_subnormals(Some(value)).unwrap(), "{value}");
        }
        for value in ["no", "off", "2", "yes"] {
            let e = parse_keep_subnormals(Some(value)).unwrap_err().to_string();
            assert!(e.contains(&format!("MACRPO_KEEP_SUBNORMALS={value}: takes 1 or true")), "{e}");
        }
    }

    #[test]
    fn subnormals_are_counted_by_magnitude() {
        // f32::MIN_POSITIVE (1.18e-38) is the smallest normal number; 1e-40 and -1e-39 lie below.
        let x = [1e-40f32, 0.0, 1.0, -1e-39, f32::MIN_POSITIVE, -f32::MIN_POSITIVE / 2.0, f32::NAN];
        assert_eq!(count_subnormals(&x), 3);
    }

    #[test]
    fn a_flushing_thread_reads_subnormals_as_zero() {
        // On a new thread: the test harness's threads keep their own flags.
        std::thread::spawn(|| {
            let tiny = std::hint::black_box(1e-40f32);
            assert!(tiny > 0.0 && !tiny.is_normal(), "1e-40 is subnormal");
            if keep_subnormals() {
                return;
            }
            assert!(flush_subnormals() && flushing_subnormals());
            // DAZ: a subnormal input reads as zero; FTZ: a subnormal result is zero.
            assert_eq!(std::hint::black_box(tiny) * 1.0, 0.0);
            assert_eq!(std::hint::black_box(1e-30f32) * std::hint::black_box(1e-10f32), 0.0);
        })
        .join()
        .unwrap();
    }
}
