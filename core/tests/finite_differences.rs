//! Gradients of the actor (eq. 7) and critic (eq. 8) losses against central finite differences
//! on a tiny f64 network over a real navigation rollout, through the LSTM over 3-step windows.
#![allow(clippy::unwrap_used, clippy::expect_used)] // helpers of a test crate panic on failure by design

use candle_core::DType;
use macrpo_core::config::AlgorithmConfig;
use macrpo_core::groups::GroupPlan;
use macrpo_core::policy::ActionHead;
use macrpo_core::ppo::{Learner, gradients};
use macrpo_core::rollout::{self, ActorRef, Rollout};
use macrpo_env::{MultiAgentEnv, VecEnv};
use macrpo_native::{Navigation, NavigationConfig};
use rand::SeedableRng;

mod common;
use common::check;

fn setup() -> (Learner, Rollout, AlgorithmConfig) {
    let envs: Vec<Box<dyn MultiAgentEnv>> = (0..2)
        .map(|_| Box::new(Navigation::new(NavigationConfig::default()).unwrap()) as Box<dyn MultiAgentEnv>)
        .collect();
    let mut vec = VecEnv::new(envs).unwrap();
    vec.reset_all(&[5, 6]).unwrap();
    let cfg = AlgorithmConfig {
        actor_hidden: 4,
        critic_hidden: 5,
        sequence_length: 3,
        entropy_coef: 0.1,
        ..Default::default()
    };
    let head = ActionHead::Categorical { n: 5 };
    let plan = GroupPlan::single(3, 18, head, cfg.actor_hidden, cfg.actor_lr);
    let learner = Learner::new(&cfg, &plan, 3, DType::F64).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
    let actor = ActorRef::of(&learner).unwrap();
    let mut r = rollout::collect(&mut vec, &actor, 30, 3, &mut rng).unwrap();
    r.agent_order = rollout::agent_orders(2, 3, true, &mut rng);
    rollout::evaluate_critic_and_advantages(&mut r, &learner.critic, &learner.layout, &cfg).unwrap();
    // Move the stored log-probs so ratios are away from 1 (the min() kink) yet some are
    // clipped: both regions of eq. 7 are exercised.
    for (i, lp) in r.log_probs.iter_mut().enumerate() {
        *lp += [0.05, -0.08, 0.5, -0.03][i % 4];
    }
    (learner, r, cfg)
}

#[test]
fn actor_loss_gradients_match_finite_differences() {
    let (learner, r, cfg) = setup();
    let ids: Vec<usize> = (0..r.actor[0].windows.len()).step_by(3).collect();
    let (loss, _) = learner.actor_loss(&r, 0, &ids, &cfg).unwrap();
    let params = learner.actors[0].opt.params().to_vec();
    let analytic = gradients(&loss, &params).unwrap();
    let loss_of = |l: &Learner| l.actor_loss(&r, 0, &ids, &cfg).unwrap().0.to_scalar::<f64>().unwrap();
    check(&loss_of, &learner, &params, &analytic);
}

#[test]
fn critic_loss_gradients_match_finite_differences() {
    let (learner, r, cfg) = setup();
    let ids: Vec<usize> = (0..r.critic_windows.len()).step_by(2).collect();
    let loss = learner.critic_loss(&r, &ids, &cfg).unwrap();
    let params = learner.critic_opt.params().to_vec();
    let analytic = gradients(&loss, &params).unwrap();
    let loss_of = |l: &Learner| l.critic_loss(&r, &ids, &cfg).unwrap().to_scalar::<f64>().unwrap();
    check(&loss_of, &learner, &params, &analytic);
}

/// A two-group model (a masked categorical pilot, a Gaussian cargo group) over a rollout whose
/// lives join and leave: both actors' and the critic's gradients against finite differences.
#[test]
fn two_group_gradients_match_finite_differences() {
    use common::relay::Relay;
    let envs: Vec<Box<dyn MultiAgentEnv>> =
        (0..2).map(|_| Box::new(Relay::default()) as Box<dyn MultiAgentEnv>).collect();
    let mut vec = VecEnv::new(envs).unwrap();
    vec.reset_all(&[5, 6]).unwrap();
    let cfg = AlgorithmConfig {
        actor_hidden: 4,
        critic_hidden: 5,
        sequence_length: 3,
        entropy_coef: 0.1,
        ..Default::default()
    };
    let plan = GroupPlan::resolve(vec.spec(), &cfg).unwrap();
    let learner = Learner::new(&cfg, &plan, 3, DType::F64).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
    let actor = ActorRef::of(&learner).unwrap();
    let mut r = rollout::collect(&mut vec, &actor, 20, 3, &mut rng).unwrap();
    r.agent_order = rollout::agent_orders(2, 3, true, &mut rng);
    rollout::evaluate_critic_and_advantages(&mut r, &learner.critic, &learner.layout, &cfg).unwrap();
    for (i, lp) in r.log_probs.iter_mut().enumerate() {
        *lp += [0.05, -0.08, 0.5, -0.03][i % 4];
    }
    for g in 0..2 {
        let ids: Vec<usize> = (0..r.actor[g].windows.len()).collect();
        let (loss, _) = learner.actor_loss(&r, g, &ids, &cfg).unwrap();
        let params = learner.actors[g].opt.params().to_vec();
        let analytic = gradients(&loss, &params).unwrap();
        let loss_of = |l: &Learner| l.actor_loss(&r, g, &ids, &cfg).unwrap().0.to_scalar::<f64>().unwrap();
        check(&loss_of, &learner, &params, &analytic);
    }
    let ids: Vec<usize> = (0..r.critic_windows.len()).collect();
    let loss = learner.critic_loss(&r, &ids, &cfg).unwrap();
    let params = learner.critic_opt.params().to_vec();
    let analytic = gradients(&loss, &params).unwrap();
    let loss_of = |l: &Learner| l.critic_loss(&r, &ids, &cfg).unwrap().to_scalar::<f64>().unwrap();
    check(&loss_of, &learner, &params, &analytic);
}
