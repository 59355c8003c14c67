//! The training forward pass must see exactly what the rollout saw: before any update, the
//! ratio of every stored action is 1 and the critic's window values equal the rollout's values.
#![allow(clippy::unwrap_used, clippy::expect_used)] // helpers of a test crate panic on failure by design

use macrpo_core::config::{AlgorithmConfig, Variant};
use macrpo_core::groups::GroupPlan;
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
    let plan = GroupPlan::single(3, 18, ActionHead::Categorical { n: 5 }, cfg.actor_hidden, cfg.actor_lr);
    let learner = Learner::new(&cfg, &plan, 9, candle_core::DType::F32).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
    let actor = ActorRef::of(&learner).unwrap();
    let mut r = rollout::collect(&mut vec, &actor, 60, seq_len, &mut rng).unwrap();
    r.agent_order = rollout::agent_orders(3, 3, true, &mut rng);
    rollout::evaluate_critic_and_advantages(&mut r, &learner.critic, &learner.layout, &cfg).unwrap();
    let all: Vec<usize> = (0..r.actor[0].windows.len()).collect();
    let (_, stats) = learner.actor_loss(&r, 0, &all, &cfg).unwrap();
    assert!(stats.approx_kl.abs() < 1e-5, "approx kl before any update: {}", stats.approx_kl);
    assert_eq!(stats.clip_fraction, 0.0, "clip fraction before any update");
    // Critic: with targets = values the loss is 0 when windows reproduce the rollout's values.
    let mut r2 = r.clone();
    r2.returns = r2.values.clone();
    let all_c: Vec<usize> = (0..r2.critic_windows.len()).collect();
    let loss = learner.critic_loss(&r2, &all_c, &cfg).unwrap().to_scalar::<f32>().unwrap();
    assert!(loss < 1e-10, "critic windows disagree with the rollout's values: {loss}");
    // Windows cover every active step exactly once.
    let mut seen = vec![0; r.active.len()];
    for w in &r.actor[0].windows {
        assert!(w.steps.len() <= seq_len && !w.steps.is_empty());
        w.steps.iter().for_each(|&i| seen[i] += 1);
    }
    assert!(seen.iter().zip(&r.active).all(|(s, a)| *s == usize::from(*a)));
    // Actor windows start from the zero state exactly at episode starts (state stored after
    // the reset), and from the carried state elsewhere.
    let hd = 16;
    for (w, win) in r.actor[0].windows.iter().enumerate() {
        let i = win.steps[0];
        let (e, t) = (i / (r.agents * r.steps), (i / r.agents) % r.steps);
        let state = &r.actor[0].states[w * 2 * hd..(w + 1) * 2 * hd];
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

mod common;

/// Two groups (a masked discrete pilot, Gaussian cargo agents) and lives that join, leave and
/// reuse a slot: before any update every group's ratios are 1, the critic's windows reproduce
/// the rollout's values, and the windows cover every step of every life exactly once.
#[test]
fn training_forward_reproduces_the_rollout_with_groups_and_joins() {
    use common::relay::{RELAY_STEPS, Relay};
    let envs: Vec<Box<dyn MultiAgentEnv>> =
        (0..3).map(|_| Box::new(Relay::default()) as Box<dyn MultiAgentEnv>).collect();
    let mut vec = VecEnv::new(envs).unwrap();
    vec.reset_all(&[1, 2, 3]).unwrap();
    let seq_len = 3;
    let cfg = AlgorithmConfig { sequence_length: seq_len, actor_hidden: 8, critic_hidden: 8, ..Default::default() };
    let plan = GroupPlan::resolve(vec.spec(), &cfg).unwrap();
    assert_eq!(plan.groups.iter().map(|g| g.name.as_str()).collect::<Vec<_>>(), vec!["pilot", "cargo"]);
    let learner = Learner::new(&cfg, &plan, 9, candle_core::DType::F32).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
    let actor = ActorRef::of(&learner).unwrap();
    let steps = 2 * RELAY_STEPS + 5;
    let mut r = rollout::collect(&mut vec, &actor, steps, seq_len, &mut rng).unwrap();
    r.agent_order = rollout::agent_orders(3, 3, true, &mut rng);
    rollout::evaluate_critic_and_advantages(&mut r, &learner.critic, &learner.layout, &cfg).unwrap();
    // The script's lives: slot 1 starts lives after steps 2 and 7 of each episode, slot 2 after 4.
    for t in 0..steps {
        let at = t % RELAY_STEPS;
        assert_eq!(r.life_start[r.index(0, t, 1)], at == 2 || at == 7, "slot 1 at step {t}");
        assert_eq!(r.life_start[r.index(0, t, 2)], at == 4, "slot 2 at step {t}");
        assert_eq!(r.active[r.index(0, t, 1)], (2..5).contains(&at) || (7..9).contains(&at), "slot 1 at {t}");
    }
    // Masked actions were never taken (the env asserts it too) and the masks were stored.
    assert!(!r.masks.is_empty());
    for g in 0..2 {
        let all: Vec<usize> = (0..r.actor[g].windows.len()).collect();
        let (_, stats) = learner.actor_loss(&r, g, &all, &cfg).unwrap();
        assert!(stats.approx_kl.abs() < 1e-5, "group {g}: approx kl before any update: {}", stats.approx_kl);
        assert_eq!(stats.clip_fraction, 0.0, "group {g}: clip fraction before any update");
    }
    let mut r2 = r.clone();
    r2.returns = r2.values.clone();
    let all_c: Vec<usize> = (0..r2.critic_windows.len()).collect();
    let loss = learner.critic_loss(&r2, &all_c, &cfg).unwrap().to_scalar::<f32>().unwrap();
    assert!(loss < 1e-10, "critic windows disagree with the rollout's values: {loss}");
    // Every active step in exactly one actor window, of its own group; a window never spans two
    // lives; windows that start a life start from the zero state.
    let mut seen = vec![0; r.active.len()];
    for (g, group) in r.actor.iter().enumerate() {
        let hd = group.hidden;
        for (w, win) in group.windows.iter().enumerate() {
            assert!(!win.steps.is_empty() && win.steps.len() <= seq_len);
            assert!(win.steps[1..].iter().all(|&i| !r.life_start[i]), "a window spans two lives");
            for &i in &win.steps {
                assert_eq!(plan.of_agent[i % r.agents], g, "step {i} in another group's window");
                seen[i] += 1;
            }
            let state = &group.states[w * 2 * hd..(w + 1) * 2 * hd];
            if r.life_start[win.steps[0]] {
                assert!(state.iter().all(|v| *v == 0.0), "group {g} window {w} at a life start has a state");
            } else {
                assert!(state.iter().any(|v| *v != 0.0), "group {g} window {w} inside a life lost its state");
            }
        }
    }
    assert!(seen.iter().zip(&r.active).all(|(s, a)| *s == usize::from(*a)));
    let mut critic_seen = vec![0; r.active.len()];
    r.critic_windows.iter().flat_map(|w| &w.steps).for_each(|&i| critic_seen[i] += 1);
    assert_eq!(critic_seen, seen, "critic windows cover the same steps once");
}

/// A rollout counts the envs whose first episode outlasted it: navigation's episodes are 25
/// steps (`NavigationConfig::default`), so none of 3 envs in 30 steps and all of them in 20.
#[test]
fn a_rollout_counts_the_episodes_that_outlast_it() {
    let cfg = AlgorithmConfig { actor_hidden: 8, critic_hidden: 8, ..Default::default() };
    let plan = GroupPlan::single(3, 18, ActionHead::Categorical { n: 5 }, cfg.actor_hidden, cfg.actor_lr);
    let learner = Learner::new(&cfg, &plan, 9, candle_core::DType::F32).unwrap();
    let actor = ActorRef::of(&learner).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
    for (steps, outlasting) in [(20, 3), (24, 3), (25, 0), (30, 0)] {
        let envs: Vec<Box<dyn MultiAgentEnv>> = (0..3)
            .map(|_| Box::new(Navigation::new(NavigationConfig::default()).unwrap()) as Box<dyn MultiAgentEnv>)
            .collect();
        let mut vec = VecEnv::new(envs).unwrap();
        vec.reset_all(&[1, 2, 3]).unwrap();
        let r = rollout::collect(&mut vec, &actor, steps, 3, &mut rng).unwrap();
        assert_eq!(r.outlasting_episodes, outlasting, "{steps} steps");
        assert_eq!(r.episode_scores.len(), 3 - outlasting, "{steps} steps: episodes ended");
    }
}

/// Rollouts that carry their episodes on (`run.carry_episodes`) play what one long rollout
/// plays: six rollouts of 10 steps, each continuing the previous one's envs, actor and critic
/// states, previous actions and scores, give the observations, actions, log-probabilities,
/// rewards, episode starts and critic values of one 60-step rollout from the same RNG, across
/// navigation's 25-step episodes (which start at steps 0, 25 and 50, so two of them span
/// rollouts). Meta-trajectory and per-agent critics, with the previous action as critic input.
#[test]
fn carried_rollouts_play_what_one_long_rollout_plays() {
    for variant in [Variant::LstmIcf, Variant::LstmNic] {
        let cfg = AlgorithmConfig {
            variant,
            actor_hidden: 8,
            critic_hidden: 8,
            sequence_length: 4,
            critic_input: macrpo_core::config::CriticInput::ObservationAndPreviousAction,
            ..Default::default()
        };
        let plan = GroupPlan::single(3, 18, ActionHead::Categorical { n: 5 }, cfg.actor_hidden, cfg.actor_lr);
        let learner = Learner::new(&cfg, &plan, 9, candle_core::DType::F32).unwrap();
        let actor = ActorRef::of(&learner).unwrap();
        let fresh = || {
            let envs: Vec<Box<dyn MultiAgentEnv>> = (0..3)
                .map(|_| Box::new(Navigation::new(NavigationConfig::default()).unwrap()) as Box<dyn MultiAgentEnv>)
                .collect();
            let mut vec = VecEnv::new(envs).unwrap();
            vec.reset_all(&[1, 2, 3]).unwrap();
            vec
        };
        let orders = vec![vec![0, 1, 2]; 3];
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let mut long = rollout::collect(&mut fresh(), &actor, 60, 4, &mut rng).unwrap();
        long.agent_order = orders.clone();
        rollout::evaluate_critic_and_advantages(&mut long, &learner.critic, &learner.layout, &cfg).unwrap();
        assert!(long.carried.is_none());

        let mut vec = fresh();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let mut carry = None;
        let mut scores = Vec::new();
        for part in 0..6 {
            let mut r = rollout::collect_from(&mut vec, &actor, 10, 4, &mut rng, carry.take()).unwrap();
            assert_eq!(r.carried.is_some(), part > 0);
            // The first rollout begins new episodes, all of which outlast it; a carried one
            // does not count them (their steps after it are played on).
            assert_eq!(r.outlasting_episodes, if part == 0 { 3 } else { 0 });
            r.agent_order = orders.clone();
            rollout::evaluate_critic_and_advantages(&mut r, &learner.critic, &learner.layout, &cfg).unwrap();
            scores.extend_from_slice(&r.episode_scores);
            for (e, t, k) in (0..3).flat_map(|e| (0..10).flat_map(move |t| (0..3).map(move |k| (e, t, k)))) {
                let (i, j) = (r.index(e, t, k), long.index(e, part * 10 + t, k));
                let at = format!("{variant:?} env {e} step {} agent {k}", part * 10 + t);
                assert_eq!(r.episode_start[e * 10 + t], long.episode_start[e * 60 + part * 10 + t], "{at}");
                assert_eq!((r.active[i], r.life_start[i]), (long.active[j], long.life_start[j]), "{at}");
                assert_eq!(r.obs_of(i), long.obs_of(j), "{at}: observation");
                assert_eq!(r.action_of(i), long.action_of(j), "{at}: action");
                assert_eq!(r.rewards[i], long.rewards[j], "{at}: reward");
                assert!((r.log_probs[i] - long.log_probs[j]).abs() < 1e-6, "{at}: log-prob (the actor state)");
                assert!(
                    (r.values[i] - long.values[j]).abs() < 1e-5,
                    "{at}: value {} against {}",
                    r.values[i],
                    long.values[j]
                );
            }
            carry = Some(r.carry.clone());
        }
        // Episodes end at steps 25 and 50 of every env: six, the same scores.
        assert_eq!(scores.len(), 6);
        assert_eq!(scores, long.episode_scores, "episode scores add up across rollouts");
        // Without the carry, the second rollout's envs start new episodes.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let mut vec = fresh();
        rollout::collect(&mut vec, &actor, 10, 4, &mut rng).unwrap();
        vec.reset_all(&[4, 5, 6]).unwrap();
        let r = rollout::collect(&mut vec, &actor, 10, 4, &mut rng).unwrap();
        assert!((0..3).all(|e| r.episode_start[e * 10]));
    }
}

/// Through the trainer: with iterations of 10 steps and navigation's 25-step episodes, no
/// training episode ever ends when every iteration starts new ones (each outlasts its
/// iteration), and with `run.carry_episodes` the third iteration sees every env's first episode
/// end, with its whole score.
#[test]
fn trainer_carries_episodes_across_iterations_when_asked() {
    use macrpo_core::trainer::{RunConfig, Trainer};
    let make = |_: usize| -> macrpo_env::Result<Box<dyn MultiAgentEnv>> {
        Ok(Box::new(Navigation::new(NavigationConfig::default()).unwrap()))
    };
    let algo = AlgorithmConfig { actor_hidden: 8, critic_hidden: 8, sequence_length: 4, ..Default::default() };
    for carry in [false, true] {
        let run = RunConfig {
            envs: 3,
            steps_per_iteration: 10,
            iterations: 3,
            eval_episodes: 0,
            carry_episodes: carry,
            ..Default::default()
        };
        let mut t = Trainer::new(algo.clone(), run, &make).unwrap();
        let stop = std::sync::atomic::AtomicBool::new(false);
        let reports: Vec<_> = (0..3).map(|_| t.iterate(&stop).unwrap().unwrap()).collect();
        let ended: Vec<bool> = reports.iter().map(|r| r.train_score.is_finite()).collect();
        let outlasting: Vec<usize> = reports.iter().map(|r| r.outlasting_episodes).collect();
        if carry {
            assert_eq!(ended, [false, false, true], "episodes end at step 25, in the third iteration");
            assert_eq!(outlasting, [0, 0, 0]);
            // The whole episode's score: its self-collision term alone is -1 per agent and step
            // (`count_self_collision`, on by default), -75 over 25 steps of three agents, where
            // the episode's 5 steps inside the third iteration would hold -15 of it.
            assert!(reports[2].train_score <= -75.0, "score {}", reports[2].train_score);
        } else {
            assert_eq!(ended, [false, false, false], "every episode is cut at step 10");
            assert_eq!(outlasting, [3, 3, 3]);
        }
    }
}

/// `algorithm.target_kl`: an update whose first epoch already moves the policy past 1.5 x the
/// target stops there (its minibatch count is one epoch's); without a target every epoch runs.
#[test]
fn a_kl_target_stops_the_epochs_early() {
    let envs: Vec<Box<dyn MultiAgentEnv>> = (0..2)
        .map(|_| Box::new(Navigation::new(NavigationConfig::default()).unwrap()) as Box<dyn MultiAgentEnv>)
        .collect();
    let mut vec = VecEnv::new(envs).unwrap();
    vec.reset_all(&[1, 2]).unwrap();
    let base = AlgorithmConfig {
        actor_hidden: 16,
        critic_hidden: 16,
        batch_windows: 20,
        epochs: 6,
        actor_lr: 0.05,
        sequence_length: 5,
        ..Default::default()
    };
    let plan = GroupPlan::single(3, 18, ActionHead::Categorical { n: 5 }, base.actor_hidden, base.actor_lr);
    let learner = || Learner::new(&base, &plan, 9, candle_core::DType::F32).unwrap();
    let first = learner();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
    let actor = ActorRef::of(&first).unwrap();
    let mut r = rollout::collect(&mut vec, &actor, 50, 5, &mut rng).unwrap();
    r.agent_order = rollout::agent_orders(2, 3, true, &mut rng);
    rollout::evaluate_critic_and_advantages(&mut r, &first.critic, &first.layout, &base).unwrap();
    let stop = std::sync::atomic::AtomicBool::new(false);
    let minibatches = |cfg: &AlgorithmConfig| {
        let mut l = learner();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        l.update(&r, cfg, &mut rng, 0, &stop).unwrap().unwrap().minibatches
    };
    let all = minibatches(&base);
    let per_epoch = all / base.epochs;
    assert!(per_epoch >= 2 && all == per_epoch * base.epochs, "{all} minibatches");
    assert_eq!(minibatches(&AlgorithmConfig { target_kl: Some(1e-9), ..base.clone() }), per_epoch);
    assert_eq!(minibatches(&AlgorithmConfig { target_kl: Some(1e9), ..base.clone() }), all);
}
