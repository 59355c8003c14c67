//! The one episode loop: read the agents' observations, run the actor, choose actions, step the
//! envs. Training collection ([`crate::rollout::collect`]), evaluation
//! ([`crate::trainer::evaluate`]) and recording (the CLI's `record`) are [`Hooks`] on [`play`];
//! none of them has a step loop of its own.
//!
//! Rows are (env, agent slot) pairs, `row = e * N + k`. An agent that is not active this step has
//! a row of zeros, takes no action (zeros) and draws nothing from the RNG. An env whose episode
//! starts at this step (the first step, or after [`VecEnv`] reset it) has its agents' recurrent
//! states zeroed before the actor runs, and so has a row where a new life joins: each life is
//! its own sequence for the actor. A discrete agent's action mask, when its env gives one, is
//! applied to its logits before sampling or the argmax.

use crate::config::{AlgorithmConfig, CriticInput};
use crate::inference::{ActorRef, HostState, StepNet, critic_input_width, write_critic_input};
use crate::nn::Net;
use crate::policy::ActionHead;
use crate::{Result, config::Kernels};
use macrpo_env::VecEnv;
use rand_chacha::ChaCha8Rng;

/// How the actor's outputs become actions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Choice {
    /// Sample from the policy (training, stochastic evaluation).
    Sample,
    /// The argmax or the mean (evaluation).
    Mode,
    /// Uniformly random actions; the actor does not run (the random baseline).
    Random,
}

/// The actor stepping every agent of a batch of envs, with the buffers of one step.
#[derive(Debug)]
pub struct Driver<'a> {
    net: StepNet<'a>,
    head: ActionHead,
    log_std: Vec<f32>,
    envs: usize,
    agents: usize,
    obs_dim: usize,
    /// The actor's recurrent state of every row; after [`Driver::observe`], the state the actor
    /// steps from (episode starts already zeroed).
    pub state: HostState,
    obs: Vec<f32>,
    active: Vec<bool>,
    starts: Vec<bool>,
    life_starts: Vec<bool>,
    /// Per row, the allowed actions (`masked[row]`: the env gave a mask), `n` flags a row.
    masks: Vec<bool>,
    masked: Vec<bool>,
    out: Vec<f32>,
    actions: Vec<f32>,
    log_probs: Vec<f32>,
    begin: bool,
}

impl<'a> Driver<'a> {
    /// A driver of `actor` for `envs` envs of `agents` agents with observations of `obs_dim`.
    pub fn new(actor: &ActorRef<'a>, envs: usize, agents: usize, obs_dim: usize) -> Result<Self> {
        let rows = envs * agents;
        Ok(Driver {
            net: StepNet::new(actor.net, actor.kernels)?,
            head: actor.head,
            log_std: actor.log_std.clone(),
            envs,
            agents,
            obs_dim,
            state: HostState::zeros(rows, actor.net.hidden()),
            obs: vec![0.0; rows * obs_dim],
            active: vec![false; rows],
            starts: vec![true; envs],
            life_starts: vec![false; rows],
            masks: vec![true; rows * actor.head.mask_width()],
            masked: vec![false; rows],
            out: Vec::with_capacity(rows * actor.head.outputs()),
            actions: vec![0.0; rows * actor.head.action_width()],
            log_probs: vec![0.0; rows],
            begin: true,
        })
    }

    /// The next step starts an episode in every env (after [`VecEnv::reset_all`]).
    pub fn begin_episodes(&mut self) {
        self.begin = true;
    }

    /// Reads the envs' current observations (zeros for inactive agents) and zeroes the state of
    /// every env whose episode starts now.
    pub fn observe(&mut self, envs: &VecEnv) {
        let (n, d) = (self.agents, self.obs_dim);
        for (e, slot) in envs.slots().iter().enumerate() {
            let start = self.begin || slot.reset.is_some();
            self.starts[e] = start;
            let cur = slot.current();
            let mw = self.head.mask_width();
            for k in 0..n {
                let row = e * n + k;
                let active = slot.active[k];
                let life_start = active && (start || slot.starting[k]);
                if start || life_start {
                    self.state.reset_row(row);
                }
                self.active[row] = active;
                self.life_starts[row] = life_start;
                let dst = &mut self.obs[row * d..(row + 1) * d];
                let mask = &cur.agents[k].action_mask;
                self.masked[row] = active && !mask.is_empty() && mask.len() == mw;
                if active {
                    dst.copy_from_slice(&cur.agents[k].obs);
                    if self.masked[row] {
                        self.masks[row * mw..(row + 1) * mw].copy_from_slice(mask);
                    }
                } else {
                    dst.fill(0.0);
                }
            }
        }
        self.begin = false;
    }

    /// Runs the actor on the observed rows (advancing the state) and chooses the active agents'
    /// actions, drawing from `rng` row by row.
    pub fn act(&mut self, choice: Choice, rng: &mut ChaCha8Rng) -> Result<()> {
        let rows = self.envs * self.agents;
        if choice != Choice::Random {
            self.net.step(&self.obs, rows, &mut self.state, &mut self.out)?;
        }
        let (aw, width) = (self.head.action_width(), self.head.outputs());
        for row in 0..rows {
            let act = &mut self.actions[row * aw..(row + 1) * aw];
            if !self.active[row] {
                act.fill(0.0);
                self.log_probs[row] = 0.0;
                continue;
            }
            let mw = self.head.mask_width();
            let mask = self.masked[row].then(|| &self.masks[row * mw..(row + 1) * mw]);
            self.log_probs[row] = match choice {
                Choice::Random => {
                    self.head.random(mask, rng, act);
                    0.0
                }
                Choice::Sample | Choice::Mode => self.head.sample(
                    &self.out[row * width..(row + 1) * width],
                    &self.log_std,
                    mask,
                    choice == Choice::Mode,
                    rng,
                    act,
                ),
            };
        }
        Ok(())
    }

    /// Steps the envs with the chosen actions.
    pub fn step(&mut self, envs: &mut VecEnv) -> Result<()> {
        Ok(envs.step(&self.actions)?)
    }

    /// Envs.
    pub fn envs(&self) -> usize {
        self.envs
    }

    /// Agents per env.
    pub fn agents(&self) -> usize {
        self.agents
    }

    /// Whether env `e`'s episode started at this step.
    pub fn episode_starts(&self, e: usize) -> bool {
        self.starts[e]
    }

    /// Whether the agent of `row` acts at this step.
    pub fn active(&self, row: usize) -> bool {
        self.active[row]
    }

    /// Whether a life starts in `row` at this step (its first step in the episode, or it joined).
    pub fn life_starts(&self, row: usize) -> bool {
        self.life_starts[row]
    }

    /// The action mask of `row` at this step, if its env gave one.
    pub fn action_mask(&self, row: usize) -> Option<&[bool]> {
        let mw = self.head.mask_width();
        self.masked[row].then(|| &self.masks[row * mw..(row + 1) * mw])
    }

    /// The observation of `row` at this step (zeros when inactive).
    pub fn obs(&self, row: usize) -> &[f32] {
        &self.obs[row * self.obs_dim..(row + 1) * self.obs_dim]
    }

    /// The action chosen for `row` (zeros when inactive).
    pub fn action(&self, row: usize) -> &[f32] {
        let aw = self.head.action_width();
        &self.actions[row * aw..(row + 1) * aw]
    }

    /// The log-probability of `row`'s action under the policy (0 when inactive or random).
    pub fn log_prob(&self, row: usize) -> f32 {
        self.log_probs[row]
    }
}

/// What collection, evaluation and recording do around each step of [`play`].
pub trait Hooks {
    /// After the observations are read, before the actor runs.
    fn observed(&mut self, driver: &Driver<'_>) -> Result<()> {
        let _ = driver;
        Ok(())
    }

    /// After the actions are chosen, before the envs step.
    fn acted(&mut self, driver: &Driver<'_>) -> Result<()> {
        let _ = driver;
        Ok(())
    }

    /// After the envs stepped (their results are in `envs.slots()`): whether to play on.
    fn stepped(&mut self, driver: &Driver<'_>, envs: &VecEnv) -> Result<bool>;
}

/// The episode loop: observe, act, step, until `hooks` says stop. At least one step is played.
pub fn play(
    envs: &mut VecEnv,
    driver: &mut Driver<'_>,
    choice: Choice,
    rng: &mut ChaCha8Rng,
    hooks: &mut impl Hooks,
) -> Result<()> {
    loop {
        driver.observe(envs);
        hooks.observed(driver)?;
        driver.act(choice, rng)?;
        hooks.acted(driver)?;
        driver.step(envs)?;
        if !hooks.stepped(driver, envs)? {
            return Ok(());
        }
    }
}

/// The critic run along live episodes the way the training pass runs it: over the
/// meta-trajectory (one state per env, carried across its agents, here in index order where
/// training draws an order per rollout when N > 2) or with one state per agent, with the
/// previous action as input where the algorithm says so. Recordings use it for the value
/// estimate of every agent step.
#[derive(Debug)]
pub struct CriticStepper<'a> {
    net: StepNet<'a>,
    input: CriticInput,
    meta: bool,
    head: ActionHead,
    state: HostState,
    prev: Vec<Option<Vec<f32>>>,
    row: Vec<f32>,
    one: HostState,
    value: Vec<f32>,
}

impl<'a> CriticStepper<'a> {
    /// The critic `net` of a learner trained with `algo`, for the rows of a [`Driver`] of `envs`
    /// envs, `agents` agents and observations of `obs_dim`.
    pub fn new(
        net: &'a Net,
        kernels: Kernels,
        algo: &AlgorithmConfig,
        head: ActionHead,
        (envs, agents, obs_dim): (usize, usize, usize),
    ) -> Result<Self> {
        let meta = algo.variant.meta_trajectory();
        let hidden = net.hidden();
        Ok(CriticStepper {
            net: StepNet::new(net, kernels)?,
            input: algo.critic_input,
            meta,
            head,
            state: HostState::zeros(if meta { envs } else { envs * agents }, hidden),
            prev: vec![None; envs * agents],
            row: vec![0.0; critic_input_width(obs_dim, algo.critic_input, head)],
            one: HostState::zeros(1, hidden),
            value: Vec::with_capacity(1),
        })
    }

    /// The value of every active agent's observation at this step of `driver` (NaN for inactive
    /// rows), agents in index order; then remembers this step's actions as the previous ones.
    pub fn values(&mut self, driver: &Driver<'_>, values: &mut [f64]) -> Result<()> {
        let n = driver.agents();
        let hd = self.state.hidden;
        for e in 0..driver.envs() {
            for k in 0..n {
                let row = e * n + k;
                if driver.episode_starts(e) && self.meta && k == 0 {
                    self.state.reset_row(e);
                }
                if driver.episode_starts(e) || driver.life_starts(row) {
                    // A new life: no previous action, and its own sequence when per agent.
                    self.prev[row] = None;
                    if !self.meta {
                        self.state.reset_row(row);
                    }
                }
                values[row] = f64::NAN;
                if !driver.active(row) {
                    continue;
                }
                write_critic_input(driver.obs(row), self.prev[row].as_deref(), self.input, self.head, &mut self.row);
                let slot = if self.meta { e } else { row };
                self.one.h.copy_from_slice(&self.state.h[slot * hd..(slot + 1) * hd]);
                self.one.c.copy_from_slice(&self.state.c[slot * hd..(slot + 1) * hd]);
                self.net.step(&self.row, 1, &mut self.one, &mut self.value)?;
                self.state.h[slot * hd..(slot + 1) * hd].copy_from_slice(&self.one.h);
                self.state.c[slot * hd..(slot + 1) * hd].copy_from_slice(&self.one.c);
                values[row] = self.value[0] as f64;
                self.prev[row] = Some(driver.action(row).to_vec());
            }
        }
        Ok(())
    }
}
