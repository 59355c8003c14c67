//! ARCHITECTURE.md's "Adding a simulator" checklist, followed to the letter: a copy of the
//! repository gets the toy Python-hosted kind of `tests/fixtures/toy-kind/` (a crate, its
//! Python adapter and a scenario) and exactly the edits the checklist names. The copy must then
//! build, regenerate and pass its schema checks, run the new conformance case, and train the
//! toy scenario for one iteration; and git must report no changed file that the checklist
//! does not name.
//!
//! The copy builds in a target directory of hard links to this one's (`target/debug`), so only
//! the workspace's own crates compile again.
#![allow(clippy::unwrap_used, clippy::expect_used)] // helpers of a test crate panic on failure by design

mod common;

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;

/// One edit of a file that the checklist names: `insert` goes right after `anchor`, which must
/// occur exactly once.
struct Edit {
    file: &'static str,
    anchor: &'static str,
    insert: &'static str,
}

/// The checklist's one-line edits for the toy kind (steps 1, 5 and 6; steps 2 to 4 are the
/// crate; `members` and `default-members`, and the conformance case, are below).
const EDITS: &[Edit] = &[
    Edit {
        file: "Cargo.toml",
        anchor: r#"macrpo-highway = { path = "adapters/highway" }"#,
        insert: "\nmacrpo-toy = { path = \"adapters/toy\" }",
    },
    Edit { file: "cli/Cargo.toml", anchor: "macrpo-highway.workspace = true", insert: "\nmacrpo-toy.workspace = true" },
    Edit {
        file: "cli/src/envs.rs",
        anchor: "    Kind::of::<macrpo_highway::HighwayKind>(),",
        insert: "\n    Kind::of::<macrpo_toy::ToyKind>(),",
    },
    Edit {
        file: "tests/Cargo.toml",
        anchor: "macrpo-highway.workspace = true",
        insert: "\nmacrpo-toy.workspace = true",
    },
];

/// The conformance case the checklist's step 6 adds.
const CONFORMANCE_CASE: &str = r#"
/// The toy kind: two walkers, truncated together after 10 steps.
#[test]
fn toy_conforms() {
    let s = common::scenario_with("toy.toml", &[]);
    let config = s.env.config::<macrpo_toy::ToyKind>().unwrap().clone();
    let hosted = macrpo_toy::ToyKind::hosted(&config).unwrap();
    let make = || Box::new(WorkerPool::new(hosted.clone(), 1).unwrap().make(0).unwrap()) as Box<dyn MultiAgentEnv>;
    let ep = conformance(&make, 100);
    assert_eq!(ep.steps.len(), 10);
}
"#;

fn run(cmd: &mut Command, what: &str) -> String {
    let out = cmd.output().unwrap_or_else(|e| panic!("{what}: {e}"));
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "{what} failed:\n{text}");
    text
}

fn git(dir: &Path, args: &[&str]) -> String {
    run(
        Command::new("git")
            .args([
                "-c",
                "user.name=checklist",
                "-c",
                "user.email=checklist@localhost",
                "-c",
                "core.hooksPath=/dev/null",
            ])
            .args(args)
            .current_dir(dir),
        &format!("git {}", args.join(" ")),
    )
}

/// Copies the repository's files (tracked and not ignored) into `to`, as a fresh git repository.
fn copy_repository(from: &Path, to: &Path) {
    let listed = git(from, &["ls-files", "-z", "--cached", "--others", "--exclude-standard"]);
    for rel in listed.split('\0').filter(|p| !p.is_empty()) {
        let src = from.join(rel);
        if !src.is_file() {
            continue; // deleted in the working tree
        }
        let dst = to.join(rel);
        std::fs::create_dir_all(dst.parent().unwrap()).unwrap();
        std::fs::copy(&src, &dst).unwrap_or_else(|e| panic!("copying {}: {e}", src.display()));
    }
    git(to, &["init", "-q"]);
    git(to, &["add", "-A"]);
    git(to, &["commit", "-q", "-m", "the repository"]);
}

/// Copies the fixture's files into the repository copy, at the same relative paths.
fn copy_fixture(dir: &Path, rel: &Path, to: &Path) -> Vec<String> {
    let mut added = Vec::new();
    for entry in std::fs::read_dir(dir.join(rel)).unwrap() {
        let entry = entry.unwrap();
        let rel = rel.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            added.extend(copy_fixture(dir, &rel, to));
        } else if rel != Path::new("README.md") {
            std::fs::create_dir_all(to.join(&rel).parent().unwrap()).unwrap();
            std::fs::copy(dir.join(&rel), to.join(&rel)).unwrap();
            added.push(rel.to_string_lossy().into_owned());
        }
    }
    added
}

fn apply(copy: &Path, edit: &Edit) {
    let path = copy.join(edit.file);
    let text = std::fs::read_to_string(&path).unwrap();
    assert_eq!(
        text.matches(edit.anchor).count(),
        1,
        "{}: the anchor `{}` is not there exactly once",
        edit.file,
        edit.anchor
    );
    std::fs::write(&path, text.replacen(edit.anchor, &format!("{}{}", edit.anchor, edit.insert), 1)).unwrap();
}

/// A target directory whose files are hard links to `target/debug`'s (copies where links
/// cannot be made): the dependencies are fresh there, and cargo writes new files rather than
/// into old ones.
fn linked_target(repo: &Path, to: &Path) -> PathBuf {
    let target = to.join("target");
    std::fs::create_dir_all(&target).unwrap();
    let linked = Command::new("cp").arg("-al").arg(repo.join("target/debug")).arg(&target).status();
    if !linked.is_ok_and(|s| s.success()) {
        // Another file system than the repository's: a plain copy (slower, the same result).
        let _ = std::fs::remove_dir_all(target.join("debug"));
        run(Command::new("cp").arg("-a").arg(repo.join("target/debug")).arg(&target), "cp -a target/debug");
    }
    let _ = std::fs::remove_file(target.join("debug/.cargo-lock"));
    target
}

/// The file paths that ARCHITECTURE.md's "Adding a simulator" section names.
fn checklist_paths(repo: &Path) -> String {
    let text = std::fs::read_to_string(repo.join("ARCHITECTURE.md")).unwrap();
    let start = text.find("## Adding a simulator").expect("ARCHITECTURE.md has the checklist");
    let end = text[start + 3..].find("\n## ").map_or(text.len(), |e| start + 3 + e);
    text[start..end].to_string()
}

#[test]
fn a_python_hosted_kind_needs_only_what_the_checklist_names() {
    let repo = common::repo();
    // Inside target/, on the file system of target/debug, whose files the copy links to.
    let tmp = tempfile::tempdir_in(repo.join("target")).unwrap();
    let copy = tmp.path().join("repo");
    copy_repository(repo, &copy);
    let added = copy_fixture(&repo.join("tests/fixtures/toy-kind"), Path::new(""), &copy);

    // Step 1: the crate joins `members`, `default-members` and the workspace dependencies.
    let members = std::fs::read_to_string(copy.join("Cargo.toml")).unwrap();
    let members = members
        .replace(r#""adapters/highway", "cli", "tests"]"#, r#""adapters/highway", "adapters/toy", "cli", "tests"]"#);
    assert_eq!(members.matches("\"adapters/toy\"").count(), 2, "members and default-members");
    std::fs::write(copy.join("Cargo.toml"), members).unwrap();
    for edit in EDITS {
        apply(&copy, edit);
    }
    // Step 6: the conformance case.
    let conformance = copy.join("tests/conformance.rs");
    let mut text = std::fs::read_to_string(&conformance).unwrap();
    text.push_str(CONFORMANCE_CASE);
    std::fs::write(&conformance, text).unwrap();

    let target = linked_target(repo, tmp.path());
    std::os::unix::fs::symlink(repo.join(".venv"), copy.join(".venv")).unwrap();
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let worker = repo.join("target/debug/macrpo-env-worker");
    assert!(worker.is_file(), "build the env worker first (cargo build -p macrpo-env-worker)");
    let cargo_in_copy = |args: &[&str]| {
        let mut c = Command::new(&cargo);
        c.args(args)
            .current_dir(&copy)
            .env("CARGO_TARGET_DIR", &target)
            .env("MACRPO_ENV_WORKER", &worker)
            .env_remove("RUSTC_WRAPPER");
        run(&mut c, &format!("cargo {} in the copy", args.join(" ")))
    };
    cargo_in_copy(&["build", "--offline", "-p", "macrpo"]);
    // Step 5: the committed schema regenerated; then the schema tests and the new conformance case.
    let macrpo = target.join("debug/macrpo");
    run(
        Command::new(&macrpo)
            .args(["scenario", "schema", "--out", "scenarios/scenario.schema.json"])
            .current_dir(&copy),
        "macrpo scenario schema",
    );
    cargo_in_copy(&["test", "--offline", "-p", "macrpo", "--test", "scenario_schema"]);
    let out = cargo_in_copy(&["test", "--offline", "-p", "macrpo-tests", "--test", "conformance", "toy_conforms"]);
    assert!(out.contains("test toy_conforms ... ok"), "{out}");

    // The toy scenario trains one iteration.
    let run_dir = tmp.path().join("run");
    let out = run(
        Command::new(&macrpo)
            .args(["train", "scenarios/toy.toml", "--out"])
            .arg(&run_dir)
            .current_dir(&copy)
            .env("MACRPO_ENV_WORKER", &worker),
        "macrpo train scenarios/toy.toml",
    );
    let rows = common::metrics(&run_dir);
    assert_eq!(rows.len(), 1, "one iteration: {out}");
    assert!(run_dir.join("checkpoints/iter-000001.safetensors").is_file(), "{out}");
    let eval = std::fs::read_to_string(run_dir.join("eval_metrics.csv")).unwrap();
    assert!(eval.contains(",distance,"), "the adapter's episode metric is recorded: {eval}");

    // What changed: the new files, and modified files the checklist names, nothing else.
    let status = git(&copy, &["status", "--porcelain", "--untracked-files=all"]);
    let mut modified = BTreeSet::new();
    let mut new = BTreeSet::new();
    for line in status.lines() {
        let (code, path) = line.split_at(3);
        match code.trim() {
            "M" => modified.insert(path.to_string()),
            "??" => new.insert(path.to_string()),
            other => panic!("unexpected git status `{other}` of {path}"),
        };
    }
    new.remove(".venv");
    assert_eq!(new, added.iter().cloned().collect::<BTreeSet<_>>(), "new files other than the fixture's");
    let named = checklist_paths(repo);
    for path in &modified {
        // Named as a path of its own: in backticks, or as an argument inside a command in them.
        let named_here = named.contains(&format!("`{path}`")) || named.contains(&format!(" {path}`"));
        assert!(named_here, "{path} changed, and the checklist does not name it");
    }
    let expected: BTreeSet<String> = [
        "Cargo.toml",
        "Cargo.lock",
        "cli/Cargo.toml",
        "cli/src/envs.rs",
        "scenarios/scenario.schema.json",
        "tests/Cargo.toml",
        "tests/conformance.rs",
    ]
    .into_iter()
    .map(String::from)
    .collect();
    assert_eq!(modified, expected);
}
