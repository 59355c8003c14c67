//! An episode the simulator loses (a Python worker that died: `Transition::aborted`) is
//! discarded: its steps are neither trained on nor scored, in rollouts and in evaluation.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use macrpo_core::groups::GroupPlan;
use macrpo_core::ppo::Learner;
use macrpo_core::rollout::{self, ActorRef};
use macrpo_core::{AlgorithmConfig, EvalPolicy};
use macrpo_env::{EnvSpec, MultiAgentEnv, Transition, VecEnv};
use macrpo_native::Navigation;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Navigation that loses its episode at step `abort_at` of its first episode.
struct Losing {
    inner: Navigation,
    abort_at: usize,
    t: usize,
    episodes: usize,
}

impl MultiAgentEnv for Losing {
    fn spec(&self) -> &EnvSpec {
        self.inner.spec()
    }
    fn reset(&mut self, seed: Option<u64>, out: &mut Transition) -> macrpo_env::Result<()> {
        self.t = 0;
        self.episodes += 1;
        self.inner.reset(seed, out)
    }
    fn step(&mut self, actions: &[f32], out: &mut Transition) -> macrpo_env::Result<()> {
        self.t += 1;
        if self.episodes == 1 && self.t == self.abort_at {
            out.agents.iter_mut().for_each(|a| *a = Default::default());
            out.aborted = true;
            return Ok(());
        }
        self.inner.step(actions, out)
    }
}

fn envs(abort_at: usize) -> VecEnv {
    VecEnv::new(vec![
        Box::new(Losing { inner: Navigation::new(Default::default()).unwrap(), abort_at, t: 0, episodes: 0 }),
        Box::new(Navigation::new(Default::default()).unwrap()),
    ])
    .unwrap()
}

#[test]
fn a_lost_episode_is_dropped_from_the_rollout() {
    let mut vec = envs(7);
    vec.reset_all(&[1, 2]).unwrap();
    let algo = AlgorithmConfig { actor_hidden: 8, critic_hidden: 8, sequence_length: 3, ..Default::default() };
    let plan = GroupPlan::resolve(vec.spec(), &algo).unwrap();
    let learner = Learner::new(&algo, &plan, 3, candle_core::DType::F32).unwrap();
    let actor = ActorRef::of(&learner).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let r = rollout::collect(&mut vec, &actor, 60, 3, &mut rng).unwrap();
    assert_eq!(r.discarded_episodes, 1);
    let n = r.agents;
    // Env 0's first 7 steps (the lost episode) are gone; its next episode starts at step 7.
    for t in 0..7 {
        assert!((0..n).all(|k| !r.active[r.index(0, t, k)]), "step {t} kept");
    }
    assert!(r.episode_start[7]);
    assert!((0..n).all(|k| r.active[r.index(0, 7, k)]));
    assert!((0..n).all(|k| r.active[r.index(1, 3, k)]), "the other env is untouched");
    for w in &r.actor[0].windows {
        assert!(w.steps.iter().all(|&i| r.active[i]));
    }
    assert_eq!(r.actor[0].states.len(), r.actor[0].windows.len() * 2 * 8);
    assert!(r.peeks.iter().all(|p| r.active[p.at]));
    // Navigation episodes last 25 steps: env 0 finishes 2 after the lost one (7..32, 32..57), env 1 two.
    assert_eq!(r.episode_scores.len(), 4);
    let mut r = r;
    r.agent_order = vec![(0..n).collect(); 2];
    rollout::evaluate_critic_and_advantages(&mut r, &learner.critic, &learner.layout, &algo).unwrap();
    assert!(r.advantages.iter().all(|a| a.is_finite()));
}

#[test]
fn a_lost_evaluation_episode_is_not_scored_and_another_is_played() {
    let algo = AlgorithmConfig { actor_hidden: 8, critic_hidden: 8, ..Default::default() };
    let mut vec = envs(5);
    let plan = GroupPlan::resolve(vec.spec(), &algo).unwrap();
    let learner = Learner::new(&algo, &plan, 3, candle_core::DType::F32).unwrap();
    let report = macrpo_core::trainer::evaluate(&mut vec, &learner, 4, EvalPolicy::Deterministic, 1).unwrap();
    assert_eq!(report.episodes, 4, "four whole episodes scored");
}
