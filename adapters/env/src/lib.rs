//! The multi-agent environment trait every simulator adapter implements, with PettingZoo
//! Parallel semantics, and [`VecEnv`], which steps many environments in parallel threads.
//!
//! Semantics, in PettingZoo's words:
//! - an env has a fixed list of *possible agents*; each has its own observation and action space;
//! - `reset(seed)` starts an episode and gives an observation to every agent that starts in it;
//! - `step(actions)` takes one action per *active* agent and gives each of them an observation,
//!   a reward, and two flags: `terminated` (the episode ended for it inside the MDP: no bootstrap)
//!   and `truncated` (it was cut off from outside, e.g. a time limit: its observation is the final
//!   observation, to bootstrap from);
//! - an agent whose `terminated` or `truncated` flag is set leaves;
//! - agents may **join mid-episode** (PettingZoo agents that appear in `env.agents` after the
//!   reset, vehicles that enter a network): a step's result marks a slot that was empty before
//!   it [`AgentStep::joined`], with the new agent's first observation. A slot may host several
//!   agents in turn within one episode (vehicle A arrives, vehicle B enters the same slot); each
//!   is its own *life*: its own recurrent state, its own return chain and its own name
//!   ([`AgentStep::life`], e.g. the vehicle id). A slot whose agent leaves at a step is empty in
//!   that step's result; the next life may join it from the following step on;
//! - the episode is over when no agent is active after a step, unless the env declares
//!   [`EnvSpec::idle_steps`]: then steps with no active agent are part of the episode (no
//!   learning vehicle on the road yet, or between two), a reset may start none, and the env
//!   ends the episode itself by setting [`Transition::ended`] (its time limit).
//!
//! Agents belong to **groups** ([`EnvSpec::groups`]): a group's agents share an actor, so they
//! share one observation width and one action space; different groups may differ in both.
//! A discrete agent may carry an **action mask** with its observation
//! ([`AgentStep::action_mask`], PettingZoo's `action_mask`): the actions it may take next.
//!
//! Actions travel as flat `f32` slices, [`EnvSpec::action_stride`] numbers per agent slot (the
//! widest action of any agent; a narrower agent's action is at the start of its part): a box
//! action is its vector, a discrete action is its index stored as an `f32` (exact below 2^24).
//! This keeps the step loop free of allocation and maps directly onto the worker protocol of
//! Python adapters.

pub mod cluster;
pub mod kind;
pub mod scene;
pub use cluster::ClusterConfig;
pub use kind::{EnvFactory, EnvKind, EnvPlan, FieldError, PathUse, ThreadStart};
pub use scene::{Scene, SceneObject, Shape};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Errors of an environment or of the runner.
#[derive(Debug, thiserror::Error)]
pub enum EnvError {
    /// An action is outside the agent's action space.
    #[error("env {env}: agent {agent}: invalid action: {detail}")]
    InvalidAction {
        /// Environment name.
        env: String,
        /// Agent name.
        agent: String,
        /// What is wrong with it.
        detail: String,
    },
    /// The env broke one of the trait's rules (an agent came back, a wrong observation size, ...).
    #[error("env {env}: protocol violation: {detail}")]
    Protocol {
        /// Environment name.
        env: String,
        /// What happened.
        detail: String,
    },
    /// The simulator itself failed.
    #[error("env {env}: simulator failed{}: {message}", agent.as_ref().map(|a| format!(" (agent {a})")).unwrap_or_default())]
    Simulator {
        /// Environment name.
        env: String,
        /// The agent concerned, when known.
        agent: Option<String>,
        /// The simulator's message.
        message: String,
    },
    /// The simulator returned a NaN or infinite reward or observation.
    #[error("env {env} (env {index} of the run): agent {agent}: {what} is {value} at step {step} of its episode")]
    NonFinite {
        /// Environment name.
        env: String,
        /// The env's index among the run's envs.
        index: usize,
        /// The agent whose number it is.
        agent: String,
        /// `reward` or `observation[k]`.
        what: String,
        /// The value (NaN, inf or -inf).
        value: f32,
        /// Steps into the episode (0: its reset).
        step: usize,
    },
    /// An agent's observation or action space cannot be learned from or acted in (no numbers,
    /// no choices, bounds that are NaN or crossed): the env's settings made it so.
    #[error("env {env}: agent {agent}: its {what} space {detail}")]
    Space {
        /// Environment name.
        env: String,
        /// The agent whose space it is.
        agent: String,
        /// `observation` or `action`.
        what: &'static str,
        /// What is wrong with it.
        detail: String,
    },
    /// Bad configuration for an env.
    #[error("env {env}: invalid configuration: {detail}")]
    Config {
        /// Environment name.
        env: String,
        /// What is wrong.
        detail: String,
    },
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, EnvError>;

/// An observation or action space.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Space {
    /// A box of `low.len()` real numbers, each within its bounds (bounds may be infinite).
    Box {
        /// Lower bounds, one per dimension.
        low: Vec<f32>,
        /// Upper bounds, one per dimension.
        high: Vec<f32>,
    },
    /// One of `n` choices, `0..n`.
    Discrete {
        /// Number of choices.
        n: usize,
    },
}

impl Space {
    /// A box with the same bounds in every dimension.
    pub fn uniform_box(dim: usize, low: f32, high: f32) -> Self {
        Space::Box { low: vec![low; dim], high: vec![high; dim] }
    }

    /// Numbers one value of this space takes in a flat buffer (a discrete value takes one).
    pub fn width(&self) -> usize {
        match self {
            Space::Box { low, .. } => low.len(),
            Space::Discrete { .. } => 1,
        }
    }

    /// Whether `value` (flat, [`Space::width`] numbers) lies in the space.
    pub fn contains(&self, value: &[f32]) -> bool {
        match self {
            Space::Box { low, high } => {
                value.len() == low.len()
                    && value.iter().zip(low.iter().zip(high)).all(|(v, (l, h))| *v >= *l && *v <= *h)
            }
            Space::Discrete { n } => {
                value.len() == 1 && value[0] >= 0.0 && value[0].fract() == 0.0 && (value[0] as usize) < *n
            }
        }
    }
}

/// What an env is: its agents and their spaces. Must not change during the env's life.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EnvSpec {
    /// Short name used in messages and recordings, e.g. `navigation`.
    pub name: String,
    /// Names of the possible agents; an agent's index in this list is its slot everywhere.
    pub agents: Vec<String>,
    /// Observation space of each possible agent.
    pub observation_spaces: Vec<Space>,
    /// Action space of each possible agent.
    pub action_spaces: Vec<Space>,
    /// The group of each possible agent (same order as `agents`), as the env declares it (a
    /// PettingZoo env's agent-name prefixes); empty: every agent is in one group, `shared`.
    /// A scenario may regroup agents (`[algorithm.groups]`).
    #[serde(default)]
    pub groups: Vec<String>,
    /// The episode may have steps with no active agent (vehicles that have not departed yet,
    /// or none on the road between two): a reset may start no agent, such a step takes no
    /// action, and the episode ends only when a step sets [`Transition::ended`]. False
    /// (PettingZoo's rule): the episode ends when no agent is active after a step.
    #[serde(default)]
    pub idle_steps: bool,
}

impl EnvSpec {
    /// Number of possible agents.
    pub fn num_agents(&self) -> usize {
        self.agents.len()
    }

    /// The group the env declares agent `k` in (`shared` when it declares none).
    pub fn group_of(&self, k: usize) -> &str {
        self.groups.get(k).map_or("shared", String::as_str)
    }

    /// Whether the episode is over after the step that gave `t`: the env lost it, ended it, or
    /// (unless the env has [`EnvSpec::idle_steps`]) no agent is active any more.
    pub fn episode_over(&self, t: &Transition) -> bool {
        t.aborted || t.ended || (!self.idle_steps && t.agents.iter().all(|a| !a.active || a.done()))
    }

    /// Numbers per agent slot in an action buffer: the widest action of any agent.
    pub fn action_stride(&self) -> usize {
        self.action_spaces.iter().map(Space::width).max().unwrap_or(0)
    }

    /// Checks the spec's own consistency: one space and one group per agent, unique names.
    pub fn validate(&self) -> Result<()> {
        let protocol = |detail: String| EnvError::Protocol { env: self.name.clone(), detail };
        let n = self.agents.len();
        if n == 0 {
            return Err(protocol("the env has no agents".into()));
        }
        if self.observation_spaces.len() != n || self.action_spaces.len() != n {
            return Err(protocol(format!(
                "{n} agents but {} observation and {} action spaces",
                self.observation_spaces.len(),
                self.action_spaces.len()
            )));
        }
        if !self.groups.is_empty() && self.groups.len() != n {
            return Err(protocol(format!("{n} agents but {} group names", self.groups.len())));
        }
        for (k, a) in self.agents.iter().enumerate() {
            if self.agents[..k].contains(a) {
                return Err(protocol(format!("agent name {a} appears twice")));
            }
        }
        for (k, agent) in self.agents.iter().enumerate() {
            for (what, space) in [("observation", &self.observation_spaces[k]), ("action", &self.action_spaces[k])] {
                if let Some(detail) = space_fault(space, what == "action") {
                    return Err(EnvError::Space { env: self.name.clone(), agent: agent.clone(), what, detail });
                }
            }
        }
        Ok(())
    }

    /// The observation width shared by all agents, or an error if they differ (for code that
    /// handles one group only; the learner handles groups of different widths).
    pub fn shared_observation_width(&self) -> Result<usize> {
        shared_width(&self.name, "observation", &self.observation_spaces)
    }

    /// The action space shared by all agents, or an error if they differ.
    pub fn shared_action_space(&self) -> Result<&Space> {
        let first = self
            .action_spaces
            .first()
            .ok_or_else(|| EnvError::Protocol { env: self.name.clone(), detail: "the env has no agents".into() })?;
        if let Some(i) = self.action_spaces.iter().position(|s| s != first) {
            return Err(EnvError::Protocol {
                env: self.name.clone(),
                detail: format!(
                    "agent {} has another action space than agent {}; parameter sharing needs one",
                    self.agents[i], self.agents[0]
                ),
            });
        }
        Ok(first)
    }
}

/// What makes `space` unusable (`None`: nothing): no numbers to observe or act with, no choice,
/// bounds of unequal lengths, NaN or crossed; an action box needs finite bounds too (the
/// Gaussian's actions are clipped to them).
fn space_fault(space: &Space, action: bool) -> Option<String> {
    match space {
        Space::Discrete { n: 0 } => Some("has no choices (`Discrete(0)`)".into()),
        Space::Discrete { .. } => None,
        Space::Box { low, high } if low.len() != high.len() => {
            Some(format!("has {} lower but {} upper bounds", low.len(), high.len()))
        }
        Space::Box { low, .. } if low.is_empty() => Some(
            "has no numbers (width 0): the env's settings give it nothing to observe or act with (a count of \
             observed vehicles, lanes or features of 0?)"
                .into(),
        ),
        Space::Box { low, high } => low.iter().zip(high).enumerate().find_map(|(i, (l, h))| {
            if l.is_nan() || h.is_nan() {
                Some(format!("has a NaN bound in dimension {i}"))
            } else if l > h {
                Some(format!("has its lower bound {l} above its upper bound {h} in dimension {i}"))
            } else if action && !(l.is_finite() && h.is_finite()) {
                Some(format!("has an infinite bound in dimension {i} ({l} to {h}); an action box needs finite bounds"))
            } else {
                None
            }
        }),
    }
}

fn shared_width(env: &str, what: &str, spaces: &[Space]) -> Result<usize> {
    let first = spaces
        .first()
        .map(Space::width)
        .ok_or_else(|| EnvError::Protocol { env: env.into(), detail: "the env has no agents".into() })?;
    if spaces.iter().any(|s| s.width() != first) {
        return Err(EnvError::Protocol {
            env: env.into(),
            detail: format!("agents have {what} spaces of different widths"),
        });
    }
    Ok(first)
}

/// One agent's part of a reset or step result.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct AgentStep {
    /// The agent took part in this step (it was active before it). Inactive slots carry no data.
    pub active: bool,
    /// Its observation after the step; for a truncated agent this is the final observation.
    pub obs: Vec<f32>,
    /// Its reward for the step (0 after a reset).
    pub reward: f32,
    /// Its episode ended inside the MDP; it leaves.
    pub terminated: bool,
    /// Its episode was cut off (time limit); it leaves; bootstrap from `obs`.
    pub truncated: bool,
    /// A new life starts in this slot at this step (the slot was empty before it): `obs` is its
    /// first observation, `reward` is 0 and it is not done. Never set by a reset (every agent of
    /// a reset starts a life).
    pub joined: bool,
    /// The name of the life that starts here (at a reset or a join), e.g. a vehicle id; `None`:
    /// the slot's agent name. Ignored at other steps.
    pub life: Option<String>,
    /// For a discrete agent: which actions it may take next (PettingZoo's `action_mask`), one
    /// flag per action with at least one set; empty: all of them. Always empty for box actions.
    pub action_mask: Vec<bool>,
}

impl AgentStep {
    /// Whether the agent leaves after this step.
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// The result of a reset or step, one [`AgentStep`] per possible agent.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Transition {
    /// Per possible agent, in [`EnvSpec::agents`] order.
    pub agents: Vec<AgentStep>,
    /// The simulator lost the episode (its worker process died and was restarted): the agent
    /// slots carry nothing, the episode is over, and what was collected of it must be neither
    /// learned from nor scored. Only a step sets it.
    pub aborted: bool,
    /// The env ended the episode at this step (its time limit): every agent that was active
    /// before it is done in it (truncated, unless it terminated). Only a step sets it; an env
    /// with [`EnvSpec::idle_steps`] must, any other may.
    pub ended: bool,
}

impl Transition {
    /// A transition with `n` inactive slots.
    pub fn with_agents(n: usize) -> Self {
        Transition { agents: vec![AgentStep::default(); n], aborted: false, ended: false }
    }
}

/// What a [`VecEnv`] does when an env returns a NaN or infinite reward or observation.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum NonFinitePolicy {
    /// Warn, naming the env, agent and step, and discard the episode like one whose worker
    /// died ([`Transition::aborted`]): it is neither learned from nor scored, and the env is
    /// reset. A reset that gives a non-finite observation is retried twice, then an error.
    #[default]
    Discard,
    /// Stop with [`EnvError::NonFinite`].
    Stop,
}

/// The first non-finite reward or observation of an active agent in `out`, as the error that
/// names it (`index`: the env's index in its run; `step`: steps into the episode).
pub fn non_finite(spec: &EnvSpec, index: usize, step: usize, out: &Transition) -> Option<EnvError> {
    for (k, a) in out.agents.iter().enumerate() {
        if !a.active {
            continue;
        }
        let bad = if a.reward.is_finite() {
            a.obs.iter().position(|v| !v.is_finite()).map(|i| (format!("observation[{i}]"), a.obs[i]))
        } else {
            Some(("reward".to_string(), a.reward))
        };
        if let Some((what, value)) = bad {
            return Some(EnvError::NonFinite {
                env: spec.name.clone(),
                index,
                agent: spec.agents.get(k).cloned().unwrap_or_else(|| format!("#{k}")),
                what,
                value,
                step,
            });
        }
    }
    None
}

/// A multi-agent environment with PettingZoo Parallel semantics (see the crate docs).
///
/// Every env owns its random number generator: `reset(Some(seed))` reseeds it, `reset(None)`
/// continues it, so the same seeds give the same episodes whatever thread runs the env.
pub trait MultiAgentEnv: Send {
    /// The env's agents and spaces.
    fn spec(&self) -> &EnvSpec;

    /// Starts an episode, writing each starting agent's observation into `out`
    /// (resized by the env to one slot per possible agent).
    fn reset(&mut self, seed: Option<u64>, out: &mut Transition) -> Result<()>;

    /// Applies one action per active agent (`actions` holds [`EnvSpec::action_stride`] numbers
    /// per possible agent, a narrower agent's action at the start of its part; inactive agents'
    /// numbers are ignored) and writes the result into `out`. An env that reuses `out` must
    /// clear what no longer holds: `joined`, `life` and `action_mask` included.
    fn step(&mut self, actions: &[f32], out: &mut Transition) -> Result<()>;

    /// The current state as a scene for recordings (`None`: this env draws nothing).
    fn scene(&self) -> Option<Scene> {
        None
    }

    /// Named numbers describing the episode that just ended (or the current one), e.g.
    /// `success` 0/1; evaluation reports their means over episodes. A metric an episode cannot
    /// say anything about is NaN and left out of the mean (a yield rate of an uncontested
    /// episode). Empty by default.
    fn episode_metrics(&self) -> Vec<(String, f64)> {
        Vec::new()
    }

    /// Facts about this env that someone checking a scenario wants to see, one sentence each
    /// (SUMO: the simulated window and how many vehicles depart in it); `macrpo scenario
    /// check` prints them. None by default.
    fn notes(&self) -> Vec<String> {
        Vec::new()
    }

    /// The env runs in another process (an env worker) and the thread that steps it only
    /// waits for the reply: [`VecEnv`] then gives each env a task of its own, so that the
    /// processes run at once, instead of stepping envs in batches of
    /// [`VecEnv::ENVS_PER_TASK`] on one thread. False by default.
    fn in_another_process(&self) -> bool {
        false
    }

    /// For an env in another process: steps per second of `steps` steps taken inside that
    /// process with no round trip to this one (random allowed actions, a new episode whenever
    /// one ends, the first seeded with `seed`), the baseline that the cost of the round trips
    /// is measured against (`macrpo bench --bridge`). `None`: the env cannot time itself so.
    fn time_steps_inside(&mut self, steps: usize, seed: u64) -> Option<Result<f64>> {
        let _ = (steps, seed);
        None
    }
}

/// Checks a reset's result against the rules of the trait: no agent joins (every agent of a
/// reset starts a life), at least one is active (unless the env has [`EnvSpec::idle_steps`]),
/// the episode does not end, and the per-agent checks of [`check_transition`].
pub fn check_reset(spec: &EnvSpec, out: &Transition) -> Result<()> {
    let protocol = |detail: String| EnvError::Protocol { env: spec.name.clone(), detail };
    if let Some(k) = out.agents.iter().position(|a| a.joined) {
        return Err(protocol(format!("agent {} is marked joined by a reset", spec.agents[k])));
    }
    let active: Vec<bool> = out.agents.iter().map(|a| a.active).collect();
    check_transition(spec, &active, out)?;
    if !spec.idle_steps && !active.iter().any(|a| *a) {
        return Err(protocol("reset started an episode with no active agent".into()));
    }
    if out.ended {
        return Err(protocol("a reset ended the episode it started".into()));
    }
    Ok(())
}

/// Checks a step's result against the rules of the trait; used by [`VecEnv`] and the
/// conformance tests. `was_active` holds which agents were active before the step.
pub fn check_transition(spec: &EnvSpec, was_active: &[bool], out: &Transition) -> Result<()> {
    let protocol = |detail: String| EnvError::Protocol { env: spec.name.clone(), detail };
    if out.agents.len() != spec.num_agents() {
        return Err(protocol(format!(
            "{} agent slots returned, {} possible agents",
            out.agents.len(),
            spec.num_agents()
        )));
    }
    for (k, a) in out.agents.iter().enumerate() {
        let name = &spec.agents[k];
        if !a.active && was_active[k] {
            return Err(protocol(format!("agent {name} vanished without being terminated or truncated")));
        }
        if a.active && !was_active[k] && !a.joined {
            return Err(protocol(format!(
                "agent {name} came back, or appeared, in a slot that was empty before the step without `joined` \
                 (an agent that joins mid-episode, or a new life in a freed slot, must set it)"
            )));
        }
        if a.joined && was_active[k] {
            return Err(protocol(format!("agent {name} joined a slot whose agent had not left")));
        }
        if a.joined && (!a.active || a.done()) {
            return Err(protocol(format!("agent {name} joined already done (or inactive)")));
        }
        if a.joined && a.reward != 0.0 {
            return Err(protocol(format!(
                "agent {name} joined with a reward of {} (a life earns none before it acts)",
                a.reward
            )));
        }
        if !a.active {
            continue;
        }
        if out.ended && !a.done() {
            return Err(protocol(format!(
                "the episode ended with agent {name} still active (truncate or terminate it in the last step)"
            )));
        }
        let (obs_space, act_space) = (&spec.observation_spaces[k], &spec.action_spaces[k]);
        if a.obs.len() != obs_space.width() {
            return Err(protocol(format!(
                "agent {name}: observation of width {}, its space has {}",
                a.obs.len(),
                obs_space.width()
            )));
        }
        if a.obs.iter().any(|v| !v.is_finite()) {
            return Err(protocol(format!("agent {name}: observation is not finite")));
        }
        if !a.action_mask.is_empty() {
            match act_space {
                Space::Discrete { n } if a.action_mask.len() == *n => {
                    if !a.done() && !a.action_mask.iter().any(|m| *m) {
                        return Err(protocol(format!("agent {name}: its action mask allows no action")));
                    }
                }
                Space::Discrete { n } => {
                    return Err(protocol(format!(
                        "agent {name}: action mask of {} flags, its space has {n} actions",
                        a.action_mask.len()
                    )));
                }
                Space::Box { .. } => {
                    return Err(protocol(format!("agent {name}: an action mask on a box action space")));
                }
            }
        }
    }
    Ok(())
}

/// One env of a [`VecEnv`] with its last results.
#[derive(Debug, Clone, Default)]
pub struct EnvSlot {
    /// The last step's result (after a reset: the reset's result).
    pub last: Transition,
    /// Set when the last step ended the episode and the env was reset: the new episode's start.
    pub reset: Option<Transition>,
    /// Which agents are active now (before the next step).
    pub active: Vec<bool>,
    /// Steps taken in the current episode.
    pub episode_steps: usize,
    /// When the last step ended an episode: the env's metrics of it, taken before the reset.
    pub ended_metrics: Option<Vec<(String, f64)>>,
    /// The last step lost the episode ([`Transition::aborted`]): discard it; `reset` holds the
    /// next episode's start.
    pub aborted: bool,
    /// Which agents start a life with their current observation (every active agent of a new
    /// episode; the agents that joined at the last step).
    pub starting: Vec<bool>,
    /// The name of each slot's current (or last) life: [`AgentStep::life`], else the agent's
    /// name for the slot's first life of the episode and `<agent>#<n>` for its n-th.
    pub lives: Vec<String>,
    /// Lives started in each slot in this episode.
    pub life_counts: Vec<usize>,
    /// The last step ended the episode and the env was not reset (auto-reset off): it may not
    /// be stepped until it is.
    pub over: bool,
}

impl EnvSlot {
    /// The observations agents act on next: those of the new episode if one just started.
    pub fn current(&self) -> &Transition {
        self.reset.as_ref().unwrap_or(&self.last)
    }
}

/// Steps `E` environments in parallel threads and resets each when its episode is over.
pub struct VecEnv {
    envs: Vec<Box<dyn MultiAgentEnv>>,
    slots: Vec<EnvSlot>,
    spec: EnvSpec,
    action_stride: usize,
    auto_reset: bool,
    non_finite: NonFinitePolicy,
    /// Envs one thread steps in turn: [`VecEnv::ENVS_PER_TASK`], or 1 for envs in other
    /// processes ([`MultiAgentEnv::in_another_process`]).
    per_task: usize,
}

impl std::fmt::Debug for VecEnv {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("VecEnv").field("spec", &self.spec).field("num_envs", &self.envs.len()).finish()
    }
}

impl VecEnv {
    /// Envs stepped in turn by one thread, for envs in this process: a step of a native env
    /// takes microseconds, less than handing it to another thread.
    pub const ENVS_PER_TASK: usize = 4;

    /// Wraps environments that must all have the same spec.
    pub fn new(envs: Vec<Box<dyn MultiAgentEnv>>) -> Result<Self> {
        let first = envs
            .first()
            .ok_or_else(|| EnvError::Config { env: "vec".into(), detail: "at least one env is needed".into() })?;
        let spec = first.spec().clone();
        if let Some(i) = envs.iter().position(|e| e.spec() != &spec) {
            return Err(EnvError::Protocol {
                env: spec.name.clone(),
                detail: format!("env {i} has another spec than env 0"),
            });
        }
        spec.validate()?;
        let action_stride = spec.action_stride();
        let slots = vec![EnvSlot::default(); envs.len()];
        let per_task = if first.in_another_process() { 1 } else { Self::ENVS_PER_TASK };
        Ok(VecEnv {
            envs,
            slots,
            spec,
            action_stride,
            auto_reset: true,
            non_finite: NonFinitePolicy::Discard,
            per_task,
        })
    }

    /// With `false`, an env whose episode ended is left as it ended (its scene shows the end)
    /// instead of being reset: [`VecEnv::reset_all`] must start the next episode before the
    /// next step. On by default.
    pub fn set_auto_reset(&mut self, on: bool) {
        self.auto_reset = on;
    }

    /// What a non-finite reward or observation does ([`NonFinitePolicy::Discard`] by default).
    pub fn set_non_finite(&mut self, policy: NonFinitePolicy) {
        self.non_finite = policy;
    }

    /// The shared spec.
    pub fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    /// Number of envs.
    pub fn len(&self) -> usize {
        self.envs.len()
    }

    /// Always false: a `VecEnv` holds at least one env.
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    /// Numbers per agent slot in an action buffer ([`EnvSpec::action_stride`]).
    pub fn action_stride(&self) -> usize {
        self.action_stride
    }

    /// Env `e`'s current scene (after an episode end: the next episode's start).
    pub fn scene(&self, e: usize) -> Option<Scene> {
        self.envs.get(e).and_then(|env| env.scene())
    }

    /// Per env: the last transition, the reset that followed it (if the episode ended), which
    /// agents act next and the steps into the current episode.
    pub fn slots(&self) -> &[EnvSlot] {
        &self.slots
    }

    /// Resets env `e` with `seeds[e]`.
    pub fn reset_all(&mut self, seeds: &[u64]) -> Result<()> {
        let (spec, policy) = (&self.spec, self.non_finite);
        self.envs
            .par_iter_mut()
            .zip(self.slots.par_iter_mut())
            .zip(seeds.par_iter())
            .enumerate()
            .with_min_len(self.per_task)
            .try_for_each(|(e, ((env, slot), seed))| reset_slot(spec, e, policy, env.as_mut(), slot, Some(*seed)))
    }

    /// Steps every env; `actions` holds `num_agents * action_stride` numbers per env. An env whose
    /// episode ends is reset (continuing its own RNG) and its new start is in [`EnvSlot::reset`].
    pub fn step(&mut self, actions: &[f32]) -> Result<()> {
        let per_env = self.spec.num_agents() * self.action_stride;
        if actions.len() != per_env * self.envs.len() {
            return Err(EnvError::Protocol {
                env: self.spec.name.clone(),
                detail: format!("{} action numbers given, {} expected", actions.len(), per_env * self.envs.len()),
            });
        }
        if let Some(e) =
            self.slots.iter().position(|s| s.over || (!self.spec.idle_steps && !s.active.iter().any(|a| *a)))
        {
            return Err(EnvError::Protocol {
                env: self.spec.name.clone(),
                detail: format!("env {e} cannot be stepped: its episode ended and it was not reset"),
            });
        }
        let (spec, auto_reset, policy) = (&self.spec, self.auto_reset, self.non_finite);
        self.envs
            .par_iter_mut()
            .zip(self.slots.par_iter_mut())
            .zip(actions.par_chunks(per_env))
            .enumerate()
            .with_min_len(self.per_task)
            .try_for_each(|(e, ((env, slot), act))| {
                // Envs that never lose episodes do not touch the flag.
                slot.last.aborted = false;
                slot.last.ended = false;
                env.step(act, &mut slot.last)?;
                if !slot.last.aborted
                    && let Some(fault) = non_finite(spec, e, slot.episode_steps + 1, &slot.last)
                {
                    if policy == NonFinitePolicy::Stop {
                        return Err(fault);
                    }
                    log::warn!("{fault}; the episode is discarded");
                    slot.last.agents.iter_mut().for_each(|a| *a = AgentStep::default());
                    slot.last.aborted = true;
                }
                slot.aborted = slot.last.aborted;
                if !slot.aborted {
                    check_transition(spec, &slot.active, &slot.last)?;
                }
                slot.episode_steps += 1;
                for (k, a) in slot.last.agents.iter().enumerate() {
                    slot.active[k] = !slot.aborted && a.active && !a.done();
                    slot.starting[k] = !slot.aborted && a.joined;
                    if slot.starting[k] {
                        slot.life_counts[k] += 1;
                        set_life(spec, &mut slot.lives[k], k, a, slot.life_counts[k]);
                    }
                }
                if !spec.episode_over(&slot.last) {
                    slot.reset = None;
                    slot.ended_metrics = None;
                    Ok(())
                } else {
                    slot.ended_metrics = if slot.aborted { None } else { Some(env.episode_metrics()) };
                    if !auto_reset {
                        slot.reset = None;
                        slot.over = true;
                        return Ok(());
                    }
                    let mut start = slot.reset.take().unwrap_or_default();
                    checked_reset(spec, e, policy, env.as_mut(), None, &mut start)?;
                    finish_reset(spec, slot, start)
                }
            })
    }
}

/// Resets `env` into `out`; under [`NonFinitePolicy::Discard`] a start with a non-finite
/// observation is retried (continuing the env's RNG) twice before it is an error.
fn checked_reset(
    spec: &EnvSpec,
    index: usize,
    policy: NonFinitePolicy,
    env: &mut dyn MultiAgentEnv,
    mut seed: Option<u64>,
    out: &mut Transition,
) -> Result<()> {
    const TRIES: usize = 3;
    for attempt in 1..=TRIES {
        out.ended = false;
        env.reset(seed.take(), out)?;
        out.aborted = false;
        match non_finite(spec, index, 0, out) {
            None => return Ok(()),
            Some(fault) if policy == NonFinitePolicy::Stop || attempt == TRIES => return Err(fault),
            Some(fault) => log::warn!("{fault}; resetting again"),
        }
    }
    Ok(())
}

fn reset_slot(
    spec: &EnvSpec,
    index: usize,
    policy: NonFinitePolicy,
    env: &mut dyn MultiAgentEnv,
    slot: &mut EnvSlot,
    seed: Option<u64>,
) -> Result<()> {
    checked_reset(spec, index, policy, env, seed, &mut slot.last)?;
    slot.aborted = false;
    let start = std::mem::take(&mut slot.last);
    finish_reset(spec, slot, start)?;
    slot.last = slot.reset.take().unwrap_or_default();
    Ok(())
}

/// The name of the `count`-th life of the episode that starts in slot `k` with `a`.
fn set_life(spec: &EnvSpec, name: &mut String, k: usize, a: &AgentStep, count: usize) {
    name.clear();
    match &a.life {
        Some(life) => name.push_str(life),
        None if count <= 1 => name.push_str(&spec.agents[k]),
        None => {
            use std::fmt::Write;
            let _ = write!(name, "{}#{count}", spec.agents[k]);
        }
    }
}

fn finish_reset(spec: &EnvSpec, slot: &mut EnvSlot, start: Transition) -> Result<()> {
    check_reset(spec, &start)?;
    slot.active = start.agents.iter().map(|a| a.active).collect();
    slot.starting.clone_from(&slot.active);
    slot.lives.resize(spec.num_agents(), String::new());
    slot.life_counts.clear();
    slot.life_counts.extend(start.agents.iter().map(|a| usize::from(a.active)));
    for (k, a) in start.agents.iter().enumerate() {
        set_life(spec, &mut slot.lives[k], k, a, 1);
    }
    slot.episode_steps = 0;
    slot.over = false;
    slot.reset = Some(start);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spaces_nothing_can_be_learned_from_are_refused_naming_the_agent() {
        let spec = |obs: Space, act: Space| EnvSpec {
            name: "e".into(),
            agents: vec!["a".into(), "b".into()],
            observation_spaces: vec![Space::uniform_box(2, -1.0, 1.0), obs],
            action_spaces: vec![Space::Discrete { n: 2 }, act],
            groups: Vec::new(),
            idle_steps: false,
        };
        let good = Space::uniform_box(1, -1.0, 1.0);
        spec(good.clone(), good.clone()).validate().unwrap();
        // Observations may be unbounded; actions may not.
        spec(Space::uniform_box(1, f32::NEG_INFINITY, f32::INFINITY), good.clone()).validate().unwrap();
        for (obs, act, words) in [
            (Space::uniform_box(0, -1.0, 1.0), good.clone(), "agent b: its observation space has no numbers"),
            (good.clone(), Space::Discrete { n: 0 }, "agent b: its action space has no choices"),
            (good.clone(), Space::uniform_box(1, 1.0, -1.0), "lower bound 1 above its upper bound -1"),
            (Space::uniform_box(1, f32::NAN, 1.0), good.clone(), "its observation space has a NaN bound"),
            (good.clone(), Space::uniform_box(1, -1.0, f32::INFINITY), "action space has an infinite bound"),
            (Space::Box { low: vec![0.0], high: vec![] }, good.clone(), "has 1 lower but 0 upper bounds"),
        ] {
            let e = spec(obs, act).validate().unwrap_err().to_string();
            assert!(e.contains(words), "{e}");
        }
    }

    /// An env with idle steps: nobody at the reset, slot 0 joins at step 1 and terminates at
    /// step 2, nobody at step 3, slot 1 joins at step 4, the env ends the episode at step 5
    /// (truncating slot 1), or at step 3 with `end_early` (no agent active then).
    struct Idle {
        spec: EnvSpec,
        t: usize,
        leave_active: bool,
    }

    impl Idle {
        fn new() -> Self {
            Idle {
                spec: EnvSpec {
                    name: "idle".into(),
                    agents: vec!["v0".into(), "v1".into()],
                    observation_spaces: vec![Space::uniform_box(1, -10.0, 10.0); 2],
                    action_spaces: vec![Space::Discrete { n: 2 }; 2],
                    groups: Vec::new(),
                    idle_steps: true,
                },
                t: 0,
                leave_active: false,
            }
        }
    }

    impl MultiAgentEnv for Idle {
        fn spec(&self) -> &EnvSpec {
            &self.spec
        }
        fn reset(&mut self, _seed: Option<u64>, out: &mut Transition) -> Result<()> {
            self.t = 0;
            *out = Transition::with_agents(2);
            Ok(())
        }
        fn step(&mut self, _actions: &[f32], out: &mut Transition) -> Result<()> {
            self.t += 1;
            *out = Transition::with_agents(2);
            let live = |joined, terminated, truncated| AgentStep {
                active: true,
                obs: vec![1.0],
                joined,
                terminated,
                truncated,
                ..Default::default()
            };
            match self.t {
                1 => out.agents[0] = live(true, false, false),
                2 => out.agents[0] = live(false, true, false),
                4 => out.agents[1] = live(true, false, false),
                5 => {
                    out.agents[1] = live(false, false, !self.leave_active);
                    out.ended = true;
                }
                _ => {}
            }
            Ok(())
        }
    }

    /// An env "in another process" whose step waits (up to 10 s) until all `n` of its kind are
    /// in their steps at once: only envs stepped on threads of their own get past it.
    struct Rendezvous {
        spec: EnvSpec,
        meeting: std::sync::Arc<(std::sync::Mutex<usize>, std::sync::Condvar)>,
        n: usize,
        met: bool,
    }

    impl MultiAgentEnv for Rendezvous {
        fn spec(&self) -> &EnvSpec {
            &self.spec
        }
        fn reset(&mut self, _seed: Option<u64>, out: &mut Transition) -> Result<()> {
            *out = Transition::with_agents(1);
            out.agents[0] = AgentStep { active: true, obs: vec![0.0], ..Default::default() };
            Ok(())
        }
        fn step(&mut self, _actions: &[f32], out: &mut Transition) -> Result<()> {
            let (count, all_here) = &*self.meeting;
            let mut here = count.lock().unwrap();
            *here += 1;
            all_here.notify_all();
            let deadline = std::time::Instant::now() + std::time::Duration::from_secs(10);
            while *here < self.n && std::time::Instant::now() < deadline {
                here = all_here.wait_timeout(here, std::time::Duration::from_millis(50)).unwrap().0;
            }
            self.met = *here >= self.n;
            *out = Transition::with_agents(1);
            out.agents[0] =
                AgentStep { active: true, obs: vec![if self.met { 1.0 } else { 0.0 }], ..Default::default() };
            Ok(())
        }
        fn in_another_process(&self) -> bool {
            true
        }
    }

    /// Envs in other processes are each stepped on a thread of their own: four of them on a
    /// pool of four threads all wait in their steps at the same time (in batches of
    /// `ENVS_PER_TASK` on one thread, the first would wait for the others in vain).
    #[test]
    fn envs_in_other_processes_step_at_the_same_time() {
        let meeting = std::sync::Arc::new((std::sync::Mutex::new(0), std::sync::Condvar::new()));
        let envs = (0..4)
            .map(|_| {
                Box::new(Rendezvous {
                    spec: EnvSpec {
                        name: "rendezvous".into(),
                        agents: vec!["a".into()],
                        observation_spaces: vec![Space::uniform_box(1, -10.0, 10.0)],
                        action_spaces: vec![Space::Discrete { n: 2 }],
                        groups: Vec::new(),
                        idle_steps: false,
                    },
                    meeting: meeting.clone(),
                    n: 4,
                    met: false,
                }) as Box<dyn MultiAgentEnv>
            })
            .collect();
        let mut v = VecEnv::new(envs).unwrap();
        v.reset_all(&[1, 2, 3, 4]).unwrap();
        let pool = rayon::ThreadPoolBuilder::new().num_threads(4).build().unwrap();
        pool.install(|| v.step(&[0.0; 4])).unwrap();
        let met: Vec<f32> = v.slots().iter().map(|s| s.last.agents[0].obs[0]).collect();
        assert_eq!(met, vec![1.0; 4], "every env met the others inside its step");
    }

    #[test]
    fn idle_steps_belong_to_the_episode_until_the_env_ends_it() {
        let mut v = VecEnv::new(vec![Box::new(Idle::new()) as Box<dyn MultiAgentEnv>]).unwrap();
        v.reset_all(&[1]).unwrap();
        assert_eq!(v.slots()[0].active, vec![false, false], "a reset may start nobody");
        for t in 1..=4 {
            v.step(&[0.0, 0.0]).unwrap();
            let s = &v.slots()[0];
            assert!(s.reset.is_none() && s.ended_metrics.is_none(), "step {t} ended the episode");
            assert_eq!(s.active, vec![t == 1, t == 4], "step {t}");
        }
        v.step(&[0.0, 0.0]).unwrap();
        assert!(v.slots()[0].reset.is_some(), "`ended` ends the episode");
        // Without auto-reset an ended env may not be stepped again.
        let mut v = VecEnv::new(vec![Box::new(Idle::new()) as Box<dyn MultiAgentEnv>]).unwrap();
        v.set_auto_reset(false);
        v.reset_all(&[1]).unwrap();
        for _ in 0..5 {
            v.step(&[0.0, 0.0]).unwrap();
        }
        let err = v.step(&[0.0, 0.0]).unwrap_err().to_string();
        assert!(err.contains("its episode ended and it was not reset"), "{err}");
        // Ending with an agent still active breaks the rules.
        let mut env = Idle::new();
        env.leave_active = true;
        let mut v = VecEnv::new(vec![Box::new(env) as Box<dyn MultiAgentEnv>]).unwrap();
        v.reset_all(&[1]).unwrap();
        let err = (0..5).map(|_| v.step(&[0.0, 0.0])).find_map(|r| r.err()).unwrap().to_string();
        assert!(err.contains("ended with agent v1 still active"), "{err}");
        // Without idle steps a reset must start somebody.
        let mut env = Idle::new();
        env.spec.idle_steps = false;
        let err = VecEnv::new(vec![Box::new(env) as Box<dyn MultiAgentEnv>])
            .and_then(|mut v| v.reset_all(&[1]))
            .unwrap_err()
            .to_string();
        assert!(err.contains("no active agent"), "{err}");
    }

    /// Two agents; agent 1 terminates at step 2, agent 0 is truncated at step 4.
    struct Toy {
        spec: EnvSpec,
        t: usize,
        comeback: bool,
        rejoin: bool,
    }

    impl Toy {
        fn new(comeback: bool) -> Self {
            Toy {
                spec: EnvSpec {
                    name: "toy".into(),
                    agents: vec!["a".into(), "b".into()],
                    observation_spaces: vec![Space::uniform_box(1, -10.0, 10.0); 2],
                    action_spaces: vec![Space::Discrete { n: 2 }; 2],
                    groups: Vec::new(),
                    idle_steps: false,
                },
                t: 0,
                comeback,
                rejoin: false,
            }
        }
    }

    impl MultiAgentEnv for Toy {
        fn spec(&self) -> &EnvSpec {
            &self.spec
        }
        fn reset(&mut self, _seed: Option<u64>, out: &mut Transition) -> Result<()> {
            self.t = 0;
            *out = Transition::with_agents(2);
            for a in &mut out.agents {
                a.active = true;
                a.obs = vec![0.0];
            }
            Ok(())
        }
        fn step(&mut self, actions: &[f32], out: &mut Transition) -> Result<()> {
            self.t += 1;
            let t = self.t;
            *out = Transition::with_agents(2);
            out.agents[0] = AgentStep {
                active: true,
                obs: vec![t as f32],
                reward: actions[0],
                terminated: false,
                truncated: t == 4,
                ..Default::default()
            };
            if t <= 2 || self.comeback {
                out.agents[1] = AgentStep {
                    active: true,
                    obs: vec![-(t as f32)],
                    reward: actions[1],
                    terminated: t == 2,
                    truncated: false,
                    ..Default::default()
                };
            }
            if self.rejoin && t == 3 {
                // A new life in slot b, one step after the old one left.
                out.agents[1] = AgentStep { active: true, obs: vec![30.0], joined: true, ..Default::default() };
            }
            if self.rejoin && t == 4 {
                out.agents[1] = AgentStep { active: true, obs: vec![40.0], truncated: true, ..Default::default() };
            }
            Ok(())
        }
    }

    #[test]
    fn vec_env_tracks_leaving_agents_and_resets() {
        let mut v = VecEnv::new(vec![Box::new(Toy::new(false)), Box::new(Toy::new(false))]).unwrap();
        v.reset_all(&[1, 2]).unwrap();
        assert_eq!(v.slots()[0].active, vec![true, true]);
        for t in 1..=4 {
            v.step(&[1.0, 0.0, 0.0, 1.0]).unwrap();
            let s = &v.slots()[0];
            match t {
                1 => assert_eq!(s.active, vec![true, true]),
                2 | 3 => assert_eq!(s.active, vec![true, false]),
                _ => {
                    assert!(s.last.agents[0].truncated);
                    assert_eq!(s.last.agents[0].obs, vec![4.0]);
                    let start = s.reset.as_ref().unwrap();
                    assert_eq!(start.agents[0].obs, vec![0.0]);
                    assert_eq!(s.active, vec![true, true]);
                    assert_eq!(s.current().agents[1].obs, vec![0.0]);
                }
            }
        }
    }

    #[test]
    fn an_agent_that_comes_back_is_an_error() {
        let mut v = VecEnv::new(vec![Box::new(Toy::new(true))]).unwrap();
        v.reset_all(&[1]).unwrap();
        v.step(&[0.0, 0.0]).unwrap();
        v.step(&[0.0, 0.0]).unwrap();
        let err = v.step(&[0.0, 0.0]).unwrap_err().to_string();
        assert!(err.contains("agent b came back"), "{err}");
    }

    #[test]
    fn a_slot_hosts_a_new_life_that_joins_later() {
        let mut toy = Toy::new(false);
        toy.rejoin = true;
        let mut v = VecEnv::new(vec![Box::new(toy)]).unwrap();
        v.reset_all(&[1]).unwrap();
        assert_eq!(v.slots()[0].starting, vec![true, true]);
        assert_eq!(v.slots()[0].lives, vec!["a", "b"]);
        v.step(&[0.0, 0.0]).unwrap();
        assert_eq!(v.slots()[0].starting, vec![false, false]);
        v.step(&[0.0, 0.0]).unwrap();
        assert_eq!(v.slots()[0].active, vec![true, false], "b terminated at step 2");
        v.step(&[0.0, 0.0]).unwrap();
        let s = &v.slots()[0];
        assert_eq!(s.active, vec![true, true], "a new life joined slot b");
        assert_eq!(s.starting, vec![false, true]);
        assert_eq!(s.lives[1], "b#2", "an unnamed second life is numbered");
        assert_eq!(s.current().agents[1].obs, vec![30.0]);
        v.step(&[0.0, 0.0]).unwrap();
        let s = &v.slots()[0];
        assert!(s.reset.is_some(), "both truncated at step 4: the episode is over");
        assert_eq!(s.lives, vec!["a", "b"], "the new episode's lives carry the slot names");
    }

    #[test]
    fn joins_break_no_rule_silently() {
        let spec = Toy::new(false).spec;
        let obs = |v: f32| AgentStep { active: true, obs: vec![v], ..Default::default() };
        let mut out = Transition { agents: vec![obs(0.0), obs(0.0)], aborted: false, ended: false };
        out.agents[1].joined = true;
        let err = check_transition(&spec, &[true, true], &out).unwrap_err().to_string();
        assert!(err.contains("agent b joined a slot whose agent had not left"), "{err}");
        out.agents[1].truncated = true;
        let err = check_transition(&spec, &[true, false], &out).unwrap_err().to_string();
        assert!(err.contains("agent b joined already done"), "{err}");
        let err = check_reset(&spec, &out).unwrap_err().to_string();
        assert!(err.contains("marked joined by a reset"), "{err}");
        // A reset may leave slots empty for agents that join later.
        let start = Transition { agents: vec![obs(0.0), AgentStep::default()], aborted: false, ended: false };
        check_reset(&spec, &start).unwrap();
    }

    #[test]
    fn action_masks_are_checked_against_the_space() {
        let spec = Toy::new(false).spec;
        let mut out = Transition {
            agents: vec![AgentStep { active: true, obs: vec![0.0], ..Default::default() }; 2],
            aborted: false,
            ended: false,
        };
        out.agents[0].action_mask = vec![false, true];
        check_transition(&spec, &[true, true], &out).unwrap();
        out.agents[0].action_mask = vec![false, false];
        let err = check_transition(&spec, &[true, true], &out).unwrap_err().to_string();
        assert!(err.contains("agent a: its action mask allows no action"), "{err}");
        out.agents[0].action_mask = vec![true, true, true];
        let err = check_transition(&spec, &[true, true], &out).unwrap_err().to_string();
        assert!(err.contains("action mask of 3 flags, its space has 2"), "{err}");
    }

    #[test]
    fn an_agent_that_vanishes_without_a_flag_is_an_error() {
        let spec = Toy::new(false).spec;
        let mut out = Transition::with_agents(2);
        out.agents[0] = AgentStep { active: true, obs: vec![0.0], ..Default::default() };
        let err = check_transition(&spec, &[true, true], &out).unwrap_err().to_string();
        assert!(err.contains("agent b vanished"), "{err}");
        out.agents[0].obs = vec![0.0, 1.0];
        out.agents[1] = AgentStep { active: true, obs: vec![0.0], ..Default::default() };
        let err = check_transition(&spec, &[true, true], &out).unwrap_err().to_string();
        assert!(err.contains("agent a: observation of width 2"), "{err}");
    }

    #[test]
    fn spaces_check_membership() {
        assert!(Space::Discrete { n: 5 }.contains(&[4.0]));
        assert!(!Space::Discrete { n: 5 }.contains(&[5.0]));
        assert!(!Space::Discrete { n: 5 }.contains(&[1.5]));
        let b = Space::uniform_box(2, -1.0, 1.0);
        assert!(b.contains(&[0.5, -1.0]));
        assert!(!b.contains(&[1.5, 0.0]));
        assert_eq!(b.width(), 2);
    }
}
