//! Rollout storage, collection with the actor, the critic's pass over the meta-trajectory,
//! and the truncated-BPTT training windows.
//!
//! Every array is indexed by the flat agent-step index `(e * T + t) * N + k` (env e, step t,
//! agent k). A training window is up to `L` consecutive steps of one sequence inside one episode
//! segment, with the recurrent state stored at its first step (after the episode-start reset);
//! a window shorter than `L` (end of a segment) is padded and masked when batched.

use crate::advantage::{Combination, EnvSteps, joint_advantage_and_returns};
use crate::config::{AdvantageDivisor, AlgorithmConfig};
use crate::episode::{Choice, Driver, Hooks, play};
use crate::groups::{CriticLayout, GroupPlan};
pub use crate::inference::{ActorRef, GroupActorRef, HostState, StepNet, encode_action};
use crate::nn::Net;
use crate::{CoreError, Result};
use macrpo_env::VecEnv;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

/// A training window: flat indices of its steps (at most `L`), in order.
#[derive(Debug, Clone, Default)]
pub struct Window {
    /// Flat agent-step indices.
    pub steps: Vec<usize>,
}

/// A value to read at a final observation (truncation or rollout end), not a training step.
#[derive(Debug, Clone)]
pub struct Peek {
    /// Flat index of the step whose next value this is.
    pub at: usize,
    /// The critic's input for the final observation.
    pub input: Vec<f32>,
}

/// One group's actor windows: one sequence per life of each of its agents.
#[derive(Debug, Clone, Default)]
pub struct ActorWindows {
    /// The windows.
    pub windows: Vec<Window>,
    /// The actor state at each window's start: `h` then `c`, `2 * hidden` numbers per window.
    pub states: Vec<f32>,
    /// The group actor's hidden width.
    pub hidden: usize,
}

/// What the episodes under way at a rollout's end carry into the next rollout, which plays on
/// from there instead of resetting the envs (`run.carry_episodes`): the recurrent states of the
/// actors and the critic, the last actions (the critic's previous-action input) and the
/// running scores.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Carry {
    /// Per group, its actor's state of its rows after the last step (the rows of
    /// [`Driver`]: the group's agents of every env, env-major).
    pub actor: Vec<HostState>,
    /// Per row `e * N + k`, its action at the last step, `action_stride` numbers (zeros when
    /// it was not active).
    pub actions: Vec<f32>,
    /// Per env, the running score of its episode.
    pub scores: Vec<f32>,
    /// Per critic sequence (per env over the meta-trajectory, else per env and agent slot),
    /// the critic's state after its last training step; `None` for a feed-forward critic, or
    /// before the critic pass has run.
    pub critic: Option<HostState>,
}

/// One iteration's data.
#[derive(Debug, Clone, Default)]
pub struct Rollout {
    /// Envs E.
    pub envs: usize,
    /// Steps T per env.
    pub steps: usize,
    /// Agent slots N.
    pub agents: usize,
    /// Numbers per agent-step in `obs`: the widest group's observation (a narrower group's
    /// observation is at the start of its row).
    pub obs_stride: usize,
    /// Numbers per agent-step in `actions`: the widest group's action (1 for discrete).
    pub action_stride: usize,
    /// Per agent slot, its group (`plan.of_agent`), with each group's widths and head.
    pub plan: GroupPlan,
    /// Observations `[E*T*N, obs_stride]` (zeros where inactive).
    pub obs: Vec<f32>,
    /// Actions taken `[E*T*N, action_stride]`.
    pub actions: Vec<f32>,
    /// Log-probabilities of the actions under the collecting policy.
    pub log_probs: Vec<f32>,
    /// Rewards (the env's).
    pub rewards: Vec<f32>,
    /// What eq. 3-6 multiply the rewards by (after `algorithm.reward_offset`); `None`: 1
    /// (`algorithm.reward_scale`, [`crate::reward_scale`]).
    pub reward_factor: Option<f64>,
    /// Agent acted at this step.
    pub active: Vec<bool>,
    /// Agent terminated at this step.
    pub terminated: Vec<bool>,
    /// Agent was truncated at this step (time limit; not the rollout end).
    pub truncated: Vec<bool>,
    /// Agent acts at the next step of the same episode inside this rollout.
    pub continues: Vec<bool>,
    /// `[E*T]`: the env started an episode at this step.
    pub episode_start: Vec<bool>,
    /// A life starts in this slot at this step (its first step in the episode, or it joined):
    /// its own actor sequence and, without a previous action, its first critic input.
    pub life_start: Vec<bool>,
    /// The allowed actions of each agent-step, `mask_stride` flags each, when any agent of
    /// the rollout had an action mask; empty otherwise (all allowed).
    pub masks: Vec<bool>,
    /// Flags per agent-step in `masks` (the most actions of any categorical group).
    pub mask_stride: usize,
    /// Final observations to value (truncations and the rollout end).
    pub peeks: Vec<Peek>,
    /// Per group, its actor's windows.
    pub actor: Vec<ActorWindows>,
    /// The critic's windows, over the meta-trajectory or per agent.
    pub critic_windows: Vec<Window>,
    /// Critic state at each critic window's start, `2 * Hc` numbers per window.
    pub critic_states: Vec<f32>,
    /// `V(o_t^k)`.
    pub values: Vec<f32>,
    /// `V(o_{t+1}^k)` (0 after termination).
    pub next_values: Vec<f32>,
    /// Eq. 5 advantages.
    pub advantages: Vec<f32>,
    /// Eq. 3 returns (or lambda-returns).
    pub returns: Vec<f32>,
    /// Sums of all agents' rewards of the training episodes that ended in this rollout.
    pub episode_scores: Vec<f32>,
    /// The env's metrics of the same episodes (`MultiAgentEnv::episode_metrics`), in the same order.
    pub episode_metrics: Vec<Vec<(String, f64)>>,
    /// Per env, the agent order of the meta-trajectory.
    pub agent_order: Vec<Vec<usize>>,
    /// Episodes the simulator lost (a worker died) whose steps in this rollout were dropped.
    pub discarded_episodes: usize,
    /// Envs whose first episode (every rollout starts new ones) was still under way at the
    /// rollout's last step: their episodes are longer than the rollout, and the steps after
    /// it are never trained on. Always 0 for a rollout that carries its episodes on.
    pub outlasting_episodes: usize,
    /// What this rollout continued from (the previous rollout's [`Rollout::carry`]), `None`
    /// when it started new episodes in every env.
    pub carried: Option<Carry>,
    /// What the next rollout continues from: filled by [`collect_from`] (actors, actions,
    /// scores) and [`evaluate_critic_and_advantages`] (the critic).
    pub carry: Carry,
}

impl Rollout {
    /// Flat index of (env, step, agent).
    pub fn index(&self, e: usize, t: usize, k: usize) -> usize {
        (e * self.steps + t) * self.agents + k
    }

    /// The group of the agent of step `i`.
    pub fn group_of_step(&self, i: usize) -> usize {
        self.plan.of_agent[i % self.agents]
    }

    /// The observation of step `i`, its group's width.
    pub fn obs_of(&self, i: usize) -> &[f32] {
        let d = self.plan.groups[self.group_of_step(i)].obs_dim;
        &self.obs[i * self.obs_stride..i * self.obs_stride + d]
    }

    /// The action of step `i`, its group's width.
    pub fn action_of(&self, i: usize) -> &[f32] {
        let w = self.plan.groups[self.group_of_step(i)].head.action_width();
        &self.actions[i * self.action_stride..i * self.action_stride + w]
    }

    /// Writes the critic's input row for step `i` into `out` (`layout` with the agent's
    /// previous action in its life).
    pub fn critic_row(&self, i: usize, layout: &CriticLayout, out: &mut [f32]) {
        let t = (i / self.agents) % self.steps;
        let e = i / (self.agents * self.steps);
        let first = self.episode_start[e * self.steps + t] || self.life_start[i];
        let prev = match (first, t, &self.carried) {
            (true, _, _) | (false, 0, None) => None,
            (false, 0, Some(carry)) => {
                let (row, w) =
                    (e * self.agents + i % self.agents, self.plan.groups[self.group_of_step(i)].head.action_width());
                Some(&carry.actions[row * self.action_stride..row * self.action_stride + w])
            }
            _ => Some(self.action_of(i - self.agents)),
        };
        layout.write(self.group_of_step(i), self.obs_of(i), prev, out);
    }

    /// Actor windows of every group.
    pub fn actor_window_count(&self) -> usize {
        self.actor.iter().map(|a| a.windows.len()).sum()
    }
}

/// Collects `steps` steps of every env of `vec` with the actor (sampling from `rng`).
/// The envs must have been reset; the actor state starts at zero with each episode.
pub fn collect(
    vec: &mut VecEnv,
    actor: &ActorRef<'_>,
    steps: usize,
    seq_len: usize,
    rng: &mut ChaCha8Rng,
) -> Result<Rollout> {
    collect_from(vec, actor, steps, seq_len, rng, None)
}

/// [`collect`], or with `carried` (the previous rollout's [`Rollout::carry`], of the same envs
/// and not reset since) the episodes under way go on: the actors step on from their carried
/// states and the scores keep adding up. Together with the carried critic state
/// ([`evaluate_critic_and_advantages`]) a run of rollouts plays what one long rollout would.
pub fn collect_from(
    vec: &mut VecEnv,
    actor: &ActorRef<'_>,
    steps: usize,
    seq_len: usize,
    rng: &mut ChaCha8Rng,
    carried: Option<Carry>,
) -> Result<Rollout> {
    let plan = actor.plan.clone();
    let n = plan.agents();
    let e_count = vec.len();
    if vec.spec().num_agents() != n {
        return Err(CoreError::Config(macrpo_env::FieldError::new(
            "env",
            format!("env `{}` has {} agents, the actors' groups {n}", vec.spec().name, vec.spec().num_agents()),
        )));
    }
    let (obs_stride, aw) = (plan.obs_stride(), plan.action_stride());
    let total = e_count * steps * n;
    let rows = e_count * n;
    let actor_windows =
        actor.groups.iter().map(|a| ActorWindows { hidden: a.net.hidden(), ..Default::default() }).collect();
    let mut c = Collector {
        r: Rollout {
            envs: e_count,
            steps,
            agents: n,
            obs_stride,
            action_stride: aw,
            mask_stride: plan.mask_stride(),
            plan,
            actor: actor_windows,
            obs: vec![0.0; total * obs_stride],
            actions: vec![0.0; total * aw],
            log_probs: vec![0.0; total],
            rewards: vec![0.0; total],
            active: vec![false; total],
            terminated: vec![false; total],
            truncated: vec![false; total],
            continues: vec![false; total],
            episode_start: vec![false; e_count * steps],
            life_start: vec![false; total],
            ..Default::default()
        },
        t: 0,
        seq_len,
        seg_pos: vec![0; rows],
        open_window: vec![usize::MAX; rows],
        scores: vec![0.0; e_count],
        episode_begin: vec![0; e_count],
        discarded: false,
    };
    if steps == 0 {
        return Ok(c.r);
    }
    let mut driver = Driver::new(actor, e_count)?;
    if let Some(carry) = &carried {
        if carry.scores.len() != e_count || carry.actions.len() != rows * aw {
            return Err(CoreError::Config(macrpo_env::FieldError::new(
                "run.carry_episodes",
                format!("the carried episodes are of {} envs, the rollout has {e_count}", carry.scores.len()),
            )));
        }
        driver.carry_on(&carry.actor)?;
        c.scores.copy_from_slice(&carry.scores);
    }
    play(vec, &mut driver, Choice::Sample, rng, &mut c)?;
    if c.discarded {
        drop_discarded_steps(&mut c.r);
    }
    c.r.outlasting_episodes = match carried {
        Some(_) => 0,
        None => c.episode_begin.iter().filter(|b| **b == 0).count(),
    };
    let last = |row: usize| c.r.index(row / n, steps - 1, row % n);
    let actions = (0..rows).flat_map(|row| c.r.actions[last(row) * aw..(last(row) + 1) * aw].iter().copied()).collect();
    c.r.carry = Carry { actor: driver.states(), actions, scores: c.scores.clone(), critic: None };
    c.r.carried = carried;
    Ok(c.r)
}

/// Collection's bookkeeping around the episode loop: the rollout arrays and the actor windows.
struct Collector {
    r: Rollout,
    /// The step being played.
    t: usize,
    seq_len: usize,
    /// Per row: steps into the current episode segment.
    seg_pos: Vec<usize>,
    /// Per row: the actor window being filled.
    open_window: Vec<usize>,
    /// Per env: the running score of its episode.
    scores: Vec<f32>,
    /// Per env: the step its current episode began at in this rollout (to discard a lost one).
    episode_begin: Vec<usize>,
    discarded: bool,
}

impl Hooks for Collector {
    fn observed(&mut self, d: &Driver<'_>) -> Result<()> {
        let (r, t) = (&mut self.r, self.t);
        let (n, stride) = (r.agents, r.obs_stride);
        for e in 0..r.envs {
            let start = d.episode_starts(e);
            r.episode_start[e * r.steps + t] = start;
            for k in 0..n {
                let row = e * n + k;
                let i = r.index(e, t, k);
                let active = d.active(row);
                r.active[i] = active;
                r.life_start[i] = d.life_starts(row);
                if start || r.life_start[i] {
                    self.seg_pos[row] = 0;
                }
                if active {
                    let obs = d.obs(row);
                    r.obs[i * stride..i * stride + obs.len()].copy_from_slice(obs);
                    if let Some(mask) = d.action_mask(row) {
                        let ms = r.mask_stride;
                        if r.masks.is_empty() {
                            r.masks = vec![true; r.active.len() * ms];
                        }
                        r.masks[i * ms..i * ms + mask.len()].copy_from_slice(mask);
                    }
                    let group = &mut r.actor[d.group(row)];
                    if self.seg_pos[row].is_multiple_of(self.seq_len) {
                        self.open_window[row] = group.windows.len();
                        group.windows.push(Window::default());
                        let (h, c) = d.actor_state(row);
                        group.states.extend_from_slice(h);
                        group.states.extend_from_slice(c);
                    }
                    group.windows[self.open_window[row]].steps.push(i);
                    self.seg_pos[row] += 1;
                }
            }
        }
        Ok(())
    }

    fn acted(&mut self, d: &Driver<'_>) -> Result<()> {
        let (r, t) = (&mut self.r, self.t);
        let aw = r.action_stride;
        for row in 0..r.envs * r.agents {
            let i = r.index(row / r.agents, t, row % r.agents);
            if r.active[i] {
                r.log_probs[i] = d.log_prob(row);
                let a = d.action(row);
                r.actions[i * aw..i * aw + a.len()].copy_from_slice(a);
            }
        }
        Ok(())
    }

    fn stepped(&mut self, _: &Driver<'_>, vec: &VecEnv) -> Result<bool> {
        let (r, t) = (&mut self.r, self.t);
        let (n, steps) = (r.agents, r.steps);
        for (e, score) in self.scores.iter_mut().enumerate() {
            let slot = &vec.slots()[e];
            if slot.aborted {
                // The simulator lost this episode (a worker died): none of it is learned from.
                for t_lost in self.episode_begin[e]..=t {
                    for k in 0..n {
                        let i = r.index(e, t_lost, k);
                        r.active[i] = false;
                        r.continues[i] = false;
                        r.terminated[i] = false;
                        r.truncated[i] = false;
                        r.rewards[i] = 0.0;
                    }
                }
                r.discarded_episodes += 1;
                self.discarded = true;
                *score = 0.0;
                self.episode_begin[e] = t + 1;
                continue;
            }
            for k in 0..n {
                let i = r.index(e, t, k);
                if !r.active[i] {
                    continue;
                }
                let a = &slot.last.agents[k];
                r.rewards[i] = a.reward;
                *score += a.reward;
                r.terminated[i] = a.terminated;
                r.truncated[i] = a.truncated && !a.terminated;
                let last_step = t + 1 == steps;
                r.continues[i] = a.active && !a.done() && !last_step;
                if r.truncated[i] || (last_step && !a.done()) {
                    r.peeks.push(Peek { at: i, input: a.obs.clone() });
                }
            }
            if slot.reset.is_some() {
                r.episode_scores.push(*score);
                r.episode_metrics.push(slot.ended_metrics.clone().unwrap_or_default());
                *score = 0.0;
                self.episode_begin[e] = t + 1;
            }
        }
        self.t += 1;
        Ok(self.t < steps)
    }
}

/// Removes the actor windows and final-observation peeks of steps marked inactive after
/// collection (a lost episode's): a window lies inside one episode, so it goes whole.
fn drop_discarded_steps(r: &mut Rollout) {
    for group in &mut r.actor {
        let hidden = group.hidden;
        let keep: Vec<bool> = group.windows.iter().map(|w| w.steps.iter().all(|&i| r.active[i])).collect();
        let mut states = Vec::with_capacity(group.states.len());
        for (w, kept) in keep.iter().enumerate() {
            if *kept {
                states.extend_from_slice(&group.states[w * 2 * hidden..(w + 1) * 2 * hidden]);
            }
        }
        let mut kept = keep.iter();
        group.windows.retain(|_| kept.next().copied().unwrap_or(false));
        group.states = states;
    }
    let active = &r.active;
    r.peeks.retain(|p| active[p.at]);
}

/// One item of a critic sequence.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Item {
    /// A training step (flat index); `reset` zeroes the state first.
    Real { i: usize, reset: bool },
    /// A final observation (peek id); `chained` continues from the previous peek of the same
    /// virtual meta-step instead of from the sequence's state.
    Peek { p: usize, chained: bool },
}

/// Builds the critic's sequences: per env over the meta-trajectory (agents in `order` within
/// each step, final observations as a virtual last meta-step that does not change the carried
/// state), or per (env, agent).
fn critic_sequences(r: &Rollout, meta: bool) -> Vec<Vec<Item>> {
    let n = r.agents;
    let mut peeks_at: std::collections::HashMap<usize, Vec<usize>> = std::collections::HashMap::new();
    for (p, peek) in r.peeks.iter().enumerate() {
        peeks_at.entry(peek.at).or_default().push(p);
    }
    let mut seqs = Vec::new();
    let groups: Vec<(usize, Vec<usize>)> = if meta {
        (0..r.envs).map(|e| (e, r.agent_order[e].clone())).collect()
    } else {
        (0..r.envs).flat_map(|e| (0..n).map(move |k| (e, vec![k]))).collect()
    };
    for (e, agents) in groups {
        let mut items = Vec::with_capacity(r.steps * agents.len() + 8);
        // Over the meta-trajectory the state is the env's: it restarts with the episode, at
        // the episode's first item (which comes later than its first step when the episode
        // starts with no agent active: `EnvSpec::idle_steps`). Per agent it is the life's: it
        // restarts with each life.
        let mut reset = false;
        for t in 0..r.steps {
            reset |= r.episode_start[e * r.steps + t];
            for &k in &agents {
                let i = r.index(e, t, k);
                if r.active[i] {
                    items.push(Item::Real { i, reset: reset || (!meta && r.life_start[i]) });
                    reset = false;
                }
            }
            let mut chained = false;
            for &k in &agents {
                if let Some(ps) = peeks_at.get(&r.index(e, t, k)) {
                    for &p in ps {
                        items.push(Item::Peek { p, chained });
                        chained = true;
                    }
                }
            }
        }
        seqs.push(items);
    }
    seqs
}

/// Computes values, next values, critic windows with their start states, then the
/// advantages and returns of eq. 3-6.
pub fn evaluate_critic_and_advantages(
    r: &mut Rollout,
    critic: &Net,
    layout: &CriticLayout,
    cfg: &AlgorithmConfig,
) -> Result<()> {
    let meta = cfg.variant.meta_trajectory();
    if meta && r.agent_order.len() != r.envs {
        return Err(CoreError::AgentOrders { got: r.agent_order.len(), envs: r.envs });
    }
    let cw = layout.width;
    let seqs = critic_sequences(r, meta);
    let hd = critic.hidden();
    let total = r.envs * r.steps * r.agents;
    r.values = vec![0.0; total];
    let mut peek_values = vec![0.0f32; r.peeks.len()];
    // Windows: L consecutive real items inside an episode segment.
    let l = cfg.critic_window();
    let mut window_at: Vec<Vec<Option<usize>>> = Vec::with_capacity(seqs.len());
    r.critic_windows.clear();
    for items in &seqs {
        let mut marks = vec![None; items.len()];
        let mut pos = 0usize;
        for (s, item) in items.iter().enumerate() {
            if let Item::Real { i, reset } = *item {
                if reset {
                    pos = 0;
                }
                if pos.is_multiple_of(l) {
                    marks[s] = Some(r.critic_windows.len());
                    r.critic_windows.push(Window::default());
                }
                if let Some(w) = r.critic_windows.last_mut() {
                    w.steps.push(i);
                }
                pos += 1;
            }
        }
        window_at.push(marks);
    }
    r.critic_states = vec![0.0; r.critic_windows.len() * 2 * hd];
    let mut row = vec![0.0f32; cw];
    let fill = |r: &Rollout, item: Item, row: &mut [f32]| match item {
        Item::Real { i, .. } => r.critic_row(i, layout, row),
        Item::Peek { p, .. } => {
            let peek = &r.peeks[p];
            layout.write(r.group_of_step(peek.at), &peek.input, Some(r.action_of(peek.at)), row);
        }
    };
    if !cfg.variant.recurrent() {
        // Feed-forward: every input at once, in chunks.
        let items: Vec<Item> = seqs.iter().flatten().copied().collect();
        let mut net = StepNet::new(critic, cfg.kernels)?;
        let mut v = Vec::new();
        for chunk in items.chunks(8192) {
            let mut x = vec![0.0f32; chunk.len() * cw];
            for (j, item) in chunk.iter().enumerate() {
                fill(r, *item, &mut row);
                x[j * cw..(j + 1) * cw].copy_from_slice(&row);
            }
            net.step(&x, chunk.len(), &mut HostState::zeros(chunk.len(), hd), &mut v)?;
            for (item, value) in chunk.iter().zip(&v) {
                match *item {
                    Item::Real { i, .. } => r.values[i] = *value,
                    Item::Peek { p, .. } => peek_values[p] = *value,
                }
            }
        }
    } else {
        let mut net = StepNet::new(critic, cfg.kernels)?;
        recurrent_values(r, &mut net, hd, &seqs, &window_at, cw, &mut peek_values, fill)?;
    }
    // Next values.
    let n = r.agents;
    r.next_values = vec![0.0; total];
    for i in 0..total {
        if r.active[i] && r.continues[i] {
            r.next_values[i] = r.values[i + n];
        }
    }
    for (p, peek) in r.peeks.iter().enumerate() {
        r.next_values[peek.at] = peek_values[p];
    }
    // Eq. 3-6, env by env.
    let combination = match (cfg.variant.combines_advantage(), cfg.advantage_divisor) {
        (false, _) => Combination::independent(),
        (true, AdvantageDivisor::ActiveAgents) => Combination::macrpo(cfg.beta),
        (true, AdvantageDivisor::PossibleAgents) => Combination::macrpo_fixed(cfg.beta, n),
    }
    .with_delta(cfg.delta_form)
    .with_bootstrap(match cfg.return_target {
        crate::config::ReturnTarget::DiscountedOwn => crate::advantage::Bootstrap::Own,
        _ => crate::advantage::Bootstrap::Weighted,
    });
    r.advantages = vec![0.0; total];
    r.returns = vec![0.0; total];
    let rewards = learning_rewards(&r.rewards, &r.active, cfg.reward_offset, r.reward_factor.unwrap_or(1.0));
    let per_env = r.steps * n;
    for e in 0..r.envs {
        let span = e * per_env..(e + 1) * per_env;
        let steps = EnvSteps {
            agents: n,
            rewards: &rewards[span.clone()],
            values: &r.values[span.clone()],
            next_values: &r.next_values[span.clone()],
            active: &r.active[span.clone()],
            terminated: &r.terminated[span.clone()],
            continues: &r.continues[span.clone()],
        };
        let (adv, ret) = joint_advantage_and_returns(steps, combination, cfg.gamma, cfg.gae_lambda);
        r.advantages[span.clone()].copy_from_slice(&adv);
        match cfg.return_target {
            crate::config::ReturnTarget::Discounted | crate::config::ReturnTarget::DiscountedOwn => {
                r.returns[span].copy_from_slice(&ret)
            }
            crate::config::ReturnTarget::Lambda => {
                for (j, i) in span.enumerate() {
                    r.returns[i] = adv[j] + r.values[i];
                }
            }
        }
    }
    Ok(())
}

/// The rewards eq. 3-6 learn from: the env's, with `offset` added to every active agent-step
/// (`algorithm.reward_offset`), then multiplied by `factor` (`algorithm.reward_scale`);
/// borrowed unchanged when neither changes them.
fn learning_rewards<'a>(rewards: &'a [f32], active: &[bool], offset: f64, factor: f64) -> std::borrow::Cow<'a, [f32]> {
    if offset == 0.0 && factor == 1.0 {
        return std::borrow::Cow::Borrowed(rewards);
    }
    let (offset, factor) = (offset as f32, factor as f32);
    rewards.iter().zip(active).map(|(r, a)| if *a { (r + offset) * factor } else { *r }).collect()
}

/// The recurrent critic's pass: all sequences side by side, one batched step per item. Real
/// items advance each sequence's carried state; a final-observation peek is valued from that
/// state (or, chained, from the previous peek's) without changing it.
#[allow(clippy::too_many_arguments)]
fn recurrent_values(
    r: &mut Rollout,
    critic: &mut StepNet<'_>,
    hd: usize,
    seqs: &[Vec<Item>],
    window_at: &[Vec<Option<usize>>],
    cw: usize,
    peek_values: &mut [f32],
    fill: impl Fn(&Rollout, Item, &mut [f32]),
) -> Result<()> {
    let b = seqs.len();
    let len = seqs.iter().map(Vec::len).max().unwrap_or(0);
    // A carried sequence goes on from where the previous rollout's ended.
    let mut main = match r.carried.as_ref().and_then(|c| c.critic.clone()) {
        Some(state) if state.h.len() == b * hd && state.hidden == hd => state,
        Some(state) => {
            return Err(CoreError::Config(macrpo_env::FieldError::new(
                "run.carry_episodes",
                format!(
                    "the carried critic state has {} sequences of width {}, the rollout {b} of {hd}",
                    state.h.len() / state.hidden.max(1),
                    state.hidden
                ),
            )));
        }
        None => HostState::zeros(b, hd),
    };
    let mut peek_state = HostState::zeros(b, hd);
    let mut input = HostState::zeros(b, hd);
    let mut x = vec![0.0f32; b * cw];
    let mut v = Vec::with_capacity(b);
    let copy_row = |from: &HostState, to: &mut HostState, q: usize| {
        to.h[q * hd..(q + 1) * hd].copy_from_slice(&from.h[q * hd..(q + 1) * hd]);
        to.c[q * hd..(q + 1) * hd].copy_from_slice(&from.c[q * hd..(q + 1) * hd]);
    };
    for s in 0..len {
        for (q, items) in seqs.iter().enumerate() {
            let row = &mut x[q * cw..(q + 1) * cw];
            match items.get(s).copied() {
                Some(it @ Item::Real { reset, .. }) => {
                    fill(r, it, row);
                    if reset {
                        main.reset_row(q);
                    }
                    // A window starting here stores the state after the reset, before this item.
                    if let Some(w) = window_at[q].get(s).copied().flatten() {
                        let dst = &mut r.critic_states[w * 2 * hd..(w + 1) * 2 * hd];
                        dst[..hd].copy_from_slice(&main.h[q * hd..(q + 1) * hd]);
                        dst[hd..].copy_from_slice(&main.c[q * hd..(q + 1) * hd]);
                    }
                    copy_row(&main, &mut input, q);
                }
                Some(it @ Item::Peek { chained, .. }) => {
                    fill(r, it, row);
                    copy_row(if chained { &peek_state } else { &main }, &mut input, q);
                }
                None => row.fill(0.0),
            }
        }
        critic.step(&x, b, &mut input, &mut v)?;
        for (q, items) in seqs.iter().enumerate() {
            match items.get(s) {
                Some(Item::Real { i, .. }) => {
                    r.values[*i] = v[q];
                    copy_row(&input, &mut main, q);
                }
                Some(Item::Peek { p, .. }) => {
                    peek_values[*p] = v[q];
                    copy_row(&input, &mut peek_state, q);
                }
                None => {}
            }
        }
    }
    r.carry.critic = Some(main);
    Ok(())
}

/// Draws the meta-trajectory's agent order of each env: random when `randomize` and N > 2,
/// else 0..N.
pub fn agent_orders(envs: usize, agents: usize, randomize: bool, rng: &mut ChaCha8Rng) -> Vec<Vec<usize>> {
    (0..envs)
        .map(|_| {
            let mut order: Vec<usize> = (0..agents).collect();
            if randomize && agents > 2 {
                order.shuffle(rng);
            }
            order
        })
        .collect()
}

/// Shuffles `0..count` with `rng`.
pub fn shuffled(count: usize, rng: &mut ChaCha8Rng) -> Vec<usize> {
    let mut v: Vec<usize> = (0..count).collect();
    v.shuffle(rng);
    v
}

/// Checks that a rollout has data to train on.
pub fn ensure_trainable(r: &Rollout) -> Result<()> {
    if r.actor_window_count() == 0 || r.critic_windows.is_empty() {
        return Err(CoreError::Config(macrpo_env::FieldError::new(
            "run.steps_per_iteration",
            "the rollout produced no training windows",
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny_rollout() -> Rollout {
        // 1 env, 4 steps, 3 agents; an episode starts at t = 0 and t = 2; agent 1 leaves after t = 0.
        let (e, t, n) = (1, 4, 3);
        let total = e * t * n;
        let mut r = Rollout {
            envs: e,
            steps: t,
            agents: n,
            obs_stride: 1,
            action_stride: 1,
            plan: GroupPlan::single(n, 1, crate::policy::ActionHead::Categorical { n: 2 }, 4, 1e-3),
            obs: (0..total).map(|i| i as f32).collect(),
            actions: vec![0.0; total],
            log_probs: vec![0.0; total],
            rewards: vec![0.0; total],
            active: vec![true; total],
            terminated: vec![false; total],
            truncated: vec![false; total],
            continues: vec![true; total],
            episode_start: vec![true, false, true, false],
            life_start: vec![false; total],
            agent_order: vec![vec![2, 0, 1]],
            ..Default::default()
        };
        r.active[4] = false; // agent 1 at t = 1
        r.terminated[1] = true;
        r.continues[1] = false;
        for k in 0..3 {
            r.truncated[3 + k] = k != 1;
            r.continues[3 + k] = false;
            r.continues[9 + k] = false;
        }
        r.peeks = vec![Peek { at: 3, input: vec![100.0] }, Peek { at: 5, input: vec![102.0] }];
        r
    }

    #[test]
    fn an_episode_that_starts_with_no_agent_resets_the_meta_trajectory_at_its_first_item() {
        // The second episode (t = 2) has no agent active at its first step (an env with idle
        // steps: no vehicle on the road yet); the reset goes to its first item, at t = 3.
        let mut r = tiny_rollout();
        for k in 0..3 {
            r.active[6 + k] = false;
            r.continues[6 + k] = false;
        }
        r.life_start[9] = true;
        r.life_start[11] = true;
        r.active[10] = false;
        let seqs = critic_sequences(&r, true);
        let second: Vec<&Item> = seqs[0].iter().skip_while(|it| !matches!(it, Item::Real { i: 11, .. })).collect();
        assert_eq!(second, vec![&Item::Real { i: 11, reset: true }, &Item::Real { i: 9, reset: false }]);
    }

    #[test]
    fn meta_trajectory_follows_agent_order_and_resets_at_episode_start() {
        let r = tiny_rollout();
        let seqs = critic_sequences(&r, true);
        assert_eq!(seqs.len(), 1);
        let want = vec![
            Item::Real { i: 2, reset: true },
            Item::Real { i: 0, reset: false },
            Item::Real { i: 1, reset: false },
            Item::Real { i: 5, reset: false },
            Item::Real { i: 3, reset: false },
            // agent 1 left: no slot; then the truncated agents' final observations, in order.
            Item::Peek { p: 1, chained: false },
            Item::Peek { p: 0, chained: true },
            Item::Real { i: 8, reset: true },
            Item::Real { i: 6, reset: false },
            Item::Real { i: 7, reset: false },
            Item::Real { i: 11, reset: false },
            Item::Real { i: 9, reset: false },
            Item::Real { i: 10, reset: false },
        ];
        assert_eq!(seqs[0], want);
        let per_agent = critic_sequences(&r, false);
        assert_eq!(per_agent.len(), 3);
        assert_eq!(
            per_agent[1],
            vec![
                Item::Real { i: 1, reset: true },
                Item::Real { i: 7, reset: true },
                Item::Real { i: 10, reset: false }
            ]
        );
    }

    #[test]
    fn critic_windows_stay_inside_segments() {
        let mut r = tiny_rollout();
        let critic = Net::new(0, 1, 4, 1, true, 1.0, candle_core::DType::F32, &candle_core::Device::Cpu).unwrap();
        let cfg = AlgorithmConfig { sequence_length: 2, ..Default::default() };
        let layout = r.plan.critic_layout(cfg.critic_input);
        evaluate_critic_and_advantages(&mut r, &critic, &layout, &cfg).unwrap();
        let w: Vec<Vec<usize>> = r.critic_windows.iter().map(|w| w.steps.clone()).collect();
        assert_eq!(w, vec![vec![2, 0], vec![1, 5], vec![3], vec![8, 6], vec![7, 11], vec![9, 10]]);
        // Windows that start an episode start from the zero state.
        let hd = 4;
        assert!(r.critic_states[..2 * hd].iter().all(|v| *v == 0.0));
        assert!(r.critic_states[3 * 2 * hd..4 * 2 * hd].iter().all(|v| *v == 0.0));
        assert!(r.critic_states[2 * hd..2 * 2 * hd].iter().any(|v| *v != 0.0));
        // The peeks give the truncated agents' next values; the terminated agent bootstraps 0.
        assert!(r.next_values[3] != 0.0 && r.next_values[5] != 0.0);
        assert_eq!(r.next_values[1], 0.0);
        // A continuing agent's next value is its value at the next step.
        assert_eq!(r.next_values[0], r.values[3]);
    }

    #[test]
    fn a_rollout_without_agent_orders_is_an_error_not_a_panic() {
        let mut r = tiny_rollout();
        r.agent_order.clear();
        let critic = Net::new(0, 1, 4, 1, true, 1.0, candle_core::DType::F32, &candle_core::Device::Cpu).unwrap();
        let cfg = AlgorithmConfig { sequence_length: 2, ..Default::default() };
        let layout = r.plan.critic_layout(cfg.critic_input);
        let e = evaluate_critic_and_advantages(&mut r, &critic, &layout, &cfg).unwrap_err();
        assert!(matches!(e, CoreError::AgentOrders { got: 0, envs: 1 }), "{e}");
    }

    #[test]
    fn the_critic_windows_take_their_own_length() {
        // The same rollout as above, with actor windows of 2 and critic windows of 3 meta-steps.
        let mut r = tiny_rollout();
        let steps = |r: &Rollout| -> Vec<Vec<usize>> {
            r.actor.iter().flat_map(|g| g.windows.iter().map(|w| w.steps.clone())).collect()
        };
        let actor_windows = steps(&r);
        let critic = Net::new(0, 1, 4, 1, true, 1.0, candle_core::DType::F32, &candle_core::Device::Cpu).unwrap();
        let cfg = AlgorithmConfig { sequence_length: 2, critic_sequence_length: Some(3), ..Default::default() };
        let layout = r.plan.critic_layout(cfg.critic_input);
        evaluate_critic_and_advantages(&mut r, &critic, &layout, &cfg).unwrap();
        let w: Vec<Vec<usize>> = r.critic_windows.iter().map(|w| w.steps.clone()).collect();
        assert_eq!(w, vec![vec![2, 0, 1], vec![5, 3], vec![8, 6, 7], vec![11, 9, 10]]);
        assert_eq!(steps(&r), actor_windows, "the actor's windows keep sequence_length");
        // Each window starts from the state the critic pass carried to it.
        let hd = 4;
        assert!(r.critic_states[..2 * hd].iter().all(|v| *v == 0.0));
        assert!(r.critic_states[2 * hd..2 * 2 * hd].iter().any(|v| *v != 0.0));
        assert!(r.critic_states[2 * 2 * hd..3 * 2 * hd].iter().all(|v| *v == 0.0));
    }

    #[test]
    fn the_reward_offset_and_factor_change_active_steps_only() {
        let rewards = [-1.5, 0.0, -2.0, 3.0];
        let active = [true, false, true, true];
        assert!(matches!(learning_rewards(&rewards, &active, 0.0, 1.0), std::borrow::Cow::Borrowed(_)));
        assert_eq!(&*learning_rewards(&rewards, &active, 1.0, 1.0), &[-0.5, 0.0, -1.0, 4.0]);
        // The offset first, then the factor: (-1.5 + 1) * 2 = -1, (3 + 1) * 2 = 8.
        assert_eq!(&*learning_rewards(&rewards, &active, 1.0, 2.0), &[-1.0, 0.0, -2.0, 8.0]);
    }

    #[test]
    fn orders_are_random_only_above_two_agents() {
        let mut rng = <ChaCha8Rng as rand::SeedableRng>::seed_from_u64(3);
        let two = agent_orders(10, 2, true, &mut rng);
        assert!(two.iter().all(|o| o == &vec![0, 1]));
        let five = agent_orders(20, 5, true, &mut rng);
        assert!(five.iter().any(|o| o != &vec![0, 1, 2, 3, 4]));
        for o in &five {
            let mut s = o.clone();
            s.sort();
            assert_eq!(s, vec![0, 1, 2, 3, 4]);
        }
        let fixed = agent_orders(3, 5, false, &mut rng);
        assert!(fixed.iter().all(|o| o == &vec![0, 1, 2, 3, 4]));
    }
}
