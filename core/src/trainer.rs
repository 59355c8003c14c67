//! One MACRPO run: iterations of rollout, critic pass and advantage, PPO update, evaluation;
//! checkpoints that resume bit for bit.
//!
//! Every iteration starts all training envs from a fresh reset with seeds drawn from the run's
//! RNG, so the run's whole state is the networks, the optimizers, the iteration counter and that
//! RNG: a resumed run continues exactly as an uninterrupted one. With `run.carry_episodes` an
//! iteration plays on from the previous one's episodes instead ([`rollout::Carry`]), which a
//! checkpoint does not hold: a resumed run starts new episodes.

use crate::checkpoint::{self, CheckpointMeta, CurriculumState, FORMAT_VERSION, GroupMeta};
use crate::config::{AlgorithmConfig, RewardScaleMode};
use crate::episode::{Choice, Driver, Hooks, play};
use crate::groups::GroupPlan;
use crate::ppo::{Learner, UpdateStats};
use crate::reward_scale::RewardScale;
use crate::rollout::{self, ActorRef};
use crate::{CoreError, Result};
use candle_core::DType;
use macrpo_env::{FieldError, MultiAgentEnv, NonFinitePolicy, VecEnv};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// The `[run]` section of a scenario: how much to collect, for how long, with which seed and
/// threads. (Where the run directory goes is the CLI's `[output]` section.)
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct RunConfig {
    /// Parallel training envs E.
    pub envs: usize,
    /// Steps T each env runs per iteration.
    pub steps_per_iteration: usize,
    /// Iterations to train.
    pub iterations: usize,
    /// Seed of everything random in the run.
    pub seed: u64,
    /// Evaluation episodes after each iteration (0 = no evaluation).
    pub eval_episodes: usize,
    /// Evaluate every this many iterations (the last one always).
    pub eval_every: usize,
    /// Threads for env stepping (0 = one per core).
    pub threads: usize,
    /// Threads of the learner (the fused kernels spread each minibatch over them; candle's stock
    /// ops read the same number). 0 = one per core, the default (BENCHMARKS.md has the update's
    /// time on 1 and 2 threads). Same thread count, same results.
    pub tensor_threads: usize,
    /// What a NaN or infinite reward or observation from the simulator does: `discard` warns
    /// (naming the env, agent and step) and discards the episode like one whose worker died,
    /// counted in `metrics.csv`'s `discarded_episodes`; `stop` stops the run with that message.
    pub non_finite: NonFinitePolicy,
    /// The action the evaluations after training iterations play (and `macrpo eval` and
    /// `record` by default): `mode`, the argmax or the Gaussian's mean (the paper's);
    /// `expected`, for a Gaussian head the mean of its samples after the env clips them to the
    /// action space, `E[clip(a, low, high)]` per dimension, the torque or steering a sampling
    /// policy applies on average (a categorical head still takes its argmax); or `sample`, the
    /// policy as trained, sampling from the evaluation's own seeded RNG. A wide Gaussian
    /// trained against a clipping env plays a different controller with `mode`: at mean 0.8
    /// and deviation 1 in [-1, 1] the mean applies 0.8 where the samples apply 0.51 on average
    /// (reports/multiwalker). It picks the best checkpoint too, being what is evaluated.
    pub eval_action: EvalAction,
    /// Whether episodes run on across iterations. `false` (the default): every iteration resets
    /// every training env and plays `steps_per_iteration` steps from the episodes' starts, so
    /// a resumed run repeats an uninterrupted one bit for bit, but what comes after step
    /// `steps_per_iteration` of a longer episode is never trained on. `true`: an iteration plays
    /// on from where the previous one stopped (the envs, the actors' and the critic's recurrent
    /// states, the scores), as cleanrl's recurrent PPO does; the first iteration of a run, and
    /// of a resumed run or a new curriculum stage, starts new episodes (a Python simulator's
    /// state cannot go into a checkpoint), so a resume restarts the episodes under way.
    pub carry_episodes: bool,
    /// Where the env workers of a Python-hosted kind (SUMO, PettingZoo, highway-env) run: on
    /// this machine (the default) or as actors of a Ray cluster (`[run.cluster]`,
    /// docs/cluster.md). The same seed gives the same run either way.
    pub cluster: macrpo_env::ClusterConfig,
}

/// Which action evaluation plays (`run.eval_action`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum EvalAction {
    /// The argmax or the Gaussian's mean (the paper's evaluation).
    #[default]
    Mode,
    /// The argmax, or the Gaussian's expected action after the env's clip.
    Expected,
    /// Actions sampled from the policy, the policy PPO trains and the training episodes play,
    /// from the evaluation's own seeded RNG (the same seed every evaluation, so evaluations
    /// stay reproducible and training does not depend on it).
    Sample,
}

impl EvalAction {
    /// The evaluation policy it names.
    pub fn policy(self) -> EvalPolicy {
        match self {
            EvalAction::Mode => EvalPolicy::Deterministic,
            EvalAction::Expected => EvalPolicy::Expected,
            EvalAction::Sample => EvalPolicy::Stochastic,
        }
    }
}

impl Default for RunConfig {
    fn default() -> Self {
        RunConfig {
            envs: 20,
            steps_per_iteration: 2500,
            iterations: 601,
            seed: 1,
            eval_episodes: 100,
            eval_every: 1,
            threads: 0,
            tensor_threads: 0,
            non_finite: NonFinitePolicy::Discard,
            eval_action: EvalAction::Mode,
            carry_episodes: false,
            cluster: macrpo_env::ClusterConfig::default(),
        }
    }
}

impl RunConfig {
    /// Checks ranges; the field is relative to `[run]`.
    pub fn validate(&self) -> std::result::Result<(), FieldError> {
        for (f, v) in [
            ("envs", self.envs),
            ("steps_per_iteration", self.steps_per_iteration),
            ("iterations", self.iterations),
            ("eval_every", self.eval_every),
        ] {
            if v == 0 {
                return Err(FieldError::new(f, "must be at least 1"));
            }
        }
        if self.envs > 4096 {
            return Err(FieldError::new("envs", "must be at most 4096"));
        }
        self.cluster.validate().map_err(|e| FieldError::new(format!("cluster.{}", e.field), e.message))?;
        Ok(())
    }

    /// Evaluation envs of a run: one per evaluation episode, at most one per training env, at
    /// least one.
    pub fn eval_envs(&self) -> usize {
        self.eval_episodes.clamp(1, self.envs)
    }
}

/// Score statistics of evaluation episodes (score = sum of all agents' rewards), and the means
/// of the env's episode metrics ([`macrpo_env::MultiAgentEnv::episode_metrics`]).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct EvalReport {
    /// Episodes played.
    pub episodes: usize,
    /// Mean score.
    pub mean: f64,
    /// Standard deviation (population).
    pub std: f64,
    /// Lowest score.
    pub min: f64,
    /// Highest score.
    pub max: f64,
    /// Per metric name, its mean over the episodes that report a finite value, and how many did.
    pub metrics: Vec<(String, f64, usize)>,
}

impl EvalReport {
    /// Statistics of `scores`.
    pub fn of(scores: &[f64]) -> Self {
        let n = scores.len().max(1) as f64;
        let mean = scores.iter().sum::<f64>() / n;
        let var = scores.iter().map(|s| (s - mean).powi(2)).sum::<f64>() / n;
        EvalReport {
            episodes: scores.len(),
            mean,
            std: var.sqrt(),
            min: scores.iter().cloned().fold(f64::INFINITY, f64::min),
            max: scores.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
            metrics: Vec::new(),
        }
    }

    /// With the means of per-episode metrics (NaN values left out).
    pub fn with_metrics(mut self, episodes: &[Vec<(String, f64)>]) -> Self {
        self.metrics = episode_metric_means(episodes);
        self
    }

    /// The mean of metric `name`, if any episode reported it.
    pub fn metric(&self, name: &str) -> Option<f64> {
        self.metrics.iter().find(|(n, _, _)| n == name).map(|(_, v, _)| *v)
    }
}

/// Per metric name (in the order the episodes first report them), its mean over the episodes
/// that report a finite value, and how many did.
pub fn episode_metric_means(episodes: &[Vec<(String, f64)>]) -> Vec<(String, f64, usize)> {
    let mut names: Vec<&str> = Vec::new();
    for (name, _) in episodes.iter().flatten() {
        if !names.contains(&name.as_str()) {
            names.push(name);
        }
    }
    names
        .into_iter()
        .map(|name| {
            let vals: Vec<f64> = episodes
                .iter()
                .flat_map(|ep| ep.iter().filter(|(n, _)| n == name).map(|(_, v)| *v))
                .filter(|v| v.is_finite())
                .collect();
            let mean = if vals.is_empty() { f64::NAN } else { vals.iter().sum::<f64>() / vals.len() as f64 };
            (name.to_string(), mean, vals.len())
        })
        .collect()
}

/// How evaluation picks actions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EvalPolicy {
    /// The actor's argmax or mean.
    Deterministic,
    /// The actor's argmax, or for a Gaussian head its expected applied action: the mean of
    /// its samples after the env's clip to the action space (`run.eval_action = "expected"`).
    Expected,
    /// The actor, sampling.
    Stochastic,
    /// Uniformly random actions (the baseline).
    Random,
}

/// What one iteration did.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct IterationReport {
    /// Iterations completed, this one included.
    pub iteration: usize,
    /// Env steps collected so far.
    pub env_steps: u64,
    /// Seconds collecting the rollout.
    pub rollout_s: f64,
    /// Seconds in the critic pass and eq. 3-6.
    pub advantage_s: f64,
    /// Seconds in the PPO update.
    pub update_s: f64,
    /// Seconds evaluating.
    pub eval_s: f64,
    /// Actor learning rate used.
    pub actor_lr: f64,
    /// Critic learning rate used.
    pub critic_lr: f64,
    /// Mean score of the training episodes that ended in the rollout.
    pub train_score: f64,
    /// The env's episode metrics over the same training episodes (sampled actions), as
    /// [`EvalReport::metrics`]: name, mean over the episodes reporting a finite value, count.
    pub train_metrics: Vec<(String, f64, usize)>,
    /// Training episodes the simulator lost (a worker died) and whose steps were discarded.
    pub discarded_episodes: usize,
    /// Envs whose episode outlasted the whole rollout ([`rollout::Rollout::outlasting_episodes`]): each
    /// iteration starts new episodes, so their steps after `run.steps_per_iteration` are
    /// never trained on. Always 0 with `run.carry_episodes`.
    pub outlasting_episodes: usize,
    /// The critic's explained variance on this iteration's rollout, before the update
    /// ([`crate::ppo::explained_variance`] of its values and returns over the agents' active
    /// steps): 1 when the values predict the returns, 0 or below when they predict no better
    /// than their mean; NaN when the returns do not vary.
    #[serde(default)]
    pub explained_variance: f64,
    /// Update statistics.
    pub update: UpdateStats,
    /// Evaluation, when one ran.
    pub eval: Option<EvalReport>,
}

/// A training run in memory.
pub struct Trainer {
    /// Algorithm settings.
    pub algo: AlgorithmConfig,
    /// Run settings.
    pub run: RunConfig,
    /// Networks and optimizers.
    pub learner: Learner,
    envs: VecEnv,
    eval_envs: VecEnv,
    rng: ChaCha8Rng,
    /// Iterations completed.
    pub iteration: usize,
    /// Env steps collected.
    pub env_steps: u64,
    /// Where the run is in its scenario's curriculum (kept by whoever drives the run, saved in
    /// and restored from checkpoints).
    pub curriculum: CurriculumState,
    /// Text files kept in step with the checkpoints, by name (kept by whoever drives the run:
    /// [`CheckpointMeta::records`]).
    pub records: std::collections::BTreeMap<String, String>,
    /// The episodes under way that the next iteration plays on (`run.carry_episodes`); `None`:
    /// it resets every env.
    carry: Option<rollout::Carry>,
    /// The running scale of the rewards learning sees (`algorithm.reward_scale`); `None`: the
    /// env's rewards as they are.
    reward_scale: Option<RewardScale>,
}

impl std::fmt::Debug for Trainer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Trainer").field("iteration", &self.iteration).field("env_steps", &self.env_steps).finish()
    }
}

/// Makes env `index` of a run: training env `index` below `run.envs`, evaluation env
/// `index - run.envs` above (a [`macrpo_env::EnvFactory`] fits). Called from several threads
/// at once: envs are made in parallel (a Python simulator's start takes most of a second).
pub type EnvFactory<'a> = &'a (dyn Fn(usize) -> macrpo_env::Result<Box<dyn MultiAgentEnv>> + Sync);

/// The evaluation envs of `run` from `make_env`: indices `run.envs..run.envs + run.eval_envs()`.
pub fn eval_envs(run: &RunConfig, make_env: EnvFactory<'_>) -> Result<VecEnv> {
    envs_in(run.envs..run.envs + run.eval_envs(), make_env)
}

fn envs_in(indices: std::ops::Range<usize>, make_env: EnvFactory<'_>) -> Result<VecEnv> {
    use rayon::prelude::*;
    let envs = indices.into_par_iter().with_max_len(1).map(make_env).collect::<macrpo_env::Result<Vec<_>>>()?;
    Ok(VecEnv::new(envs)?)
}

/// The training envs (`0..run.envs`) and evaluation envs of `run`, with its non-finite policy.
fn run_envs(run: &RunConfig, make_env: EnvFactory<'_>) -> Result<(VecEnv, VecEnv)> {
    let mut envs = envs_in(0..run.envs, make_env)?;
    let mut eval = eval_envs(run, make_env)?;
    envs.set_non_finite(run.non_finite);
    eval.set_non_finite(run.non_finite);
    Ok((envs, eval))
}

/// The networks a new run of `run` starts from (seeded from `run.seed`), and the run's RNG
/// after drawing their seed: the untrained policy of that run (`macrpo eval --untrained`).
pub fn untrained_learner(algo: &AlgorithmConfig, run: &RunConfig, plan: &GroupPlan) -> Result<(Learner, ChaCha8Rng)> {
    let mut rng = ChaCha8Rng::seed_from_u64(run.seed);
    let net_seed: u64 = rng.random();
    let mut learner = Learner::new(algo, plan, net_seed, DType::F32)?;
    learner.set_threads(run.tensor_threads)?;
    Ok((learner, rng))
}

impl Trainer {
    /// A new run: fresh networks seeded from `run.seed`.
    pub fn new(algo: AlgorithmConfig, run: RunConfig, make_env: EnvFactory<'_>) -> Result<Self> {
        algo.validate().map_err(|e| e.within("algorithm"))?;
        run.validate().map_err(|e| e.within("run"))?;
        let (envs, eval_envs) = run_envs(&run, make_env)?;
        let plan = GroupPlan::resolve(envs.spec(), &algo)?;
        let (learner, rng) = untrained_learner(&algo, &run, &plan)?;
        let reward_scale = (algo.reward_scale == RewardScaleMode::ReturnStd).then(RewardScale::default);
        Ok(Trainer {
            algo,
            run,
            learner,
            envs,
            eval_envs,
            rng,
            iteration: 0,
            env_steps: 0,
            curriculum: CurriculumState::default(),
            records: Default::default(),
            carry: None,
            reward_scale,
        })
    }

    /// Rebuilds the training and evaluation envs from `make_env` (a curriculum stage changed
    /// their settings); the networks, optimizers and RNG stay. The new envs must have the same
    /// agents, groups and spaces.
    pub fn replace_envs(&mut self, make_env: EnvFactory<'_>) -> Result<()> {
        let (envs, eval_envs) = run_envs(&self.run, make_env)?;
        let (old, new) = (self.envs.spec(), envs.spec());
        if old.agents != new.agents || GroupPlan::resolve(new, &self.algo)? != self.learner.plan {
            return Err(CoreError::Config(FieldError::new(
                "env",
                format!("the new env settings change the agents or spaces of `{}`", old.name),
            )));
        }
        self.envs = envs;
        self.eval_envs = eval_envs;
        self.carry = None;
        Ok(())
    }

    /// The env spec.
    pub fn spec(&self) -> &macrpo_env::EnvSpec {
        self.envs.spec()
    }

    /// One iteration. Returns `None` (and leaves the weights of a partial update behind, so
    /// do not save them) when `stop` was raised mid-way.
    pub fn iterate(&mut self, stop: &AtomicBool) -> Result<Option<IterationReport>> {
        let cfg = &self.algo;
        let mut report = IterationReport {
            actor_lr: cfg.learning_rate(cfg.actor_lr, self.iteration),
            critic_lr: cfg.learning_rate(cfg.critic_lr, self.iteration),
            ..Default::default()
        };
        let t0 = Instant::now();
        // Episodes go on from the previous iteration (`run.carry_episodes`), or start anew.
        let carried = if self.run.carry_episodes { self.carry.take() } else { None };
        let was_carried = carried.is_some();
        if carried.is_none() {
            let seeds: Vec<u64> = (0..self.envs.len()).map(|_| self.rng.random()).collect();
            self.envs.reset_all(&seeds)?;
        }
        let order = rollout::agent_orders(
            self.envs.len(),
            self.envs.spec().num_agents(),
            cfg.randomize_agent_order,
            &mut self.rng,
        );
        let actor = ActorRef::of(&self.learner)?;
        let (steps, l) = (self.run.steps_per_iteration, cfg.sequence_length);
        let mut r = rollout::collect_from(&mut self.envs, &actor, steps, l, &mut self.rng, carried)?;
        r.agent_order = order;
        report.rollout_s = t0.elapsed().as_secs_f64();
        report.discarded_episodes = r.discarded_episodes;
        // Carried on, an outlasting episode loses nothing.
        report.outlasting_episodes = if self.run.carry_episodes { 0 } else { r.outlasting_episodes };
        if stop.load(Ordering::SeqCst) {
            return Ok(None);
        }
        let t1 = Instant::now();
        if let Some(scale) = &mut self.reward_scale {
            scale.observe(&r, cfg.gamma, was_carried);
            r.reward_factor = Some(scale.factor());
        }
        rollout::evaluate_critic_and_advantages(&mut r, &self.learner.critic, &self.learner.layout, cfg)?;
        rollout::ensure_trainable(&r)?;
        report.advantage_s = t1.elapsed().as_secs_f64();
        report.explained_variance = crate::ppo::explained_variance(&r.values, &r.returns, &r.active);
        let t2 = Instant::now();
        match self.learner.update(&r, cfg, &mut self.rng, self.iteration, stop)? {
            Some(stats) => report.update = stats,
            None => return Ok(None),
        }
        report.update_s = t2.elapsed().as_secs_f64();
        report.train_score = if r.episode_scores.is_empty() {
            f64::NAN
        } else {
            r.episode_scores.iter().map(|s| *s as f64).sum::<f64>() / r.episode_scores.len() as f64
        };
        report.train_metrics = episode_metric_means(&r.episode_metrics);
        if self.run.carry_episodes {
            self.carry = Some(std::mem::take(&mut r.carry));
        }
        self.iteration += 1;
        self.env_steps += (self.run.steps_per_iteration * self.envs.len()) as u64;
        report.iteration = self.iteration;
        report.env_steps = self.env_steps;
        let due = self.iteration.is_multiple_of(self.run.eval_every) || self.iteration == self.run.iterations;
        if self.run.eval_episodes > 0 && due {
            let t3 = Instant::now();
            report.eval = Some(self.evaluate(self.run.eval_episodes, self.run.eval_action.policy())?);
            report.eval_s = t3.elapsed().as_secs_f64();
        }
        Ok(Some(report))
    }

    /// Plays `episodes` evaluation episodes. Every eval env is reset from the same seeds at
    /// every call, so for envs whose randomness is drawn at reset (all native ones) the episodes
    /// are the same and scores of different iterations compare.
    pub fn evaluate(&mut self, episodes: usize, policy: EvalPolicy) -> Result<EvalReport> {
        evaluate(&mut self.eval_envs, &self.learner, episodes, policy, self.run.seed)
    }

    /// Writes a checkpoint atomically.
    pub fn save(&self, path: &Path, scenario: &str) -> Result<()> {
        let meta = CheckpointMeta {
            format: FORMAT_VERSION,
            iteration: self.iteration,
            env_steps: self.env_steps,
            rng: self.rng.clone(),
            actor_adam_step: self.learner.actors.first().map_or(0, |a| a.opt.step),
            critic_adam_step: self.learner.critic_opt.step,
            scenario: scenario.to_string(),
            groups: GroupMeta::of_learner(&self.learner, &self.envs.spec().agents),
            curriculum: self.curriculum.clone(),
            records: self.records.clone(),
            reward_moments: self.reward_scale.as_ref().map(|s| s.moments),
        };
        checkpoint::save(path, &checkpoint::learner_tensors(&self.learner)?, &meta)
    }

    /// Restores weights, optimizers, iteration, RNG and curriculum position from a checkpoint
    /// of the same setup.
    pub fn restore(&mut self, loaded: &checkpoint::Loaded) -> Result<()> {
        checkpoint::restore_learner(&mut self.learner, loaded)?;
        self.iteration = loaded.meta.iteration;
        self.env_steps = loaded.meta.env_steps;
        self.rng = loaded.meta.rng.clone();
        self.curriculum = loaded.meta.curriculum.clone();
        self.records = loaded.meta.records.clone();
        if self.reward_scale.is_some() {
            self.reward_scale = Some(RewardScale::from_moments(loaded.meta.reward_moments.unwrap_or_default()));
        }
        Ok(())
    }
}

/// Evaluation's bookkeeping around the episode loop: env e plays episodes e, e + E, ... until
/// its quota is done; a lost episode (its worker died) is not scored and the env plays another.
struct Scorer {
    quota: Vec<usize>,
    done: Vec<usize>,
    running: Vec<f64>,
    scores: Vec<f64>,
    metrics: Vec<Vec<(String, f64)>>,
    /// Per env: episodes lost in a row (a worker death, non-finite numbers).
    lost: Vec<usize>,
}

/// Evaluation episodes one env may lose in a row before evaluation gives up (a policy that
/// drives the simulator into NaN every time would otherwise be evaluated for ever).
pub const MAX_LOST_IN_A_ROW: usize = 10;

impl Hooks for Scorer {
    fn stepped(&mut self, _: &Driver<'_>, envs: &VecEnv) -> Result<bool> {
        for (e, slot) in envs.slots().iter().enumerate() {
            if slot.aborted {
                self.running[e] = 0.0;
                self.lost[e] += 1;
                if self.lost[e] >= MAX_LOST_IN_A_ROW {
                    return Err(CoreError::EpisodesLost { env: e, count: self.lost[e] });
                }
                continue;
            }
            self.running[e] += slot.last.agents.iter().filter(|a| a.active).map(|a| a.reward as f64).sum::<f64>();
            if slot.reset.is_some() {
                self.lost[e] = 0;
                if self.done[e] < self.quota[e] {
                    self.scores.push(self.running[e]);
                    self.metrics.push(slot.ended_metrics.clone().unwrap_or_default());
                }
                self.done[e] += 1;
                self.running[e] = 0.0;
            }
        }
        Ok(self.done.iter().zip(&self.quota).any(|(d, q)| d < q))
    }
}

/// [`evaluate`] of a uniformly random policy (masks respected) on `envs`, with networks made
/// only to know the agents' heads: the score of a random policy, or of an env whose own
/// controller ignores the actions (a baseline).
pub fn evaluate_random(envs: &mut VecEnv, algo: &AlgorithmConfig, episodes: usize, seed: u64) -> Result<EvalReport> {
    let plan = GroupPlan::resolve(envs.spec(), algo)?;
    let learner = Learner::new(algo, &plan, seed, DType::F32)?;
    evaluate(envs, &learner, episodes, EvalPolicy::Random, seed)
}

/// Plays `episodes` episodes on `envs` (reset from seeds derived from `seed`) and returns the
/// statistics of the per-episode sum of all agents' rewards.
pub fn evaluate(
    envs: &mut VecEnv,
    learner: &Learner,
    episodes: usize,
    policy: EvalPolicy,
    seed: u64,
) -> Result<EvalReport> {
    if episodes == 0 {
        return Ok(EvalReport::default());
    }
    let e_count = envs.len();
    let mut eval_rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_e7a1);
    let seeds: Vec<u64> = (0..e_count).map(|_| eval_rng.random()).collect();
    envs.reset_all(&seeds)?;
    let mut scorer = Scorer {
        quota: (0..e_count).map(|e| (episodes + e_count - 1 - e) / e_count).collect(),
        done: vec![0; e_count],
        running: vec![0.0; e_count],
        scores: Vec::with_capacity(episodes),
        metrics: Vec::with_capacity(episodes),
        lost: vec![0; e_count],
    };
    let choice = match policy {
        EvalPolicy::Deterministic => Choice::Mode,
        EvalPolicy::Expected => Choice::Expected,
        EvalPolicy::Stochastic => Choice::Sample,
        EvalPolicy::Random => Choice::Random,
    };
    let mut driver = Driver::new(&ActorRef::of(learner)?, e_count)?;
    play(envs, &mut driver, choice, &mut eval_rng, &mut scorer)?;
    Ok(EvalReport::of(&scorer.scores).with_metrics(&scorer.metrics))
}
