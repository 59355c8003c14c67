//! Fuzzing the two readers of user files: the scenario parser and the checkpoint loader, under
//! inputs mutated from real ones (every shipped scenario, a checkpoint of a real run). Neither
//! may panic, and every error must name the file and a field, a line or a byte range.
//!
//! `MACRPO_FUZZ_CASES` sets the cases per reader (2,000 here; `scripts/fuzz.sh` runs 20,000).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use macrpo::scenario;
use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use std::path::{Path, PathBuf};

fn cases() -> u32 {
    std::env::var("MACRPO_FUZZ_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(2_000)
}

fn runner() -> TestRunner {
    // No regression files in the source tree; a failure prints its minimal input.
    TestRunner::new(Config { cases: cases(), failure_persistence: None, ..Config::default() })
}

/// Pieces of TOML (and of JSON, for checkpoint headers) that make mutations interesting.
const TOKENS: &[&str] = &[
    "=",
    "[",
    "]",
    "[[",
    "]]",
    "{",
    "}",
    ",",
    "\"",
    "'",
    "\n",
    ".",
    "-",
    "0",
    "-1",
    "1e999",
    "nan",
    "inf",
    "-inf",
    "true",
    "18446744073709551616",
    "\"\"",
    "[[curriculum]]\nname = \"x\"\nset = { \"env.x.y\" = 1 }\n",
    "[run]\n",
    "envs = 0\n",
    "kind = \"sumo\"\n",
    "kind = \"highway\"\n",
    "kind = \"nope\"\n",
    "[env.pettingzoo]\n",
    "\u{0}",
    "é",
    "\\u0000",
    "null",
    ":",
    "\"format\":",
    "\"iteration\":",
    "99999999999",
    "[]",
    "{}",
    "[env.sumo.vehicles]\nmax_agents = 3\n",
    "share = 1.5\n",
    "shield_gap = -1\n",
    "[[env.sumo.demand.flows]]\nid = \"f\"\nfrom = \"a\"\nto = \"b\"\n",
    "vehicles_per_hour = 1e9\n",
    "warmup = 1e9\n",
    "[env.sumo.parameters.demand]\nrange = [2, 1]\n",
    "ids = [\"\"]\n",
    "observation = []\n",
    "sumo_args = [\"--begin\", \"5\"]\n",
    "[env.highway.config.observation.observation_config]\n",
    "vehicles_count = 0\n",
    "features = []\n",
    "controlled_vehicles = 2\n",
    "duration = -1\n",
];

#[derive(Debug, Clone)]
enum Mutation {
    /// Overwrite the byte at (position mod length).
    Byte(usize, u8),
    /// Delete up to `len` bytes from a position.
    Delete(usize, usize),
    /// Insert a token at a position.
    Insert(usize, usize),
    /// Cut the input at a position.
    Truncate(usize),
    /// Repeat a line of the input after itself.
    DuplicateLine(usize),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        (any::<usize>(), any::<u8>()).prop_map(|(p, b)| Mutation::Byte(p, b)),
        (any::<usize>(), 1usize..40).prop_map(|(p, n)| Mutation::Delete(p, n)),
        (any::<usize>(), 0..TOKENS.len()).prop_map(|(p, t)| Mutation::Insert(p, t)),
        any::<usize>().prop_map(Mutation::Truncate),
        any::<usize>().prop_map(Mutation::DuplicateLine),
    ]
}

/// `input` with `mutations` applied; positions are taken modulo the range `within` of it (the
/// part worth mutating) clamped to its current length.
fn mutate(input: &[u8], mutations: &[Mutation], within: std::ops::Range<usize>) -> Vec<u8> {
    let mut out = input.to_vec();
    for m in mutations {
        let (lo, hi) = (within.start.min(out.len()), within.end.min(out.len()));
        let at = |p: usize| if hi > lo { lo + p % (hi - lo) } else { lo };
        match *m {
            Mutation::Byte(p, b) if hi > lo => out[at(p)] = b,
            Mutation::Byte(..) => {}
            Mutation::Delete(p, n) => {
                let a = at(p);
                out.drain(a..(a + n).min(out.len()));
            }
            Mutation::Insert(p, t) => {
                let a = at(p);
                out.splice(a..a, TOKENS[t].bytes());
            }
            Mutation::Truncate(p) => out.truncate(at(p)),
            Mutation::DuplicateLine(p) => {
                let a = at(p);
                let start = out[..a].iter().rposition(|b| *b == b'\n').map_or(0, |i| i + 1);
                let end = out[a..].iter().position(|b| *b == b'\n').map_or(out.len(), |i| a + i + 1);
                let line = out[start..end].to_vec();
                out.splice(end..end, line);
            }
        }
    }
    out
}

/// Every shipped scenario, and a resolved one with a curriculum (every field written out).
fn scenario_seeds() -> Vec<(PathBuf, String)> {
    let dir = common::repo().join("scenarios");
    let mut seeds: Vec<(PathBuf, String)> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .map(|p| {
            let text = std::fs::read_to_string(&p).unwrap();
            (p, text)
        })
        .collect();
    seeds.sort();
    assert!(seeds.len() >= 8, "the shipped scenarios were not found");
    let staged = format!(
        "{}[[curriculum]]\nname = \"a\"\npromote = {{ after_iterations = 1 }}\n[[curriculum]]\nname = \"b\"\n\
         set = {{ \"env.navigation.max_steps\" = 10 }}\n",
        common::tiny(&[]).to_toml()
    );
    seeds.push((dir.join("resolved-with-stages.toml"), staged));
    seeds
}

/// The byte range of `text`'s `[env.TABLE...]` tables: from the first to the next table header
/// outside `[env`.
fn env_section(text: &str, table: &str) -> std::ops::Range<usize> {
    let start = text.find(&format!("[env.{table}")).unwrap_or(0);
    let end = text[start..]
        .match_indices("\n[")
        .find(|(at, _)| !text[start + at + 1..].starts_with("[env") && !text[start + at + 1..].starts_with("[[env"))
        .map_or(text.len(), |(at, _)| start + at + 1);
    start..end
}

/// Mutations of `seeds` within `range_of(text)`: no panic, and every error names the file and
/// a line or a field. Returns the errors.
fn fuzz_scenarios(seeds: &[(PathBuf, String)], range_of: impl Fn(&str) -> std::ops::Range<usize>) -> usize {
    let strategy = (0..seeds.len(), proptest::collection::vec(mutation(), 1..5));
    let errors = std::cell::Cell::new(0usize);
    runner()
        .run(&strategy, |(k, mutations)| {
            let (path, text) = &seeds[k];
            let bytes = mutate(text.as_bytes(), &mutations, range_of(text));
            // The parser reads text: invalid UTF-8 is the loader's error (`scenario::load`).
            let text = String::from_utf8_lossy(&bytes);
            if let Err(e) = scenario::parse(path, &text) {
                errors.set(errors.get() + 1);
                prop_assert_eq!(&e.file, path, "the error names another file: {}", e);
                prop_assert!(e.line > 0 || !e.field.is_empty(), "the error names no line or field: {}", e);
                prop_assert!(!e.message.trim().is_empty(), "an empty message: {}", e);
            }
            Ok(())
        })
        .unwrap();
    errors.get()
}

#[test]
fn the_scenario_parser_never_panics_and_every_error_is_located() {
    let errors = fuzz_scenarios(&scenario_seeds(), |text| 0..text.len());
    eprintln!("scenario parser: {} mutated inputs, {errors} errors, no panic", cases());
    // The mutations must reach the parser's error paths, not only its happy one.
    assert!(errors > cases() as usize / 2, "only {errors} of {} mutated scenarios were errors", cases());
}

/// The seeds of one kind: every shipped scenario (benchmark networks included) whose `[env]`
/// is `kind`.
fn kind_seeds(kind: &str) -> Vec<(PathBuf, String)> {
    let dir = common::repo().join("scenarios");
    let mut files: Vec<PathBuf> = Vec::new();
    for d in [dir.clone(), dir.join("benchmark")] {
        files.extend(std::fs::read_dir(&d).unwrap().map(|e| e.unwrap().path()));
    }
    let mut seeds: Vec<(PathBuf, String)> = files
        .into_iter()
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .map(|p| (p.clone(), std::fs::read_to_string(&p).unwrap()))
        .filter(|(_, t)| t.contains(&format!("kind = \"{kind}\"")))
        .collect();
    seeds.sort();
    seeds
}

/// The SUMO tables alone, mutated: the settings a traffic engineer writes most.
#[test]
fn the_sumo_tables_mutated_never_panic_and_every_error_is_located() {
    let seeds = kind_seeds("sumo");
    assert!(seeds.len() >= 10, "{} SUMO scenarios found", seeds.len());
    for (path, text) in &seeds {
        let r = env_section(text, "sumo");
        let part = &text[r.clone()];
        let ok = part.starts_with("[env.sumo") && !part.contains("\n[algorithm]") && !part.contains("\n[run]");
        assert!(ok, "{}: {r:?} is not the [env.sumo] tables", path.display());
    }
    let errors = fuzz_scenarios(&seeds, |text| env_section(text, "sumo"));
    eprintln!("[env.sumo] tables: {} mutated inputs, {errors} errors, no panic", cases());
    assert!(errors > cases() as usize / 3, "only {errors} of {} mutated SUMO tables were errors", cases());
}

/// The highway-env tables alone, mutated (highway-env's own `config` is free-form: what the
/// adapter checks of it must hold).
#[test]
fn the_highway_tables_mutated_never_panic_and_every_error_is_located() {
    let seeds = kind_seeds("highway");
    assert!(!seeds.is_empty());
    let errors = fuzz_scenarios(&seeds, |text| env_section(text, "highway"));
    eprintln!("[env.highway] tables: {} mutated inputs, {errors} errors, no panic", cases());
    assert!(errors > cases() as usize / 3, "only {errors} of {} mutated highway tables were errors", cases());
}

/// A real checkpoint: a tiny navigation run's first, as bytes, with records (the `U8` tensors
/// of format 4) as a run keeps them.
fn checkpoint_seed(dir: &Path) -> (macrpo::scenario::Scenario, Vec<u8>) {
    let s = common::tiny(&[]);
    let mut trainer = macrpo::run::trainer_for(&s).unwrap();
    trainer.records.insert("metrics.csv".into(), "iteration,env_steps\n1,40\n".into());
    trainer.records.insert("eval_metrics.csv".into(), "iteration,name,mean,episodes\n".into());
    let path = dir.join("seed.safetensors");
    trainer.save(&path, &s.to_toml()).unwrap();
    (s, std::fs::read(&path).unwrap())
}

#[test]
fn the_checkpoint_loader_never_panics_and_every_error_is_located() {
    let tmp = tempfile::tempdir().unwrap();
    let (s, seed) = checkpoint_seed(tmp.path());
    let header_end = 8 + u64::from_le_bytes(seed[..8].try_into().unwrap()) as usize;
    let trainer = std::cell::RefCell::new(macrpo::run::trainer_for(&s).unwrap());
    let path = tmp.path().join("mutated.safetensors");
    let shown = path.display().to_string();
    // Most mutations hit the 8-byte length and the JSON header; some the tensor data.
    let strategy = (proptest::collection::vec(mutation(), 1..4), prop::bool::weighted(0.8));
    let errors = std::cell::Cell::new(0usize);
    runner()
        .run(&strategy, |(mutations, in_header)| {
            let within = if in_header { 0..header_end } else { header_end..seed.len() };
            std::fs::write(&path, mutate(&seed, &mutations, within)).unwrap();
            let located = |e: &str| {
                e.contains(&shown)
                    && ["header", "metadata `macrpo`", "tensor `", "bytes "].iter().any(|part| e.contains(part))
            };
            match macrpo_core::checkpoint::load(&path) {
                Err(e) => {
                    errors.set(errors.get() + 1);
                    let e = e.to_string();
                    prop_assert!(located(&e), "an error that names no file part: {}", e);
                }
                // What loads must restore or fail cleanly, naming what does not fit.
                Ok(loaded) => {
                    // As `eval` and `record` load it (the networks from its own shapes), then
                    // as `train --resume` does.
                    let standalone = macrpo_core::checkpoint::stored_plan(&loaded, &s.algorithm).and_then(|plan| {
                        plan.map_or(Ok(()), |p| {
                            macrpo_core::checkpoint::load_learner(&loaded, &s.algorithm, 1, &p).map(|_| ())
                        })
                    });
                    if let Err(e) = standalone {
                        let e = e.to_string();
                        prop_assert!(located(&e), "a load_learner error that names no file part: {}", e);
                    }
                    if let Err(e) = trainer.borrow_mut().restore(&loaded) {
                        errors.set(errors.get() + 1);
                        let e = e.to_string();
                        prop_assert!(located(&e), "a restore error that names no file part: {}", e);
                    }
                }
            }
            Ok(())
        })
        .unwrap();
    eprintln!("checkpoint loader: {} mutated inputs, {} errors, no panic", cases(), errors.get());
    assert!(
        errors.get() > cases() as usize / 2,
        "only {} of {} mutated checkpoints were errors",
        errors.get(),
        cases()
    );
}
