//! Curriculum stages of a scenario file: promotion by iterations and by an evaluation metric,
//! each stage's env settings in force (also for eval and record of its checkpoints), the stage
//! in `metrics.csv` and the checkpoint, and a stopped run resuming in the right stage exactly.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use macrpo::run::{self, RunDir};
use macrpo::scenario::{self, Scenario};
use macrpo_native::NavigationKind;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};

const STAGES: &str = r#"
[[curriculum]]
name = "warm-up"
promote = { after_iterations = 1 }

[[curriculum]]
name = "short episodes"
set = { "env.navigation.max_steps" = 10 }
promote = { metric = "score", at_least = -1e9, window = 2 }

[[curriculum]]
name = "no self-collision"
set = { "env.navigation.count_self_collision" = false }
"#;

fn staged(extra: &str) -> Scenario {
    let base = common::tiny(&["run.iterations=4"]).to_toml();
    scenario::parse(Path::new("staged.toml"), &format!("{base}{extra}")).unwrap()
}

fn stages_of(dir: &Path) -> Vec<f64> {
    run::read_metrics(&dir.join("metrics.csv")).unwrap().iter().map(|r| r["stage"]).collect()
}

#[test]
fn stages_promote_apply_their_settings_and_survive_resume() {
    let tmp = tempfile::tempdir().unwrap();
    let s = staged(STAGES);
    let full = RunDir::create(&s, Some(&tmp.path().join("full"))).unwrap();
    run::train(&full, &AtomicBool::new(false), &mut |_, _| {}).unwrap();
    // Iteration 1 trains in stage 0, which ends after one iteration; stage 1 needs two
    // evaluations at its threshold (iterations 2 and 3); iteration 4 trains in stage 2.
    assert_eq!(stages_of(&full.path), vec![0.0, 1.0, 1.0, 2.0]);

    // The newest checkpoint is in stage 2, and eval/record use stage 2's env settings.
    let loaded = run::load_run(&full.path).unwrap();
    let settings = &loaded.scenario;
    let nav = settings.env.config::<NavigationKind>().unwrap();
    assert_eq!(loaded.curriculum.stage, 2);
    assert_eq!(nav.max_steps, 10);
    assert!(!nav.count_self_collision);
    let env = loaded.env().unwrap();
    let opts = macrpo::record::RecordOptions { episodes: 1, policy: macrpo_core::EvalPolicy::Deterministic, seed: 1 };
    let file = tmp.path().join("rec.mcap");
    let rec = macrpo::record::record(&loaded.learner, &settings.algorithm, env, opts, &file, &AtomicBool::new(false))
        .unwrap();
    assert_eq!(rec.steps, 10, "stage 1's 10-step episodes are in force");

    // Stopped after iteration 2 (in stage 1, one evaluation into its window) and resumed: the
    // same run.
    let d = RunDir::create(&s, Some(&tmp.path().join("stopped"))).unwrap();
    let stop = AtomicBool::new(false);
    let out = run::train(&d, &stop, &mut |r, _| {
        if r.iteration == 2 {
            stop.store(true, Ordering::SeqCst);
        }
    })
    .unwrap();
    assert!(out.interrupted && out.iteration == 2);
    let c = run::load_run(&d.path).unwrap().curriculum;
    assert_eq!((c.stage, c.since_iteration, c.recent.len()), (1, 1, 1));
    let stopped = d.path.clone();
    drop(d); // a new process resumes: this one's lock goes first
    run::train(&RunDir::open(&stopped).unwrap(), &AtomicBool::new(false), &mut |_, _| {}).unwrap();
    assert_eq!(common::metrics(&full.path), common::metrics(&stopped));
}

/// `at_most` bounds a metric from above, alone or with `at_least`: a score that can never be
/// at most -1e9 keeps the run in its stage; one at most 1e9 promotes after the window.
#[test]
fn at_most_promotes_only_below_its_bound() {
    let tmp = tempfile::tempdir().unwrap();
    for (rule, stages) in [
        ("at_most = -1e9", vec![0.0, 0.0, 0.0, 0.0]),
        ("at_most = 1e9", vec![0.0, 0.0, 1.0, 1.0]),
        ("at_least = -1e9, at_most = 1e9", vec![0.0, 0.0, 1.0, 1.0]),
        ("at_least = 1e9, at_most = 2e9", vec![0.0, 0.0, 0.0, 0.0]),
    ] {
        let extra = format!(
            "[[curriculum]]\nname = \"a\"\npromote = {{ metric = \"score\", {rule}, window = 2 }}\n\
             [[curriculum]]\nname = \"b\"\nset = {{ \"env.navigation.max_steps\" = 10 }}\n"
        );
        let d = RunDir::create(&staged(&extra), Some(&tmp.path().join(rule.replace([' ', ',', '='], "_")))).unwrap();
        run::train(&d, &AtomicBool::new(false), &mut |_, _| {}).unwrap();
        assert_eq!(stages_of(&d.path), stages, "{rule}");
    }
}

#[test]
fn bad_stages_are_errors_naming_the_stage() {
    let bad_key = STAGES.replace("\"env.navigation.max_steps\" = 10", "\"run.iterations\" = 10");
    let base = common::tiny(&[]).to_toml();
    let e = scenario::parse(Path::new("staged.toml"), &format!("{base}{bad_key}")).unwrap_err().to_string();
    assert!(e.contains("curriculum[1].set.run.iterations") && e.contains("env fields only"), "{e}");

    let no_rule = "[[curriculum]]\nname = \"a\"\npromote = { window = 2 }\n[[curriculum]]\nname = \"b\"\n";
    let e = scenario::parse(Path::new("staged.toml"), &format!("{base}{no_rule}")).unwrap_err().to_string();
    assert!(e.contains("curriculum[0].promote") && e.contains("after_iterations"), "{e}");
    for (rule, why) in [
        ("metric = \"score\", window = 2", "a finite `at_least`, `at_most` or both"),
        ("metric = \"score\", at_least = 2, at_most = 1", "`at_least` 2 is above `at_most` 1"),
    ] {
        let bounds = format!("[[curriculum]]\nname = \"a\"\npromote = {{ {rule} }}\n[[curriculum]]\nname = \"b\"\n");
        let e = scenario::parse(Path::new("staged.toml"), &format!("{base}{bounds}")).unwrap_err().to_string();
        assert!(e.contains("curriculum[0].promote") && e.contains(why), "{rule}: {e}");
    }

    // An unknown env field of a later stage is caught when the file is read (not when the
    // run enters the stage), located at the stage's key.
    let unknown = STAGES.replace("env.navigation.max_steps", "env.navigation.max_stepz");
    let text = format!("{base}{unknown}");
    let e = scenario::parse(Path::new("staged.toml"), &text).unwrap_err();
    assert_eq!(e.field, "curriculum[1].set.env.navigation.max_stepz", "{e}");
    assert!(e.message.contains("max_stepz"), "{e}");
    let line = text.lines().nth(e.line - 1).unwrap();
    assert!(line.contains("max_stepz"), "located at line {}: {line}", e.line);
    // A value of the wrong type, too.
    let bad_value = STAGES.replace("\"env.navigation.max_steps\" = 10", "\"env.navigation.max_steps\" = \"ten\"");
    let e = scenario::parse(Path::new("staged.toml"), &format!("{base}{bad_value}")).unwrap_err().to_string();
    assert!(e.contains("curriculum[1].set.env.navigation.max_steps") && e.contains("stage `"), "{e}");
}

#[test]
fn a_stage_that_changes_the_agents_stops_the_run_before_its_first_iteration() {
    let extra = "[[curriculum]]\nname = \"three\"\npromote = { after_iterations = 1 }\n\
                 [[curriculum]]\nname = \"four agents\"\nset = { \"env.navigation.agents\" = 4 }\n";
    let s = staged(extra);
    let tmp = tempfile::tempdir().unwrap();
    let d = RunDir::create(&s, Some(&tmp.path().join("run"))).unwrap();
    let e = format!("{:#}", run::train(&d, &AtomicBool::new(false), &mut |_, _| {}).unwrap_err());
    assert!(e.contains("curriculum stage 2/2 four agents changes the agents or spaces"), "{e}");
    assert!(d.checkpoints().unwrap().is_empty() && !d.metrics_path().exists(), "the run started");
}

/// A stage with `ramp_iterations` moves its numeric values there one step per iteration: the
/// checkpoint of each iteration carries the settings it trained with, and a run stopped
/// mid-ramp resumes into the same run.
#[test]
fn a_ramping_stage_moves_its_values_in_equal_steps_and_resumes_exactly() {
    const RAMP: &str = r#"
[[curriculum]]
name = "warm-up"
promote = { after_iterations = 1 }

[[curriculum]]
name = "shorter episodes"
set = { "env.navigation.max_steps" = 10, "env.navigation.count_self_collision" = false }
ramp_iterations = 3
"#;
    let tmp = tempfile::tempdir().unwrap();
    let base = common::tiny(&["run.iterations=4", "output.keep_checkpoints=10"]).to_toml();
    let s = scenario::parse(Path::new("staged.toml"), &format!("{base}{RAMP}")).unwrap();
    let full = RunDir::create(&s, Some(&tmp.path().join("full"))).unwrap();
    run::train(&full, &AtomicBool::new(false), &mut |_, _| {}).unwrap();
    // navigation-quick.toml's 25 steps; stage 1 begins after iteration 1 and ramps over
    // iterations 2, 3, 4: 25 + (10 - 25) * k / 3 for k = 1, 2, 3. The boolean applies at once.
    // A checkpoint carries the settings of the iteration the run trains next (the stage it is
    // in): iteration 1's checkpoint is already in stage 1, one step into its ramp.
    let mut seen = Vec::new();
    for it in 1..=4 {
        let ckpt = full.path.join(format!("checkpoints/iter-{it:06}.safetensors"));
        let loaded = run::load_run(&ckpt).unwrap();
        let nav = loaded.scenario.env.config::<NavigationKind>().unwrap();
        seen.push((nav.max_steps, nav.count_self_collision));
    }
    assert_eq!(seen, vec![(20, false), (15, false), (10, false), (10, false)]);
    assert_eq!(stages_of(&full.path), vec![0.0, 1.0, 1.0, 1.0]);
    // Stopped after iteration 2 (one step into the ramp) and resumed: the same run.
    let d = RunDir::create(&s, Some(&tmp.path().join("stopped"))).unwrap();
    let stop = AtomicBool::new(false);
    run::train(&d, &stop, &mut |r, _| {
        if r.iteration == 2 {
            stop.store(true, Ordering::SeqCst);
        }
    })
    .unwrap();
    let stopped = d.path.clone();
    drop(d); // a new process resumes: this one's lock goes first
    run::train(&RunDir::open(&stopped).unwrap(), &AtomicBool::new(false), &mut |_, _| {}).unwrap();
    assert_eq!(common::metrics(&full.path), common::metrics(&stopped));
}

/// A ramped value needs a number in the stage before to ramp from.
#[test]
fn a_ramp_from_nothing_is_an_error_naming_the_key() {
    let extra = "[[curriculum]]\nname = \"a\"\npromote = { after_iterations = 1 }\n[[curriculum]]\nname = \"b\"\n\
                 set = { \"env.navigation.count_self_collision\" = false, \"env.navigation.nothing\" = 3 }\nramp_iterations = 2\n";
    let base = common::tiny(&[]).to_toml();
    let e = scenario::parse(Path::new("staged.toml"), &format!("{base}{extra}")).unwrap_err();
    assert_eq!(e.field, "curriculum[1].set.env.navigation.nothing", "{e}");
}
