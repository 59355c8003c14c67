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

use crate::config::AlgorithmConfig;
use crate::groups::CriticLayout;
use crate::inference::{ActorRef, HostState, StepNet};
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
    /// The argmax or the mean (evaluation, the paper's).
    Mode,
    /// The argmax, or a Gaussian's mean action after the env's clip in expectation,
    /// `E[clip(a, low, high)]` per dimension with the bounds of the agent's action space
    /// ([`crate::policy::expected_clipped`]; evaluation with `run.eval_action = "expected"`).
    Expected,
    /// Uniformly random actions; the actor does not run (the random baseline).
    Random,
}

/// One group's actor and its rows: the batched inference of the group's agents of every env.
#[derive(Debug)]
struct GroupRows<'a> {
    net: StepNet<'a>,
    head: ActionHead,
    log_std: Vec<f32>,
    obs_dim: usize,
    /// The rows (`e * N + k`) of the group's agents, env-major.
    rows: Vec<usize>,
    /// The recurrent state of each of `rows`.
    state: HostState,
    /// `[rows, obs_dim]`.
    obs: Vec<f32>,
    out: Vec<f32>,
}

/// Every group's actor stepping its agents of a batch of envs, with the buffers of one step.
#[derive(Debug)]
pub struct Driver<'a> {
    groups: Vec<GroupRows<'a>>,
    /// Per row, its group and its place among the group's rows.
    place: Vec<(usize, usize)>,
    envs: usize,
    agents: usize,
    action_stride: usize,
    mask_stride: usize,
    active: Vec<bool>,
    starts: Vec<bool>,
    life_starts: Vec<bool>,
    /// Per row, the allowed actions (`masked[row]`: the env gave a mask), `mask_stride` a row.
    masks: Vec<bool>,
    masked: Vec<bool>,
    actions: Vec<f32>,
    log_probs: Vec<f32>,
    begin: bool,
    /// Per agent slot, its action space's bounds (a Gaussian's; empty for a discrete space),
    /// read from the env's spec by [`play`]: what [`Choice::Expected`] clips to.
    bounds: Vec<(Vec<f32>, Vec<f32>)>,
}

impl<'a> Driver<'a> {
    /// A driver of `actor` (every group's) for `envs` envs of its plan's agents.
    pub fn new(actor: &ActorRef<'a>, envs: usize) -> Result<Self> {
        let plan = actor.plan;
        let n = plan.agents();
        let rows = envs * n;
        let mut place = vec![(0, 0); rows];
        let mut groups = Vec::with_capacity(plan.groups.len());
        for (g, (spec, a)) in plan.groups.iter().zip(&actor.groups).enumerate() {
            let members: Vec<usize> = (0..envs).flat_map(|e| spec.agents.iter().map(move |k| e * n + k)).collect();
            for (p, row) in members.iter().enumerate() {
                place[*row] = (g, p);
            }
            groups.push(GroupRows {
                net: StepNet::new(a.net, actor.kernels)?,
                head: a.head,
                log_std: a.log_std.clone(),
                obs_dim: spec.obs_dim,
                state: HostState::zeros(members.len(), a.net.hidden()),
                obs: vec![0.0; members.len() * spec.obs_dim],
                out: Vec::with_capacity(members.len() * a.head.outputs()),
                rows: members,
            });
        }
        let (action_stride, mask_stride) = (plan.action_stride(), plan.mask_stride());
        Ok(Driver {
            groups,
            place,
            envs,
            agents: n,
            action_stride,
            mask_stride,
            active: vec![false; rows],
            starts: vec![true; envs],
            life_starts: vec![false; rows],
            masks: vec![true; rows * mask_stride],
            masked: vec![false; rows],
            actions: vec![0.0; rows * action_stride],
            log_probs: vec![0.0; rows],
            begin: true,
            bounds: vec![(Vec::new(), Vec::new()); n],
        })
    }

    /// Reads every agent's action bounds from `spec` (what [`Choice::Expected`] clips to).
    pub fn read_bounds(&mut self, spec: &macrpo_env::EnvSpec) {
        self.bounds = (0..self.agents)
            .map(|k| match spec.action_spaces.get(k) {
                Some(macrpo_env::Space::Box { low, high }) => (low.clone(), high.clone()),
                _ => (Vec::new(), Vec::new()),
            })
            .collect();
    }

    /// The next step starts an episode in every env (after [`VecEnv::reset_all`]).
    pub fn begin_episodes(&mut self) {
        self.begin = true;
    }

    /// The envs' episodes go on from an earlier driver's: every group's rows take `states`
    /// (that driver's [`Driver::states`]) and the next step starts no episode unless the env
    /// reset after its last step.
    pub fn carry_on(&mut self, states: &[HostState]) -> Result<()> {
        if states.len() != self.groups.len()
            || states.iter().zip(&self.groups).any(|(s, g)| s.hidden != g.state.hidden || s.h.len() != g.state.h.len())
        {
            return Err(crate::CoreError::Config(macrpo_env::FieldError::new(
                "run.carry_episodes",
                format!("the carried actor states do not fit the {} groups' rows", self.groups.len()),
            )));
        }
        for (g, s) in self.groups.iter_mut().zip(states) {
            g.state.clone_from(s);
        }
        self.begin = false;
        Ok(())
    }

    /// Every group's recurrent state of its rows, as the last step left it.
    pub fn states(&self) -> Vec<HostState> {
        self.groups.iter().map(|g| g.state.clone()).collect()
    }

    /// Reads the envs' current observations (zeros for inactive agents) and zeroes the state of
    /// every env whose episode starts now and of every row where a life joins.
    pub fn observe(&mut self, envs: &VecEnv) {
        let n = self.agents;
        let ms = self.mask_stride;
        for (e, slot) in envs.slots().iter().enumerate() {
            let start = self.begin || slot.reset.is_some();
            self.starts[e] = start;
            let cur = slot.current();
            for k in 0..n {
                let row = e * n + k;
                let (g, p) = self.place[row];
                let group = &mut self.groups[g];
                let active = slot.active[k];
                let life_start = active && (start || slot.starting[k]);
                if start || life_start {
                    group.state.reset_row(p);
                }
                self.active[row] = active;
                self.life_starts[row] = life_start;
                let d = group.obs_dim;
                let dst = &mut group.obs[p * d..(p + 1) * d];
                let mask = &cur.agents[k].action_mask;
                let mw = group.head.mask_width();
                self.masked[row] = active && !mask.is_empty() && mask.len() == mw;
                if active {
                    dst.copy_from_slice(&cur.agents[k].obs);
                    if self.masked[row] {
                        self.masks[row * ms..row * ms + mw].copy_from_slice(mask);
                    }
                } else {
                    dst.fill(0.0);
                }
            }
        }
        self.begin = false;
    }

    /// Runs every group's actor on its observed rows (advancing their states) and chooses the
    /// active agents' actions, drawing from `rng` row by row in row order.
    pub fn act(&mut self, choice: Choice, rng: &mut ChaCha8Rng) -> Result<()> {
        if choice != Choice::Random {
            for g in &mut self.groups {
                g.net.step(&g.obs, g.rows.len(), &mut g.state, &mut g.out)?;
            }
        }
        let (aw, ms) = (self.action_stride, self.mask_stride);
        for row in 0..self.envs * self.agents {
            let act = &mut self.actions[row * aw..(row + 1) * aw];
            if !self.active[row] {
                act.fill(0.0);
                self.log_probs[row] = 0.0;
                continue;
            }
            let (g, p) = self.place[row];
            let group = &self.groups[g];
            let (width, mw) = (group.head.outputs(), group.head.mask_width());
            let act = &mut act[..group.head.action_width()];
            let mask = self.masked[row].then(|| &self.masks[row * ms..row * ms + mw]);
            self.log_probs[row] = match choice {
                Choice::Random => {
                    group.head.random(mask, rng, act);
                    0.0
                }
                Choice::Expected => {
                    let (low, high) = &self.bounds[row % self.agents];
                    let out = &group.out[p * width..(p + 1) * width];
                    group.head.expected(out, &group.log_std, mask, (low, high), rng, act)
                }
                Choice::Sample | Choice::Mode => group.head.sample(
                    &group.out[p * width..(p + 1) * width],
                    &group.log_std,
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

    /// Agent slots per env.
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

    /// The group of `row`'s agent.
    pub fn group(&self, row: usize) -> usize {
        self.place[row].0
    }

    /// The action mask of `row` at this step, if its env gave one.
    pub fn action_mask(&self, row: usize) -> Option<&[bool]> {
        let (g, _) = self.place[row];
        let (ms, mw) = (self.mask_stride, self.groups[g].head.mask_width());
        self.masked[row].then(|| &self.masks[row * ms..row * ms + mw])
    }

    /// The observation of `row` at this step (zeros when inactive), its group's width.
    pub fn obs(&self, row: usize) -> &[f32] {
        let (g, p) = self.place[row];
        let d = self.groups[g].obs_dim;
        &self.groups[g].obs[p * d..(p + 1) * d]
    }

    /// The recurrent state `(h, c)` `row`'s actor steps from at this step (after
    /// [`Driver::observe`]: episode and life starts already zeroed).
    pub fn actor_state(&self, row: usize) -> (&[f32], &[f32]) {
        let (g, p) = self.place[row];
        let s = &self.groups[g].state;
        let hd = s.hidden;
        (&s.h[p * hd..(p + 1) * hd], &s.c[p * hd..(p + 1) * hd])
    }

    /// The action chosen for `row` (zeros when inactive), its group's width.
    pub fn action(&self, row: usize) -> &[f32] {
        let (g, _) = self.place[row];
        let aw = self.action_stride;
        &self.actions[row * aw..row * aw + self.groups[g].head.action_width()]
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
    let spec = envs.spec();
    if spec.num_agents() != driver.agents() || envs.len() != driver.envs() {
        return Err(crate::CoreError::Config(macrpo_env::FieldError::new(
            "env",
            format!(
                "{} envs of `{}` with {} agents, the actors were built for {} envs of {} agents",
                envs.len(),
                spec.name,
                spec.num_agents(),
                driver.envs(),
                driver.agents()
            ),
        )));
    }
    driver.read_bounds(spec);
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
    layout: CriticLayout,
    meta: bool,
    state: HostState,
    prev: Vec<Option<Vec<f32>>>,
    row: Vec<f32>,
    one: HostState,
    value: Vec<f32>,
}

impl<'a> CriticStepper<'a> {
    /// The critic `net` of a learner trained with `algo`, whose input rows are laid out by
    /// `layout`, for the rows of a [`Driver`] of `envs` envs of `agents` agent slots.
    pub fn new(
        net: &'a Net,
        kernels: Kernels,
        algo: &AlgorithmConfig,
        layout: &CriticLayout,
        (envs, agents): (usize, usize),
    ) -> Result<Self> {
        let meta = algo.variant.meta_trajectory();
        let hidden = net.hidden();
        Ok(CriticStepper {
            net: StepNet::new(net, kernels)?,
            layout: layout.clone(),
            meta,
            state: HostState::zeros(if meta { envs } else { envs * agents }, hidden),
            prev: vec![None; envs * agents],
            row: vec![0.0; layout.width],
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
                self.layout.write(driver.group(row), driver.obs(row), self.prev[row].as_deref(), &mut self.row);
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
