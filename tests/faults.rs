//! Faults that must lose nothing and fail loudly: an episode the simulator loses (a Python
//! worker that died: `Transition::aborted`) or that returns NaN or infinite numbers is
//! discarded, its steps neither trained on nor scored; an update with non-finite losses or
//! gradients is skipped; a non-finite network is never checkpointed; damaged metrics files and
//! checkpoints are repaired or set aside on resume, and a run without a usable checkpoint does
//! not silently start again.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use macrpo::run::{self, RunDir};
use macrpo_core::groups::GroupPlan;
use macrpo_core::ppo::Learner;
use macrpo_core::rollout::{self, ActorRef};
use macrpo_core::{AlgorithmConfig, EvalPolicy};
use macrpo_core::{CoreError, Trainer};
use macrpo_env::{EnvError, EnvSpec, MultiAgentEnv, NonFinitePolicy, Transition, VecEnv};
use macrpo_native::Navigation;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};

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

/// Navigation that writes `bad` into agent 1's reward (or, with `in_obs`, its first
/// observation number) at step `at` of its first episode (`at` = 0: at its first reset).
struct NonFiniteAt {
    inner: Navigation,
    at: usize,
    bad: f32,
    in_obs: bool,
    every_episode: bool,
    t: usize,
    episodes: usize,
}

impl NonFiniteAt {
    fn new(at: usize, bad: f32, in_obs: bool) -> Self {
        let inner = Navigation::new(Default::default()).unwrap();
        NonFiniteAt { inner, at, bad, in_obs, every_episode: false, t: 0, episodes: 0 }
    }
    fn spoil(&self, out: &mut Transition) {
        if (self.episodes == 1 || self.every_episode) && self.t == self.at {
            if self.in_obs {
                out.agents[1].obs[0] = self.bad;
            } else {
                out.agents[1].reward = self.bad;
            }
        }
    }
}

impl MultiAgentEnv for NonFiniteAt {
    fn spec(&self) -> &EnvSpec {
        self.inner.spec()
    }
    fn reset(&mut self, seed: Option<u64>, out: &mut Transition) -> macrpo_env::Result<()> {
        self.t = 0;
        self.episodes += 1;
        self.inner.reset(seed, out)?;
        self.spoil(out);
        Ok(())
    }
    fn step(&mut self, actions: &[f32], out: &mut Transition) -> macrpo_env::Result<()> {
        self.t += 1;
        self.inner.step(actions, out)?;
        self.spoil(out);
        Ok(())
    }
}

fn non_finite_envs(env: NonFiniteAt, policy: NonFinitePolicy) -> VecEnv {
    let mut vec = VecEnv::new(vec![Box::new(env), Box::new(Navigation::new(Default::default()).unwrap())]).unwrap();
    vec.set_non_finite(policy);
    vec
}

fn small_learner(vec: &VecEnv) -> (AlgorithmConfig, Learner) {
    let algo = AlgorithmConfig { actor_hidden: 8, critic_hidden: 8, sequence_length: 3, ..Default::default() };
    let plan = GroupPlan::resolve(vec.spec(), &algo).unwrap();
    let learner = Learner::new(&algo, &plan, 3, candle_core::DType::F32).unwrap();
    (algo, learner)
}

#[test]
fn a_nan_reward_or_infinite_observation_discards_the_episode_like_a_lost_one() {
    for (bad, in_obs) in [(f32::NAN, false), (f32::INFINITY, true)] {
        let mut vec = non_finite_envs(NonFiniteAt::new(7, bad, in_obs), NonFinitePolicy::Discard);
        vec.reset_all(&[1, 2]).unwrap();
        let (_, learner) = small_learner(&vec);
        let actor = ActorRef::of(&learner).unwrap();
        let r = rollout::collect(&mut vec, &actor, 60, 3, &mut ChaCha8Rng::seed_from_u64(9)).unwrap();
        assert_eq!(r.discarded_episodes, 1, "bad {bad} in_obs {in_obs}");
        for t in 0..7 {
            assert!((0..r.agents).all(|k| !r.active[r.index(0, t, k)]), "step {t} of the spoiled episode kept");
        }
        assert!(r.episode_start[7], "the env was reset after the spoiled step");
        assert!(r.rewards.iter().all(|x| x.is_finite()) && r.obs.iter().all(|x| x.is_finite()));
    }
}

#[test]
fn with_non_finite_stop_the_error_names_env_agent_and_step() {
    let mut vec = non_finite_envs(NonFiniteAt::new(7, f32::NAN, false), NonFinitePolicy::Stop);
    vec.reset_all(&[1, 2]).unwrap();
    let (_, learner) = small_learner(&vec);
    let agent = vec.spec().agents[1].clone();
    let actor = ActorRef::of(&learner).unwrap();
    let e = rollout::collect(&mut vec, &actor, 60, 3, &mut ChaCha8Rng::seed_from_u64(9)).unwrap_err();
    match &e {
        CoreError::Env(EnvError::NonFinite { index, agent: a, what, step, value, .. }) => {
            assert_eq!((*index, a, what.as_str(), *step), (0, &agent, "reward", 7));
            assert!(value.is_nan());
        }
        other => panic!("not a NonFinite error: {other}"),
    }
    let text = e.to_string();
    assert!(text.contains(&format!("agent {agent}: reward is NaN at step 7")) && text.contains("env 0"), "{text}");
}

#[test]
fn a_reset_with_a_nan_observation_is_retried_or_stops() {
    let mut vec = non_finite_envs(NonFiniteAt::new(0, f32::NAN, true), NonFinitePolicy::Discard);
    vec.reset_all(&[1, 2]).unwrap();
    assert!(vec.slots()[0].current().agents.iter().all(|a| a.obs.iter().all(|x| x.is_finite())));
    let mut vec = non_finite_envs(NonFiniteAt::new(0, f32::NAN, true), NonFinitePolicy::Stop);
    let e = vec.reset_all(&[1, 2]).unwrap_err().to_string();
    assert!(e.contains("observation[0] is NaN at step 0"), "{e}");
}

#[test]
fn an_evaluation_env_that_loses_every_episode_stops_evaluation_instead_of_looping() {
    let mut env = NonFiniteAt::new(3, f32::NAN, false);
    env.every_episode = true;
    let mut vec = non_finite_envs(env, NonFinitePolicy::Discard);
    let (_, learner) = small_learner(&vec);
    let e = macrpo_core::trainer::evaluate(&mut vec, &learner, 4, EvalPolicy::Deterministic, 1).unwrap_err();
    assert!(
        matches!(e, CoreError::EpisodesLost { env: 0, count } if count == macrpo_core::trainer::MAX_LOST_IN_A_ROW),
        "{e}"
    );
}

#[test]
fn an_update_with_nan_gradients_is_skipped_and_the_weights_stay() {
    let mut vec = envs(usize::MAX);
    vec.reset_all(&[1, 2]).unwrap();
    let (algo, mut learner) = small_learner(&vec);
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let mut r = rollout::collect(&mut vec, &ActorRef::of(&learner).unwrap(), 60, 3, &mut rng).unwrap();
    r.agent_order = vec![(0..r.agents).collect(); 2];
    rollout::evaluate_critic_and_advantages(&mut r, &learner.critic, &learner.layout, &algo).unwrap();
    // A NaN advantage makes the actor's loss and gradients NaN; the critic's stay finite.
    r.advantages.iter_mut().for_each(|a| *a = f32::NAN);
    let weights = |l: &Learner, prefix: &str| -> Vec<Vec<f32>> {
        macrpo_core::checkpoint::learner_tensors(l)
            .unwrap()
            .iter()
            .filter(|(n, _)| n.starts_with(prefix))
            .map(|(_, t)| t.flatten_all().unwrap().to_vec1().unwrap())
            .collect()
    };
    let (actor_before, critic_before) = (weights(&learner, "actors."), weights(&learner, "critic."));
    let stats = learner.update(&r, &algo, &mut rng, 0, &AtomicBool::new(false)).unwrap().unwrap();
    assert!(stats.minibatches > 0);
    assert_eq!(stats.skipped_actor_steps, stats.minibatches, "every actor step had NaN gradients");
    assert_eq!(stats.skipped_critic_steps, 0);
    assert!(stats.actor_loss.is_nan() && stats.critic_loss.is_finite());
    assert_eq!(weights(&learner, "actors."), actor_before, "a skipped step moved the actor");
    assert_eq!(learner.actors[0].opt.step, 0, "Adam counted a skipped step");
    assert_ne!(weights(&learner, "critic."), critic_before, "the critic's finite steps were taken");
}

#[test]
fn a_network_with_nan_weights_is_never_checkpointed() {
    let s = common::tiny(&[]);
    let trainer = run::trainer_for(&s).unwrap();
    let p = &trainer.learner.critic_opt.params()[0];
    let shape = p.var.as_tensor().dims().to_vec();
    let n: usize = shape.iter().product();
    p.var.set(&candle_core::Tensor::from_vec(vec![f32::NAN; n], shape, &candle_core::Device::Cpu).unwrap()).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("c.safetensors");
    match trainer.save(&path, "").unwrap_err() {
        CoreError::NonFiniteWeights { tensor, iteration } => {
            assert_eq!(iteration, 0);
            assert!(tensor.starts_with("critic."), "{tensor}");
        }
        other => panic!("{other}"),
    }
    assert!(!path.exists() && !tmp.path().join("c.safetensors.tmp").exists());
}

fn trained(s: &macrpo::scenario::Scenario, dir: &Path, stop_after: usize) -> RunDir {
    let d = RunDir::create(s, Some(dir)).unwrap();
    let stop = AtomicBool::new(false);
    run::train(&d, &stop, &mut |r, _| {
        if r.iteration == stop_after {
            stop.store(true, Ordering::SeqCst);
        }
    })
    .unwrap();
    // Returned as a reader, as a later process sees it: the lock goes with this one.
    RunDir::open(&d.path).unwrap()
}

fn resume(d: &RunDir) -> anyhow::Result<run::TrainOutcome> {
    run::train(&RunDir::open(&d.path).unwrap(), &AtomicBool::new(false), &mut |_, _| {})
}

#[test]
fn damaged_metrics_and_checkpoints_are_repaired_on_resume_to_the_uninterrupted_run() {
    let tmp = tempfile::tempdir().unwrap();
    let s = common::tiny(&["run.iterations=3"]);
    let full = trained(&s, &tmp.path().join("full"), 0);
    let want = common::metrics(&full.path);
    assert_eq!(want.len(), 3);
    let metrics = |d: &RunDir| std::fs::read_to_string(d.metrics_path()).unwrap();
    type Damage = fn(&RunDir, &str);
    let cases: [(&str, Damage, bool); 8] = [
        // More rows missing than a kill can cut: damaged, and kept.
        (
            "two rows missing",
            |d, t| std::fs::write(d.metrics_path(), t.lines().next().unwrap().to_string() + "\n").unwrap(),
            true,
        ),
        // Killed between the checkpoint and the row: the row is missing, nothing damaged.
        (
            "row missing",
            |d, t| std::fs::write(d.metrics_path(), &t[..t.trim_end().rfind('\n').unwrap() + 1]).unwrap(),
            false,
        ),
        ("cut inside a row", |d, t| std::fs::write(d.metrics_path(), &t[..t.len() - 7]).unwrap(), true),
        ("emptied", |d, _| std::fs::write(d.metrics_path(), "").unwrap(), false),
        ("header lost", |d, t| std::fs::write(d.metrics_path(), &t[t.find('\n').unwrap() + 1..]).unwrap(), true),
        ("deleted", |d, _| std::fs::remove_file(d.metrics_path()).unwrap(), false),
        // The newest checkpoint lost (a resume redoes iteration 2: its row is dropped first).
        ("newest checkpoint gone", |d, _| std::fs::remove_file(d.checkpoint_path(2)).unwrap(), false),
        ("newest checkpoint torn", |d, _| std::fs::write(d.checkpoint_path(2), b"not a checkpoint").unwrap(), false),
    ];
    for (name, spoil, kept_aside) in cases {
        let d = trained(&s, &tmp.path().join(name.replace(' ', "-")), 2);
        assert_eq!(common::metrics(&d.path).len(), 2, "{name}");
        spoil(&d, &metrics(&d));
        let out = resume(&d).unwrap_or_else(|e| panic!("{name}: {e:#}"));
        assert_eq!(out.iteration, 3, "{name}");
        assert_eq!(common::metrics(&d.path), want, "{name}: resumed metrics differ from the uninterrupted run's");
        assert_eq!(d.path.join("metrics.csv.damaged").exists(), kept_aside, "{name}");
        let from_csv = macrpo::record::metrics_mcap(
            &run::read_metrics(&d.metrics_path()).unwrap(),
            &run::read_eval_metrics(&d.eval_metrics_path()).unwrap(),
            &run::read_eval_metrics(&d.train_metrics_path()).unwrap(),
        )
        .unwrap();
        assert!(std::fs::read(d.metrics_mcap_path()).unwrap() == from_csv, "{name}: metrics.mcap is not the CSV's");
    }
    let torn = tmp.path().join("newest-checkpoint-torn/checkpoints/iter-000002.safetensors.damaged");
    assert!(torn.exists(), "the torn checkpoint was not kept aside");
}

#[test]
fn a_run_without_a_usable_checkpoint_does_not_start_again() {
    let tmp = tempfile::tempdir().unwrap();
    let s = common::tiny(&["run.iterations=3"]);
    let d = trained(&s, &tmp.path().join("gone"), 2);
    for (_, p) in d.checkpoints().unwrap() {
        std::fs::remove_file(p).unwrap();
    }
    let e = format!("{:#}", resume(&d).unwrap_err());
    assert!(e.contains("holds 2 rows of metrics but no checkpoint"), "{e}");
    let d = trained(&s, &tmp.path().join("torn"), 2);
    for (_, p) in d.checkpoints().unwrap() {
        std::fs::write(p, b"torn").unwrap();
    }
    let e = format!("{:#}", resume(&d).unwrap_err());
    assert!(e.contains("no checkpoint in") && e.contains("all damaged") && e.contains("iter-000002"), "{e}");
    assert_eq!(common::metrics(&d.path).len(), 2, "the metrics were touched");
}

#[test]
fn a_checkpoint_without_records_adopts_intact_metrics_and_refuses_damaged_ones() {
    let tmp = tempfile::tempdir().unwrap();
    let s = common::tiny(&["run.iterations=3"]);
    let full = trained(&s, &tmp.path().join("full"), 0);
    for case in ["intact", "damaged", "last row missing"] {
        let d = trained(&s, &tmp.path().join(case.replace(' ', "-")), 2);
        // Rewrite the checkpoints as a version before records wrote them.
        for (_, ckpt) in d.checkpoints().unwrap() {
            let loaded = macrpo_core::checkpoint::load(&ckpt).unwrap();
            let mut t: Trainer = run::trainer_for(&s).unwrap();
            t.restore(&loaded).unwrap();
            t.records.clear();
            t.save(&ckpt, &loaded.meta.scenario).unwrap();
        }
        if case == "last row missing" {
            // That version appended the row after the checkpoint: a kill between the two left
            // checkpoint 2 with one row; the resume goes back to checkpoint 1.
            let text = std::fs::read_to_string(d.metrics_path()).unwrap();
            std::fs::write(d.metrics_path(), &text[..text.trim_end().rfind('\n').unwrap() + 1]).unwrap();
            resume(&d).unwrap();
            assert_eq!(common::metrics(&d.path), common::metrics(&full.path));
        } else if case == "damaged" {
            let text = std::fs::read_to_string(d.metrics_path()).unwrap();
            std::fs::write(d.metrics_path(), &text[..text.len() - 5]).unwrap();
            let e = format!("{:#}", resume(&d).unwrap_err());
            assert!(e.contains("metrics.csv is damaged") && e.contains("kept no copy"), "{e}");
        } else {
            resume(&d).unwrap();
            assert_eq!(common::metrics(&d.path), common::metrics(&full.path));
        }
    }
}
