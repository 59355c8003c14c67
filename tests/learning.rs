//! MACRPO (LSTM-ICF) learns: on the quick navigation scenario it beats the uniformly random
//! policy's evaluation score by at least 25 within 60 iterations (300,000 env steps). Measured
//! here: seeds 1, 2 and 3 first cross that line at iterations 26, 29 and 28 (about 40 s).
#![allow(clippy::unwrap_used, clippy::expect_used)] // helpers of a test crate panic on failure by design

mod common;
use macrpo_core::{EvalPolicy, Trainer};
use std::sync::atomic::AtomicBool;

#[test]
fn lstm_icf_beats_random_by_25_on_quick_navigation() {
    let s = common::scenario_with("navigation-quick.toml", &["run.iterations=60"]);
    let make = s.env_factory().unwrap();
    let mut t = Trainer::new(s.algorithm.clone(), s.run.clone(), &*make).unwrap();
    let random = t.evaluate(s.run.eval_episodes, EvalPolicy::Random).unwrap().mean;
    let stop = AtomicBool::new(false);
    let mut scores = Vec::new();
    for _ in 0..s.run.iterations {
        let r = t.iterate(&stop).unwrap().unwrap();
        let score = r.eval.unwrap().mean;
        scores.push(score);
        if score >= random + 25.0 {
            eprintln!("random {random:.1}; scores {scores:.1?}");
            return;
        }
    }
    panic!("no improvement of 25 over random {random:.1} in {} iterations: {scores:.1?}", s.run.iterations);
}
