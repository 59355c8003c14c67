//! Same scenario, seed and threads: the same metrics. A run stopped after iteration k and
//! resumed continues exactly as the uninterrupted run.
#![allow(clippy::unwrap_used, clippy::expect_used)] // helpers of a test crate panic on failure by design

mod common;
use macrpo::run::{self, RunDir};
use macrpo_core::checkpoint;
use std::sync::atomic::{AtomicBool, Ordering};

fn train(s: &macrpo::scenario::Scenario, dir: &std::path::Path) -> RunDir {
    let d = RunDir::create(s, Some(dir)).unwrap();
    let stop = AtomicBool::new(false);
    let out = run::train(&d, &stop, &mut |_, _| {}).unwrap();
    assert!(!out.interrupted);
    d
}

#[test]
fn same_seed_same_metrics_and_other_seed_differs() {
    let tmp = tempfile::tempdir().unwrap();
    for variant in ["lstm-icf", "ff-ica"] {
        let v = format!("algorithm.variant={variant}");
        let s = common::tiny(&[&v]);
        let a = train(&s, &tmp.path().join(format!("a-{variant}")));
        let b = train(&s, &tmp.path().join(format!("b-{variant}")));
        let (ma, mb) = (common::metrics(&a.path), common::metrics(&b.path));
        assert_eq!(ma.len(), 2);
        assert_eq!(ma, mb, "{variant}: same seed, different metrics");
        let c = train(&common::tiny(&[&v, "run.seed=2"]), &tmp.path().join(format!("c-{variant}")));
        assert_ne!(ma, common::metrics(&c.path), "{variant}: another seed gave the same run");
    }
}

#[test]
fn resume_after_a_stop_matches_the_uninterrupted_run() {
    let tmp = tempfile::tempdir().unwrap();
    let plain = resume_matches(&[], &tmp.path().join("plain"));
    // Reward scaling keeps its running moments in the checkpoints; it changes what is learnt.
    let scaled = resume_matches(&["algorithm.reward_scale=return-std"], &tmp.path().join("scaled"));
    assert!(scaled.meta.reward_moments.is_some_and(|m| m.count > 0.0) && plain.meta.reward_moments.is_none());
    let weights =
        |l: &checkpoint::Loaded| l.get("critic.out.weight").unwrap().flatten_all().unwrap().to_vec1::<f32>().unwrap();
    assert_ne!(weights(&plain), weights(&scaled));
    resume_matches(&["algorithm.target_kl=0.001"], &tmp.path().join("kl"));
}

/// Trains `extra` on the tiny scenario for 3 iterations straight and with a stop after the
/// first; checks that both end equal; returns the last checkpoint.
fn resume_matches(extra: &[&str], dir: &std::path::Path) -> checkpoint::Loaded {
    let tmp = dir;
    let mut overrides = vec!["run.iterations=3"];
    overrides.extend_from_slice(extra);
    let s = common::tiny(&overrides);
    let full = train(&s, &tmp.join("full"));

    // Stop after iteration 1, as Ctrl-C does (the flag is checked between iterations).
    let d = RunDir::create(&s, Some(&tmp.join("stopped"))).unwrap();
    let stop = AtomicBool::new(false);
    let out = run::train(&d, &stop, &mut |r, _| {
        if r.iteration == 1 {
            stop.store(true, Ordering::SeqCst);
        }
    })
    .unwrap();
    assert!(out.interrupted);
    assert_eq!(out.iteration, 1);
    assert_eq!(common::metrics(&d.path).len(), 1);
    // Each resume below stands for a new process: this one's lock goes first.
    let stopped = d.path.clone();
    drop(d);

    // A stop raised in the middle of an iteration abandons it and keeps the last checkpoint.
    let early = AtomicBool::new(true);
    let out = run::train(&RunDir::open(&stopped).unwrap(), &early, &mut |_, _| {}).unwrap();
    assert!(out.interrupted && out.iteration == 1);

    let resumed = RunDir::open(&stopped).unwrap();
    let stop = AtomicBool::new(false);
    let out = run::train(&resumed, &stop, &mut |_, _| {}).unwrap();
    assert_eq!(out.iteration, 3);
    assert_eq!(common::metrics(&full.path), common::metrics(&resumed.path));
    // The long-format records hold no wall-clock numbers: equal byte for byte.
    for file in [run::EVAL_METRICS_FILE, run::TRAIN_METRICS_FILE] {
        let read = |d: &RunDir| std::fs::read_to_string(d.path.join(file)).unwrap();
        assert_eq!(read(&full), read(&resumed), "{file}");
    }
    // Weights and optimizer state are identical too.
    let a = checkpoint::load(&full.checkpoint_path(3)).unwrap();
    let b = checkpoint::load(&resumed.checkpoint_path(3)).unwrap();
    // The records (the metrics files' copies) hold wall-clock columns; their other columns
    // were compared above, and each equals its run's files.
    assert_eq!(a.meta.records["metrics.csv"], std::fs::read_to_string(full.metrics_path()).unwrap());
    assert_eq!(b.meta.records["metrics.csv"], std::fs::read_to_string(resumed.metrics_path()).unwrap());
    let (mut ma, mut mb) = (a.meta.clone(), b.meta.clone());
    ma.records.clear();
    mb.records.clear();
    assert_eq!(ma, mb);
    for name in ["actors.shared.lstm.weight_hh_l0", "critic.out.weight", "adam.actors.shared.fc.weight.v"] {
        let x = a.get(name).unwrap().flatten_all().unwrap().to_vec1::<f32>().unwrap();
        let y = b.get(name).unwrap().flatten_all().unwrap().to_vec1::<f32>().unwrap();
        assert_eq!(x, y, "{name}");
    }
    // Only the newest checkpoints are kept.
    assert!(resumed.checkpoints().unwrap().len() <= s.output.keep_checkpoints);
    a
}

#[test]
fn a_new_run_refuses_an_existing_run_directory() {
    let tmp = tempfile::tempdir().unwrap();
    let s = common::tiny(&["run.iterations=1"]);
    train(&s, &tmp.path().join("x"));
    let e = RunDir::create(&s, Some(&tmp.path().join("x"))).unwrap_err().to_string();
    assert!(e.contains("--resume"), "{e}");
}

#[test]
fn eval_of_a_checkpoint_reproduces_the_logged_score() {
    let tmp = tempfile::tempdir().unwrap();
    let s = common::tiny(&["run.iterations=1"]);
    let d = train(&s, &tmp.path().join("e"));
    let logged: f64 = common::metrics(&d.path)[0][3].parse().unwrap();
    let loaded = run::load_run(&d.path).unwrap();
    let mut envs = loaded.eval_envs().unwrap();
    let again = loaded.evaluate(&mut envs, s.run.eval_episodes, macrpo_core::EvalPolicy::Deterministic).unwrap();
    assert!((again.mean - logged).abs() < 1e-9, "{} vs {logged}", again.mean);
    // A corrupt checkpoint is an error that names the file, not a crash.
    let ckpt = d.latest_checkpoint().unwrap().unwrap();
    std::fs::write(&ckpt, b"not a checkpoint").unwrap();
    let e = run::load_run(&ckpt).unwrap_err().to_string();
    assert!(e.contains("iter-000001.safetensors"), "{e}");
}

#[test]
fn per_agent_actors_repeat_resume_and_evaluate_like_a_shared_one() {
    let tmp = tempfile::tempdir().unwrap();
    let s = common::tiny(&["algorithm.groups.by=per-agent", "run.iterations=2"]);
    let full = train(&s, &tmp.path().join("full"));
    let again = train(&s, &tmp.path().join("again"));
    assert_eq!(common::metrics(&full.path), common::metrics(&again.path), "same seed, different metrics");
    let shared = train(&common::tiny(&["run.iterations=2"]), &tmp.path().join("shared"));
    assert_ne!(common::metrics(&full.path), common::metrics(&shared.path), "per-agent actors trained the shared one");
    // One actor per agent in the checkpoint, named by group.
    let ckpt = checkpoint::load(&full.checkpoint_path(2)).unwrap();
    let names: Vec<&str> = ckpt.meta.groups.iter().map(|g| g.name.as_str()).collect();
    assert_eq!(names, vec!["agent_0", "agent_1", "agent_2"]);
    for g in &names {
        ckpt.get(&format!("actors.{g}.lstm.weight_hh_l0")).unwrap();
        ckpt.get(&format!("adam.actors.{g}.fc.weight.m")).unwrap();
    }
    // Stopped after iteration 1 and resumed: the uninterrupted run.
    let d = RunDir::create(&s, Some(&tmp.path().join("stopped"))).unwrap();
    let stop = AtomicBool::new(false);
    let out = run::train(&d, &stop, &mut |r, _| {
        if r.iteration == 1 {
            stop.store(true, Ordering::SeqCst);
        }
    })
    .unwrap();
    assert!(out.interrupted);
    let stopped = d.path.clone();
    drop(d);
    let resumed = RunDir::open(&stopped).unwrap();
    run::train(&resumed, &AtomicBool::new(false), &mut |_, _| {}).unwrap();
    assert_eq!(common::metrics(&full.path), common::metrics(&resumed.path));
    // The checkpoint alone evaluates to the logged score.
    let logged: f64 = common::metrics(&full.path)[1][3].parse().unwrap();
    let loaded = run::load_run(&full.path).unwrap();
    assert_eq!(loaded.learner.actors.len(), 3);
    let mut envs = loaded.eval_envs().unwrap();
    let score = loaded.evaluate(&mut envs, s.run.eval_episodes, macrpo_core::EvalPolicy::Deterministic).unwrap();
    assert!((score.mean - logged).abs() < 1e-9, "{} vs {logged}", score.mean);
}
