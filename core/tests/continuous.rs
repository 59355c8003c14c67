//! The Gaussian head end to end on a small continuous env: its loss gradients (log-std
//! included) against finite differences, and learning that beats the random policy.
#![allow(clippy::unwrap_used, clippy::expect_used)] // helpers of a test crate panic on failure by design

use candle_core::{DType, Tensor};
use macrpo_core::config::{AlgorithmConfig, LrSchedule};
use macrpo_core::groups::GroupPlan;
use macrpo_core::policy::ActionHead;
use macrpo_core::ppo::{Learner, gradients};
use macrpo_core::rollout::{self, ActorRef};
use macrpo_core::{EvalPolicy, RunConfig, Trainer};
use macrpo_env::{AgentStep, EnvSpec, MultiAgentEnv, Space, Transition, VecEnv};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::sync::atomic::AtomicBool;

mod common;
use common::check;

/// Two agents on a line must each reach its own target; action = velocity in [-1, 1] (clipped),
/// reward = -|x - target|; agent 1 terminates when it is within 0.05 of its target (it leaves
/// early), both are truncated after 20 steps.
struct Line {
    spec: EnvSpec,
    rng: ChaCha8Rng,
    x: [f32; 2],
    goal: [f32; 2],
    t: usize,
    gone: [bool; 2],
}

impl Line {
    fn new() -> Self {
        Line {
            spec: EnvSpec {
                name: "line".into(),
                agents: vec!["a".into(), "b".into()],
                observation_spaces: vec![Space::uniform_box(2, -5.0, 5.0); 2],
                action_spaces: vec![Space::uniform_box(1, -1.0, 1.0); 2],
                groups: Vec::new(),
                idle_steps: false,
            },
            rng: ChaCha8Rng::seed_from_u64(0),
            x: [0.0; 2],
            goal: [0.0; 2],
            t: 0,
            gone: [false; 2],
        }
    }
    fn obs(&self, k: usize) -> Vec<f32> {
        vec![self.x[k], self.goal[k] - self.x[k]]
    }
}

impl MultiAgentEnv for Line {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }
    fn reset(&mut self, seed: Option<u64>, out: &mut Transition) -> macrpo_env::Result<()> {
        if let Some(s) = seed {
            self.rng = ChaCha8Rng::seed_from_u64(s);
        }
        for k in 0..2 {
            self.x[k] = self.rng.random_range(-1.0..1.0);
            self.goal[k] = self.rng.random_range(-1.0..1.0);
        }
        self.t = 0;
        self.gone = [false; 2];
        *out = Transition::with_agents(2);
        for k in 0..2 {
            out.agents[k] = AgentStep { active: true, obs: self.obs(k), ..Default::default() };
        }
        Ok(())
    }
    fn step(&mut self, actions: &[f32], out: &mut Transition) -> macrpo_env::Result<()> {
        self.t += 1;
        *out = Transition::with_agents(2);
        for (k, action) in actions.iter().enumerate().take(2) {
            if self.gone[k] {
                continue;
            }
            self.x[k] += 0.25 * action.clamp(-1.0, 1.0);
            let d = (self.x[k] - self.goal[k]).abs();
            let terminated = k == 1 && d < 0.05;
            self.gone[k] = terminated || self.t >= 20;
            out.agents[k] = AgentStep {
                active: true,
                obs: self.obs(k),
                reward: -d,
                terminated,
                truncated: !terminated && self.t >= 20,
                ..Default::default()
            };
        }
        Ok(())
    }
}

fn make(_: usize) -> macrpo_env::Result<Box<dyn MultiAgentEnv>> {
    Ok(Box::new(Line::new()))
}

#[test]
fn gaussian_loss_gradients_match_finite_differences() {
    let mut vec = VecEnv::new(vec![make(0).unwrap(), make(1).unwrap()]).unwrap();
    vec.reset_all(&[3, 4]).unwrap();
    let cfg = AlgorithmConfig { actor_hidden: 3, critic_hidden: 3, sequence_length: 4, ..Default::default() };
    let head = ActionHead::Gaussian { dim: 1 };
    let plan = GroupPlan::single(2, 2, head, cfg.actor_hidden, cfg.actor_lr);
    let learner = Learner::new(&cfg, &plan, 5, DType::F64).unwrap();
    learner.actors[0]
        .log_std
        .as_ref()
        .unwrap()
        .set(&Tensor::new(&[-0.3f64], &candle_core::Device::Cpu).unwrap())
        .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let actor = ActorRef::of(&learner).unwrap();
    let mut r = rollout::collect(&mut vec, &actor, 30, 4, &mut rng).unwrap();
    r.agent_order = rollout::agent_orders(2, 2, true, &mut rng);
    rollout::evaluate_critic_and_advantages(&mut r, &learner.critic, &learner.layout, &cfg).unwrap();
    assert!(r.terminated.iter().any(|t| *t) || r.truncated.iter().any(|t| *t));
    for (i, lp) in r.log_probs.iter_mut().enumerate() {
        *lp += [0.04, -0.07, 0.6][i % 3];
    }
    let ids: Vec<usize> = (0..r.actor[0].windows.len()).collect();
    let loss_of = |l: &Learner| l.actor_loss(&r, 0, &ids, &cfg).unwrap().0.to_scalar::<f64>().unwrap();
    let (loss, _) = learner.actor_loss(&r, 0, &ids, &cfg).unwrap();
    let params = learner.actors[0].opt.params().to_vec();
    assert_eq!(params.last().unwrap().name, "log_std");
    let grads = gradients(&loss, &params).unwrap();
    check(&loss_of, &learner, &params, &grads);
}

#[test]
fn gaussian_policy_learns_to_reach_its_target() {
    let algo = AlgorithmConfig {
        actor_hidden: 16,
        critic_hidden: 16,
        batch_windows: 100,
        epochs: 4,
        actor_lr: 3e-3,
        critic_lr: 3e-3,
        lr_schedule: LrSchedule::Constant,
        sequence_length: 5,
        entropy_coef: 0.0,
        initial_log_std: -0.5,
        ..Default::default()
    };
    let run = RunConfig { envs: 8, steps_per_iteration: 100, iterations: 30, eval_episodes: 40, ..Default::default() };
    let mut t = Trainer::new(algo, run, &make).unwrap();
    let random = t.evaluate(40, EvalPolicy::Random).unwrap().mean;
    let stop = AtomicBool::new(false);
    let mut scores = Vec::new();
    for _ in 0..30 {
        let score = t.iterate(&stop).unwrap().unwrap().eval.unwrap().mean;
        scores.push(score);
        if score > 0.5 * random {
            return;
        }
    }
    panic!("random {random:.2}, scores {scores:.2?}");
}

/// The largest log-std of the trained actor after `iterations` with an entropy bonus strong
/// enough to widen the policy, and the bound `max_log_std`.
fn widest_log_std_after_training(max_log_std: Option<f64>, iterations: usize) -> f32 {
    let algo = AlgorithmConfig {
        actor_hidden: 8,
        critic_hidden: 8,
        batch_windows: 50,
        epochs: 2,
        actor_lr: 3e-2,
        critic_lr: 3e-3,
        lr_schedule: LrSchedule::Constant,
        sequence_length: 5,
        entropy_coef: 1.0,
        initial_log_std: -0.5,
        max_log_std,
        ..Default::default()
    };
    let run = RunConfig { envs: 4, steps_per_iteration: 50, iterations, eval_every: 100, ..Default::default() };
    let mut t = Trainer::new(algo, run, &make).unwrap();
    let stop = AtomicBool::new(false);
    let mut widest = f32::NEG_INFINITY;
    for _ in 0..iterations {
        t.iterate(&stop).unwrap().unwrap();
        let log_std = t.learner.actors[0].log_std_host().unwrap();
        widest = widest.max(log_std.into_iter().fold(f32::NEG_INFINITY, f32::max));
    }
    widest
}

#[test]
fn max_log_std_bounds_the_policy_the_entropy_bonus_widens() {
    // Unbounded, the entropy bonus (coefficient 1; a step rewards minus a distance below 2) moves
    // the log-std up from -0.5 by about the learning rate a minibatch step: 16 steps of 0.03.
    let free = widest_log_std_after_training(None, 4);
    assert!(free > -0.2, "unbounded log-std only reached {free}");
    // Bounded at -0.3: the projection holds it there, and it reaches the bound.
    let bounded = widest_log_std_after_training(Some(-0.3), 4);
    assert!((-0.3 - 1e-6..=-0.3 + 1e-6).contains(&(bounded as f64)), "bounded log-std {bounded}");
}

/// Records the first step's actions of every row, then stops.
struct FirstActions(Vec<f32>);

impl macrpo_core::episode::Hooks for FirstActions {
    fn acted(&mut self, driver: &macrpo_core::episode::Driver<'_>) -> macrpo_core::Result<()> {
        for row in 0..driver.envs() * driver.agents() {
            self.0.extend_from_slice(driver.action(row));
        }
        Ok(())
    }
    fn stepped(&mut self, _: &macrpo_core::episode::Driver<'_>, _: &VecEnv) -> macrpo_core::Result<bool> {
        Ok(false)
    }
}

/// The first actions `choice` plays on four Line envs reset from the same seeds.
fn first_actions(learner: &Learner, choice: macrpo_core::episode::Choice) -> Vec<f32> {
    let mut vec = VecEnv::new((0..4).map(|e| make(e).unwrap()).collect()).unwrap();
    vec.reset_all(&[1, 2, 3, 4]).unwrap();
    let actor = ActorRef::of(learner).unwrap();
    let mut driver = macrpo_core::episode::Driver::new(&actor, 4).unwrap();
    let mut hooks = FirstActions(Vec::new());
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    macrpo_core::episode::play(&mut vec, &mut driver, choice, &mut rng, &mut hooks).unwrap();
    hooks.0
}

#[test]
fn expected_evaluation_plays_the_mean_action_after_the_envs_clip() {
    use macrpo_core::episode::Choice;
    // Deviation 2 on the Line env's [-1, 1] velocity: the clipped samples average far less than
    // the mean (E[clip] is about 0.38 mu for small mu).
    let cfg = AlgorithmConfig { actor_hidden: 4, critic_hidden: 4, initial_log_std: 2.0f64.ln(), ..Default::default() };
    let plan = GroupPlan::single(2, 2, ActionHead::Gaussian { dim: 1 }, 4, cfg.actor_lr);
    let learner = Learner::new(&cfg, &plan, 5, DType::F32).unwrap();
    let means = first_actions(&learner, Choice::Mode);
    let expected = first_actions(&learner, Choice::Expected);
    assert_eq!(means.len(), 8);
    for (mu, e) in means.iter().zip(&expected) {
        let want = macrpo_core::policy::expected_clipped(*mu as f64, 2.0, -1.0, 1.0);
        assert!((*e as f64 - want).abs() < 1e-6, "mean {mu}: played {e}, E[clip] {want}");
        assert!(e.abs() < 0.6 * mu.abs() && e * mu >= 0.0, "mean {mu}: played {e}");
    }
    // A small run of `iterations` that evaluates with `eval_action` after each: its reports.
    let trained = |eval_action, iterations| {
        let run = RunConfig {
            envs: 4,
            steps_per_iteration: 40,
            iterations,
            eval_episodes: 8,
            eval_action,
            ..Default::default()
        };
        let algo = AlgorithmConfig {
            actor_hidden: 4,
            critic_hidden: 4,
            batch_windows: 8,
            initial_log_std: 2.0f64.ln(),
            ..Default::default()
        };
        let mut t = Trainer::new(algo, run, &make).unwrap();
        let stop = AtomicBool::new(false);
        let reports: Vec<_> = (0..iterations).map(|_| t.iterate(&stop).unwrap().unwrap()).collect();
        (reports, t)
    };
    // A run with run.eval_action = "expected" evaluates that way after its iterations.
    let (reports, mut t) = trained(macrpo_core::EvalAction::Expected, 1);
    let logged = reports[0].eval.as_ref().unwrap().mean;
    let expected = t.evaluate(8, EvalPolicy::Expected).unwrap().mean;
    let mode = t.evaluate(8, EvalPolicy::Deterministic).unwrap().mean;
    assert_eq!(logged, expected);
    assert_ne!(logged, mode);
    // And with run.eval_action = "sample" the policy as trained, from the evaluation's own
    // seeded RNG: the same score at every call, and the training after it unchanged.
    let (sampled, mut t) = trained(macrpo_core::EvalAction::Sample, 2);
    let logged = sampled[1].eval.as_ref().unwrap().mean;
    assert_eq!(logged, t.evaluate(8, EvalPolicy::Stochastic).unwrap().mean);
    assert_eq!(logged, t.evaluate(8, EvalPolicy::Stochastic).unwrap().mean, "seeded: the same at every call");
    assert_ne!(logged, t.evaluate(8, EvalPolicy::Deterministic).unwrap().mean);
    let (by_mode, _) = trained(macrpo_core::EvalAction::Mode, 2);
    let train = |r: &[macrpo_core::trainer::IterationReport]| r.iter().map(|r| r.train_score).collect::<Vec<_>>();
    let losses = |r: &[macrpo_core::trainer::IterationReport]| r.iter().map(|r| r.update.clone()).collect::<Vec<_>>();
    assert_eq!(losses(&sampled), losses(&by_mode), "training does not depend on the evaluation's action");
    assert_eq!(format!("{:?}", train(&sampled)), format!("{:?}", train(&by_mode)));
}
