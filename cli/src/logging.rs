//! Where the library crates' log records go: `macrpo` writes them to standard error, in the
//! same form as its own messages (`warning: ...`, `error: ...`). The libraries only call the
//! `log` macros, so a program embedding them chooses its own logger.
//!
//! The level is `RUST_LOG` (`error`, `warn`, `info`, `debug`, `trace` or `off`; default `warn`;
//! [`level`]). The libraries' warnings say what a run survived: a restarted env worker, a
//! discarded episode, a reset tried again, a scene that could not be drawn.

use log::{Level, LevelFilter, Log, Metadata, Record};

/// The logger: one line on standard error per record.
#[derive(Debug)]
struct Stderr;

impl Log for Stderr {
    fn enabled(&self, metadata: &Metadata<'_>) -> bool {
        metadata.level() <= log::max_level()
    }

    fn log(&self, record: &Record<'_>) {
        if !self.enabled(record.metadata()) {
            return;
        }
        match record.level() {
            Level::Error => eprintln!("error: {}", record.args()),
            Level::Warn => eprintln!("warning: {}", record.args()),
            Level::Info => eprintln!("{}", record.args()),
            Level::Debug | Level::Trace => eprintln!("{}: {}: {}", record.level(), record.target(), record.args()),
        }
    }

    fn flush(&self) {}
}

/// The level `RUST_LOG` names (`None`: unset or empty), or the reason it names none. A value
/// written for `env_logger` (`info,macrpo_env=debug`) gives the most verbose of its levels:
/// the records are few, so they are not told apart by crate.
pub fn level(value: Option<&str>) -> Result<LevelFilter, String> {
    let Some(v) = value.map(str::trim).filter(|v| !v.is_empty()) else { return Ok(LevelFilter::Warn) };
    let levels = v.split(',').map(|d| d.rsplit('=').next().unwrap_or("").trim().parse::<LevelFilter>());
    match levels.collect::<Result<Vec<_>, _>>() {
        Ok(levels) => Ok(levels.into_iter().max().unwrap_or(LevelFilter::Warn)),
        Err(_) => Err(format!("RUST_LOG={v:?} is no log level; use error, warn, info, debug, trace or off")),
    }
}

/// Installs the logger at `RUST_LOG`'s level; an unusable value is an error. Called once, first
/// thing in `main`; a second call changes nothing.
pub fn init() -> Result<(), String> {
    let filter = level(std::env::var("RUST_LOG").ok().as_deref())?;
    if log::set_logger(&Stderr).is_ok() {
        log::set_max_level(filter);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rust_log_names_the_level() {
        assert_eq!(level(None), Ok(LevelFilter::Warn));
        assert_eq!(level(Some(" ")), Ok(LevelFilter::Warn));
        assert_eq!(level(Some("debug")), Ok(LevelFilter::Debug));
        assert_eq!(level(Some("OFF")), Ok(LevelFilter::Off));
        assert_eq!(level(Some("info,macrpo_env=debug")), Ok(LevelFilter::Debug));
        assert_eq!(level(Some("macrpo_python=error")), Ok(LevelFilter::Error));
        assert!(level(Some("info,macrpo_env=chatty")).is_err());
        let e = level(Some("loud")).unwrap_err();
        assert!(e.contains("RUST_LOG=\"loud\"") && e.contains("warn, info"), "{e}");
    }
}
