//! The training forward pass must see exactly what the rollout saw: before any update, the
//! ratio of every stored action is 1 and the critic's window values equal the rollout's values.
#![allow(clippy::unwrap_used, clippy::expect_used)] // helpers of a test crate panic on failure by design

use macrpo_core::config::{AlgorithmConfig, Variant};
use macrpo_core::policy::ActionHead;
use macrpo_core::ppo::Learner;
use macrpo_core::rollout::{self, ActorRef};
use macrpo_env::{MultiAgentEnv, VecEnv};
use macrpo_native::{Navigation, NavigationConfig};
use rand::SeedableRng;

fn check(variant: Variant, seq_len: usize) {
    let envs: Vec<Box<dyn MultiAgentEnv>> = (0..3)
        .map(|_| Box::new(Navigation::new(NavigationConfig::default()).unwrap()) as Box<dyn MultiAgentEnv>)
        .collect();
    let mut vec = VecEnv::new(envs).unwrap();
    vec.reset_all(&[1, 2, 3]).unwrap();
    let cfg = AlgorithmConfig {
        variant,
        sequence_length: seq_len,
        actor_hidden: 16,
        critic_hidden: 16,
        ..Default::default()
    };
    let learner = Learner::new(&cfg, 18, ActionHead::Categorical { n: 5 }, 9, candle_core::DType::F32).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
    let actor = ActorRef { net: &learner.actor, kernels: learner.kernels, head: learner.head, log_std: vec![] };
    let mut r = rollout::collect(&mut vec, &actor, 60, seq_len, &mut rng).unwrap();
    r.agent_order = rollout::agent_orders(3, 3, true, &mut rng);
    rollout::evaluate_critic_and_advantages(&mut r, &learner.critic, learner.head, &cfg).unwrap();
    let all: Vec<usize> = (0..r.actor_windows.len()).collect();
    let (_, stats) = learner.actor_loss(&r, &all, &cfg).unwrap();
    assert!(stats[2].abs() < 1e-5, "approx kl before any update: {}", stats[2]);
    assert_eq!(stats[3], 0.0, "clip fraction before any update");
    // Critic: with targets = values the loss is 0 when windows reproduce the rollout's values.
    let mut r2 = r.clone();
    r2.returns = r2.values.clone();
    let all_c: Vec<usize> = (0..r2.critic_windows.len()).collect();
    let loss = learner.critic_loss(&r2, &all_c, &cfg).unwrap().to_scalar::<f32>().unwrap();
    assert!(loss < 1e-10, "critic windows disagree with the rollout's values: {loss}");
    // Windows cover every active step exactly once.
    let mut seen = vec![0; r.active.len()];
    for w in &r.actor_windows {
        assert!(w.steps.len() <= seq_len && !w.steps.is_empty());
        w.steps.iter().for_each(|&i| seen[i] += 1);
    }
    assert!(seen.iter().zip(&r.active).all(|(s, a)| *s == usize::from(*a)));
    // Actor windows start from the zero state exactly at episode starts (state stored after
    // the reset), and from the carried state elsewhere.
    let hd = 16;
    for (w, win) in r.actor_windows.iter().enumerate() {
        let i = win.steps[0];
        let (e, t) = (i / (r.agents * r.steps), (i / r.agents) % r.steps);
        let state = &r.actor_states[w * 2 * hd..(w + 1) * 2 * hd];
        if r.episode_start[e * r.steps + t] {
            assert!(state.iter().all(|v| *v == 0.0), "window {w} at an episode start has a state");
        } else if variant.recurrent() {
            assert!(state.iter().any(|v| *v != 0.0), "window {w} inside an episode lost its state");
        }
    }
}

#[test]
fn training_forward_reproduces_the_rollout_lstm_icf() {
    check(Variant::LstmIcf, 3);
    check(Variant::LstmIcf, 7);
}

#[test]
fn training_forward_reproduces_the_rollout_other_variants() {
    check(Variant::LstmIca, 4);
    check(Variant::FfNic, 3);
}
