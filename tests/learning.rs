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

/// Two agent groups with their own actors, through the env workers: on MPE's
/// simple_speaker_listener (speaker and listener differ in observations and actions) MACRPO
/// beats the random policy's evaluation score by at least 30 in two evaluations in a row
/// (50 episodes each, the same seeds) within 20 iterations of 2,000 env steps. Random scores
/// about -88 on average; see the test's output for the measured curve.
#[test]
fn two_groups_beat_random_by_30_on_speaker_listener() {
    let s = common::scenario_with(
        "speaker-listener.toml",
        &[
            "run.envs=8",
            "run.steps_per_iteration=250",
            "run.iterations=20",
            "run.eval_episodes=50",
            "algorithm.batch_windows=200",
        ],
    );
    let make = s.env_factory().unwrap();
    let mut t = Trainer::new(s.algorithm.clone(), s.run.clone(), &*make).unwrap();
    assert_eq!(t.learner.actors.iter().map(|a| a.name.as_str()).collect::<Vec<_>>(), vec!["speaker", "listener"]);
    let random = t.evaluate(s.run.eval_episodes, EvalPolicy::Random).unwrap().mean;
    let stop = AtomicBool::new(false);
    let mut scores = Vec::new();
    for _ in 0..s.run.iterations {
        let r = t.iterate(&stop).unwrap().unwrap();
        let score = r.eval.unwrap().mean;
        scores.push(score);
        if scores.len() >= 2 && scores[scores.len() - 2..].iter().all(|s| *s >= random + 30.0) {
            eprintln!("random {random:.1}; scores {scores:.1?}");
            return;
        }
    }
    panic!("no two evaluations 30 above random {random:.1} in {} iterations: {scores:.1?}", s.run.iterations);
}

/// `algorithm.entropy_final` reaches the update: at the end of its schedule an entropy factor
/// annealed from 0.01 to 0 trains exactly as a constant 0 does, and not as the constant 0.01.
#[test]
fn the_update_uses_the_scheduled_entropy_coefficient() {
    use macrpo_core::AlgorithmConfig;
    use macrpo_core::groups::GroupPlan;
    use macrpo_core::ppo::Learner;
    use macrpo_core::rollout::{self, ActorRef};
    use macrpo_env::{MultiAgentEnv, VecEnv};
    use macrpo_native::Navigation;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    let base = AlgorithmConfig {
        actor_hidden: 8,
        critic_hidden: 8,
        sequence_length: 3,
        epochs: 2,
        lr_horizon: 10,
        ..Default::default()
    };
    let mut vec = VecEnv::new(vec![
        Box::new(Navigation::new(Default::default()).unwrap()) as Box<dyn MultiAgentEnv>,
        Box::new(Navigation::new(Default::default()).unwrap()),
    ])
    .unwrap();
    vec.reset_all(&[1, 2]).unwrap();
    let plan = GroupPlan::resolve(vec.spec(), &base).unwrap();
    let fresh = || Learner::new(&base, &plan, 3, candle_core::DType::F32).unwrap();
    let first = fresh();
    let mut r =
        rollout::collect(&mut vec, &ActorRef::of(&first).unwrap(), 30, 3, &mut ChaCha8Rng::seed_from_u64(9)).unwrap();
    r.agent_order = rollout::agent_orders(r.envs, r.agents, false, &mut ChaCha8Rng::seed_from_u64(1));
    rollout::evaluate_critic_and_advantages(&mut r, &first.critic, &first.layout, &base).unwrap();
    let actor_after = |algo: &AlgorithmConfig| -> Vec<Vec<f32>> {
        let mut l = fresh();
        let stop = AtomicBool::new(false);
        l.update(&r, algo, &mut ChaCha8Rng::seed_from_u64(5), 10, &stop).unwrap().unwrap();
        macrpo_core::checkpoint::learner_tensors(&l)
            .unwrap()
            .iter()
            .filter(|(n, _)| n.starts_with("actors."))
            .map(|(_, t)| t.flatten_all().unwrap().to_vec1().unwrap())
            .collect()
    };
    let annealed = actor_after(&AlgorithmConfig { entropy_coef: 0.01, entropy_final: Some(0.0), ..base.clone() });
    let zero = actor_after(&AlgorithmConfig { entropy_coef: 0.0, ..base.clone() });
    let constant = actor_after(&AlgorithmConfig { entropy_coef: 0.01, ..base.clone() });
    assert_eq!(annealed, zero, "at the schedule's end the annealed factor is 0");
    assert_ne!(annealed, constant, "the entropy factor changes the actor's update");
}
