//! The paper's cooperative navigation (a variant of the multi-agent particle env's
//! `simple_spread`): the env of the MACRPO paper, section 5.1, with the constants (agent
//! radius, world, 25 steps) of the authors' code (kargarisaac/macrpo).
//!
//! N agents and N landmarks; agent i owns landmark i. Reward of agent i per step:
//! `-|p_i - l_i| - #{a : |p_a - p_i| < 2r}`, where the count includes agent i itself unless
//! `count_self_collision` is off. Episodes are truncated after `max_steps` steps.

mod planner;

pub use planner::{CONTACT_COST, MAX_PLANNER_DEPTH, avoiding_actions, planned_action};

use crate::Result;
use macrpo_env::{AgentStep, EnvSpec, FieldError, MultiAgentEnv, Space, Transition};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Configuration of the cooperative navigation env.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct NavigationConfig {
    /// Number of agents, and of landmarks (one each). At least 1.
    pub agents: usize,
    /// Steps per episode before truncation.
    pub max_steps: usize,
    /// Count the agent itself in its collision penalty (the paper's reward; adds -1 per
    /// agent-step). Switch off to count only other agents.
    pub count_self_collision: bool,
    /// Append a one-hot agent index to every observation (off in the paper: there the shared
    /// actor cannot tell which landmark is its own, since nothing in the 18 numbers says).
    pub observe_agent_id: bool,
    /// List the agent's own landmark first among the landmarks of its observation, then the
    /// others' in agent order (which matches the order of the other agents' positions). Off in
    /// the paper's 18 numbers, where landmark k is always listed k-th; on, one shared actor
    /// can tell which landmark is its own, and every agent's experience trains the same
    /// function (see `scenarios/navigation.toml`). Same width either way.
    pub own_landmark_first: bool,
    /// Fill the communication slots (2 numbers per other agent, always zero in the paper,
    /// whose agents are silent) with each other agent's velocity minus the agent's own, in the
    /// order of the other agents' positions. Off in the paper; the same width either way. The
    /// actor could difference positions over steps; this gives it what a controller needs to
    /// extrapolate the others' paths in one observation.
    pub observe_others_velocity: bool,
    /// Agent radius (world units). Two agents collide when closer than twice this.
    pub agent_radius: f32,
    /// Half-width of the square agents and landmarks start in (world units).
    pub spawn_half_width: f32,
    /// Force per unit action direction (world units / s^2 for unit mass).
    pub sensitivity: f32,
    /// Integration step (s).
    pub dt: f32,
    /// Fraction of velocity lost per step (0..1).
    pub damping: f32,
    /// Stiffness of the soft contact force between overlapping agents.
    pub contact_force: f32,
    /// Softness of the contact force (world units).
    pub contact_margin: f32,
    /// Who moves the agents: `agents` (the actions given; training and evaluation), `planner`
    /// (the env's own dynamics-aware planner, blind to the other agents) or `avoiding-planner`
    /// (the same, steering clear of where it predicts the others); with a planner the actions
    /// given are ignored. `macrpo eval --baseline planner` (or `avoiding-planner`) sets it.
    pub control: NavigationControl,
    /// Lookahead of the planner controls (steps, 1 to 7; each agent searches 5^depth action
    /// sequences a step).
    pub planner_depth: usize,
}

/// Who chooses the agents' actions in the navigation env.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum NavigationControl {
    /// The actions given to `step`.
    #[default]
    Agents,
    /// [`planned_action`] for every agent, at `planner_depth`; the actions given are checked
    /// and then ignored.
    Planner,
    /// [`avoiding_actions`], at `planner_depth`; the actions given are checked and ignored.
    AvoidingPlanner,
}

impl Default for NavigationConfig {
    fn default() -> Self {
        NavigationConfig {
            agents: 3,
            max_steps: 25,
            count_self_collision: true,
            observe_agent_id: false,
            own_landmark_first: false,
            observe_others_velocity: false,
            agent_radius: 0.07,
            spawn_half_width: 1.0,
            sensitivity: 5.0,
            dt: 0.1,
            damping: 0.25,
            contact_force: 100.0,
            contact_margin: 1e-3,
            control: NavigationControl::Agents,
            planner_depth: 5,
        }
    }
}

impl NavigationConfig {
    /// Checks ranges; the error names the field.
    pub fn validate(&self) -> std::result::Result<(), FieldError> {
        let bad = |f: &str, m: &str| Err(FieldError::new(f, m));
        if self.agents == 0 || self.agents > 64 {
            return bad("agents", "must be between 1 and 64");
        }
        if self.max_steps == 0 {
            return bad("max_steps", "must be at least 1");
        }
        if !positive(self.agent_radius) {
            return bad("agent_radius", "must be positive");
        }
        if !positive(self.spawn_half_width) {
            return bad("spawn_half_width", "must be positive");
        }
        if !positive(self.dt) {
            return bad("dt", "must be positive");
        }
        if !(0.0..1.0).contains(&self.damping) {
            return bad("damping", "must be in [0, 1)");
        }
        if !positive(self.contact_margin) {
            return bad("contact_margin", "must be positive");
        }
        if !non_negative(self.sensitivity) || !non_negative(self.contact_force) {
            return bad("sensitivity", "sensitivity and contact_force must be >= 0");
        }
        if !(1..=MAX_PLANNER_DEPTH).contains(&self.planner_depth) {
            return bad("planner_depth", "must be between 1 and 7");
        }
        Ok(())
    }
}

fn positive(v: f32) -> bool {
    v > 0.0 && v.is_finite()
}

fn non_negative(v: f32) -> bool {
    v >= 0.0 && v.is_finite()
}

/// Number of discrete actions: no-op, -x, +x, -y, +y.
pub const NAVIGATION_ACTIONS: usize = 5;

/// The world state, public so tests and recordings can construct and read it.
#[derive(Debug, Clone, PartialEq)]
pub struct NavigationState {
    /// Agent positions.
    pub pos: Vec<[f32; 2]>,
    /// Agent velocities.
    pub vel: Vec<[f32; 2]>,
    /// Landmark positions; landmark i belongs to agent i.
    pub landmarks: Vec<[f32; 2]>,
    /// Steps taken in this episode.
    pub t: usize,
}

/// The cooperative navigation env.
#[derive(Debug, Clone)]
pub struct Navigation {
    config: NavigationConfig,
    spec: EnvSpec,
    rng: ChaCha8Rng,
    state: NavigationState,
    totals: EpisodeTotals,
}

/// Sums over the current episode, for [`MultiAgentEnv::episode_metrics`].
#[derive(Debug, Clone, Copy, Default)]
struct EpisodeTotals {
    /// The landmark-distance reward term, summed over steps and agents.
    distance: f64,
    /// The collision reward term, summed over steps and agents (the self term included).
    collisions: f64,
    /// Agent-steps within collision distance of another agent, one per (agent, other) pair.
    contacts: u64,
    /// The part of `contacts` where both agents are parked: each within collision distance
    /// of its own landmark.
    contacts_parked: u64,
}

impl Navigation {
    /// Creates the env; it needs a `reset` before stepping.
    pub fn new(config: NavigationConfig) -> Result<Self> {
        config.validate()?;
        let n = config.agents;
        let obs_dim = observation_width(n) + if config.observe_agent_id { n } else { 0 };
        let spec = EnvSpec {
            name: "navigation".into(),
            agents: (0..n).map(|i| format!("agent_{i}")).collect(),
            observation_spaces: vec![Space::uniform_box(obs_dim, f32::NEG_INFINITY, f32::INFINITY); n],
            action_spaces: vec![Space::Discrete { n: NAVIGATION_ACTIONS }; n],
            groups: Vec::new(),
            idle_steps: false,
        };
        Ok(Navigation {
            state: NavigationState {
                pos: vec![[0.0; 2]; n],
                vel: vec![[0.0; 2]; n],
                landmarks: vec![[0.0; 2]; n],
                t: 0,
            },
            config,
            spec,
            rng: ChaCha8Rng::seed_from_u64(0),
            totals: EpisodeTotals::default(),
        })
    }

    /// The current world state.
    pub fn state(&self) -> &NavigationState {
        &self.state
    }

    /// Replaces the world state (tests, replays).
    pub fn set_state(&mut self, state: NavigationState) {
        self.state = state;
    }

    /// Agent `i`'s observation (width `4 + 2N + 4(N-1)`, plus N with `observe_agent_id`): own velocity, own position, each
    /// landmark minus own position (own landmark first with `own_landmark_first`), each other agent's position minus own, each other agent's
    /// communication channel (2 numbers, always zero: agents are silent; with
    /// `observe_others_velocity` that agent's velocity minus own).
    pub fn observe(&self, i: usize, out: &mut Vec<f32>) {
        let s = &self.state;
        let p = s.pos[i];
        out.clear();
        out.extend_from_slice(&s.vel[i]);
        out.extend_from_slice(&p);
        let own_first = self.config.own_landmark_first;
        let order = own_first.then_some(i).into_iter().chain((0..s.landmarks.len()).filter(|&k| !own_first || k != i));
        for k in order {
            let l = s.landmarks[k];
            out.extend_from_slice(&[l[0] - p[0], l[1] - p[1]]);
        }
        for (j, q) in s.pos.iter().enumerate() {
            if j != i {
                out.extend_from_slice(&[q[0] - p[0], q[1] - p[1]]);
            }
        }
        if self.config.observe_others_velocity {
            let v = s.vel[i];
            for (j, w) in s.vel.iter().enumerate() {
                if j != i {
                    out.extend_from_slice(&[w[0] - v[0], w[1] - v[1]]);
                }
            }
        } else {
            out.extend(std::iter::repeat_n(0.0, 2 * (s.pos.len() - 1)));
        }
        if self.config.observe_agent_id {
            out.extend((0..s.pos.len()).map(|j| if j == i { 1.0 } else { 0.0 }));
        }
    }

    /// Agent `i`'s reward in the current state: minus its distance to its landmark, minus the
    /// number of agents within collision distance (itself included when configured).
    pub fn reward(&self, i: usize) -> f32 {
        let s = &self.state;
        self.reward_of(dist(s.pos[i], s.landmarks[i]), self.contacts(i))
    }

    /// The reward of an agent at `distance` from its landmark with `contacts` others within
    /// collision distance.
    fn reward_of(&self, distance: f32, contacts: usize) -> f32 {
        -distance - (contacts + usize::from(self.config.count_self_collision)) as f32
    }

    /// How many other agents are within collision distance of agent `i`.
    pub fn contacts(&self, i: usize) -> usize {
        let s = &self.state;
        let collide = 2.0 * self.config.agent_radius;
        s.pos.iter().enumerate().filter(|(j, q)| *j != i && dist(**q, s.pos[i]) < collide).count()
    }

    /// How many of agent `i`'s [`contacts`](Self::contacts) are with an agent while both are
    /// parked: each within collision distance of its own landmark (two agents whose landmarks
    /// lie closer than that cannot both sit on theirs untouched).
    pub fn parked_contacts(&self, i: usize) -> usize {
        let s = &self.state;
        let collide = 2.0 * self.config.agent_radius;
        let parked = |k: usize| dist(s.pos[k], s.landmarks[k]) < collide;
        if !parked(i) {
            return 0;
        }
        (0..s.pos.len()).filter(|&j| j != i && dist(s.pos[j], s.pos[i]) < collide && parked(j)).count()
    }

    /// Advances the physics one step with the agents' discrete actions.
    pub fn advance(&mut self, actions: &[usize]) {
        let c = &self.config;
        let n = self.state.pos.len();
        let mut force = vec![[0.0f32; 2]; n];
        for (f, a) in force.iter_mut().zip(actions) {
            *f = action_force(*a, c);
        }
        // Soft contact between every pair of agents (landmarks do not collide).
        let s = &mut self.state;
        let min_dist = 2.0 * c.agent_radius;
        for a in 0..n {
            for b in a + 1..n {
                let d = [s.pos[a][0] - s.pos[b][0], s.pos[a][1] - s.pos[b][1]];
                let dist = (d[0] * d[0] + d[1] * d[1]).sqrt();
                if dist <= 0.0 {
                    continue;
                }
                let k = c.contact_margin;
                let penetration = softplus(-(dist - min_dist) / k) * k;
                let scale = c.contact_force * penetration / dist;
                for (axis, delta) in d.iter().enumerate() {
                    force[a][axis] += scale * delta;
                    force[b][axis] -= scale * delta;
                }
            }
        }
        for ((vel, pos), f) in s.vel.iter_mut().zip(s.pos.iter_mut()).zip(&force) {
            integrate(vel, pos, *f, c);
        }
        s.t += 1;
    }
}

/// The force of discrete action `a` (no-op, -x, +x, -y, +y).
fn action_force(a: usize, c: &NavigationConfig) -> [f32; 2] {
    match a {
        1 => [-c.sensitivity, 0.0],
        2 => [c.sensitivity, 0.0],
        3 => [0.0, -c.sensitivity],
        4 => [0.0, c.sensitivity],
        _ => [0.0, 0.0],
    }
}

/// One step of damped unit-mass motion under force `f`.
fn integrate(vel: &mut [f32; 2], pos: &mut [f32; 2], f: [f32; 2], c: &NavigationConfig) {
    for axis in 0..2 {
        vel[axis] = vel[axis] * (1.0 - c.damping) + f[axis] * c.dt;
        pos[axis] += vel[axis] * c.dt;
    }
}

/// Observation width for `n` agents.
pub fn observation_width(n: usize) -> usize {
    4 + 2 * n + 4 * (n - 1)
}

fn dist(a: [f32; 2], b: [f32; 2]) -> f32 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// `log(1 + e^x)` without overflow.
fn softplus(x: f32) -> f32 {
    if x > 20.0 { x } else { x.exp().ln_1p() }
}

/// Agent colours of recordings (landmark i has agent i's colour, fainter).
const PALETTE: [[f64; 3]; 6] = [
    [0.90, 0.30, 0.25],
    [0.25, 0.55, 0.90],
    [0.30, 0.75, 0.35],
    [0.95, 0.70, 0.20],
    [0.60, 0.40, 0.85],
    [0.4, 0.8, 0.8],
];

impl Navigation {
    /// Agent `i`'s reward split into its two terms: minus the distance to its landmark, minus
    /// the collisions ([`Navigation::reward`] is their sum).
    pub fn reward_terms(&self, i: usize) -> [(&'static str, f32); 2] {
        let s = &self.state;
        let distance = -dist(s.pos[i], s.landmarks[i]);
        [("landmark_distance", distance), ("collisions", self.reward(i) - distance)]
    }
}

impl MultiAgentEnv for Navigation {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn scene(&self) -> Option<macrpo_env::Scene> {
        use macrpo_env::{Scene, SceneObject, Shape};
        let s = &self.state;
        let c = &self.config;
        let colour = |i: usize, alpha: f64| {
            let [r, g, b] = PALETTE[i % PALETTE.len()];
            [r, g, b, alpha]
        };
        let mut objects = Vec::with_capacity(2 * s.pos.len() + 1);
        for (i, p) in s.pos.iter().enumerate() {
            objects.push(SceneObject {
                id: format!("agent_{i}"),
                shape: Shape::Sphere { radius: c.agent_radius as f64 },
                position: [p[0] as f64, p[1] as f64, 0.0],
                yaw: 0.0,
                color: colour(i, 1.0),
                label: Some(format!("{i}")),
            });
        }
        for (i, l) in s.landmarks.iter().enumerate() {
            objects.push(SceneObject {
                id: format!("landmark_{i}"),
                shape: Shape::Sphere { radius: 0.05 },
                position: [l[0] as f64, l[1] as f64, 0.0],
                yaw: 0.0,
                color: colour(i, 0.45),
                label: None,
            });
        }
        let w = c.spawn_half_width as f64;
        objects.push(SceneObject {
            id: "spawn_area".into(),
            shape: Shape::Line {
                points: vec![[-w, -w, 0.0], [w, -w, 0.0], [w, w, 0.0], [-w, w, 0.0]],
                thickness: 0.01,
                closed: true,
            },
            position: [0.0; 3],
            yaw: 0.0,
            color: [0.6, 0.6, 0.6, 1.0],
            label: None,
        });
        let reward_terms = (0..s.pos.len())
            .map(|i| self.reward_terms(i).iter().map(|(n, v)| (n.to_string(), *v as f64)).collect())
            .collect();
        Some(Scene { time_s: s.t as f64 * c.dt as f64, objects, reward_terms })
    }

    fn reset(&mut self, seed: Option<u64>, out: &mut Transition) -> macrpo_env::Result<()> {
        if let Some(seed) = seed {
            self.rng = ChaCha8Rng::seed_from_u64(seed);
        }
        let w = self.config.spawn_half_width;
        let n = self.config.agents;
        let draw = |rng: &mut ChaCha8Rng| [rng.random_range(-w..w), rng.random_range(-w..w)];
        self.state.pos = (0..n).map(|_| draw(&mut self.rng)).collect();
        self.state.landmarks = (0..n).map(|_| draw(&mut self.rng)).collect();
        self.state.vel = vec![[0.0; 2]; n];
        self.state.t = 0;
        self.totals = EpisodeTotals::default();
        out.agents.resize(n, AgentStep::default());
        for (i, a) in out.agents.iter_mut().enumerate() {
            a.active = true;
            a.reward = 0.0;
            a.terminated = false;
            a.truncated = false;
            self.observe(i, &mut a.obs);
        }
        Ok(())
    }

    fn step(&mut self, actions: &[f32], out: &mut Transition) -> macrpo_env::Result<()> {
        let n = self.config.agents;
        let mut discrete = [0usize; 64];
        for (i, a) in actions.iter().take(n).enumerate() {
            if !(Space::Discrete { n: NAVIGATION_ACTIONS }).contains(&[*a]) {
                return Err(macrpo_env::EnvError::InvalidAction {
                    env: self.spec.name.clone(),
                    agent: self.spec.agents[i].clone(),
                    detail: format!("{a} is not one of 0..{NAVIGATION_ACTIONS}"),
                });
            }
            discrete[i] = *a as usize;
        }
        match self.config.control {
            NavigationControl::Agents => {}
            NavigationControl::Planner => {
                for (i, a) in discrete.iter_mut().take(n).enumerate() {
                    *a = planned_action(&self.state, i, self.config.planner_depth, &self.config);
                }
            }
            NavigationControl::AvoidingPlanner => {
                discrete[..n].copy_from_slice(&avoiding_actions(&self.state, self.config.planner_depth, &self.config));
            }
        }
        self.advance(&discrete[..n]);
        let truncated = self.state.t >= self.config.max_steps;
        out.agents.resize(n, AgentStep::default());
        for i in 0..n {
            let (distance, contacts) = (dist(self.state.pos[i], self.state.landmarks[i]), self.contacts(i));
            let reward = self.reward_of(distance, contacts);
            self.totals.distance -= distance as f64;
            self.totals.collisions -= (contacts + usize::from(self.config.count_self_collision)) as f64;
            self.totals.contacts += contacts as u64;
            if contacts > 0 {
                self.totals.contacts_parked += self.parked_contacts(i) as u64;
            }
            let a = &mut out.agents[i];
            a.active = true;
            a.reward = reward;
            a.terminated = false;
            a.truncated = truncated;
            // Split borrow: observe writes into the slot's buffer.
            let mut obs = std::mem::take(&mut a.obs);
            self.observe(i, &mut obs);
            out.agents[i].obs = obs;
        }
        Ok(())
    }

    /// `reward_landmark_distance` and `reward_collisions`: the two reward terms summed over the
    /// episode and its agents (they add up to the episode's score); `contacts`: agent-steps
    /// within collision distance of another agent, one per (agent, other) pair, so a step two
    /// agents touch counts 2 (the collision term is minus this, minus one per agent-step when
    /// `count_self_collision` is on); `contacts_parked`: the part of `contacts` where both
    /// agents were parked, each within collision distance of its own landmark (the rest happen
    /// on the way); `final_distance`: the agents' mean distance to their landmarks after the
    /// last step.
    fn episode_metrics(&self) -> Vec<(String, f64)> {
        let s = &self.state;
        let n = s.pos.len().max(1) as f64;
        let final_distance = s.pos.iter().zip(&s.landmarks).map(|(p, l)| dist(*p, *l) as f64).sum::<f64>() / n;
        vec![
            ("reward_landmark_distance".into(), self.totals.distance),
            ("reward_collisions".into(), self.totals.collisions),
            ("contacts".into(), self.totals.contacts as f64),
            ("contacts_parked".into(), self.totals.contacts_parked as f64),
            ("final_distance".into(), final_distance),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env_with(state: NavigationState, count_self: bool) -> Navigation {
        let mut e =
            Navigation::new(NavigationConfig { count_self_collision: count_self, ..Default::default() }).unwrap();
        e.set_state(state);
        e
    }

    fn hand_state() -> NavigationState {
        NavigationState {
            pos: vec![[0.0, 0.0], [0.1, 0.0], [0.5, 0.5]],
            vel: vec![[0.2, -0.1], [0.0, 0.0], [0.0, 0.0]],
            landmarks: vec![[0.3, 0.4], [1.0, 0.0], [0.5, 0.5]],
            t: 0,
        }
    }

    #[test]
    fn observation_layout() {
        let e = env_with(hand_state(), true);
        let mut o = Vec::new();
        e.observe(1, &mut o);
        let want = [
            0.0, 0.0, // own velocity
            0.1, 0.0, // own position
            0.2, 0.4, 0.9, 0.0, 0.4, 0.5, // landmarks minus own position
            -0.1, 0.0, 0.4, 0.5, // other agents (0, 2) minus own position
            0.0, 0.0, 0.0, 0.0, // silent communication
        ];
        assert_eq!(o.len(), 18);
        for (a, b) in o.iter().zip(want) {
            assert!((a - b).abs() < 1e-6, "{o:?}");
        }
        e.observe(0, &mut o);
        assert_eq!(&o[..4], &[0.2, -0.1, 0.0, 0.0]);
    }

    #[test]
    fn others_velocity_fills_the_silent_channels_in_the_other_agents_order() {
        let mut e = Navigation::new(NavigationConfig { observe_others_velocity: true, ..Default::default() }).unwrap();
        let mut state = hand_state();
        state.vel[2] = [-0.3, 0.5];
        e.set_state(state.clone());
        let mut o = Vec::new();
        // Agent 1 (at rest): agent 0's velocity (0.2, -0.1), then agent 2's (-0.3, 0.5).
        e.observe(1, &mut o);
        assert_eq!(o.len(), 18);
        let want = [0.2, -0.1, -0.3, 0.5];
        for (a, b) in o[14..].iter().zip(want) {
            assert!((a - b).abs() < 1e-6, "{o:?}");
        }
        // Agent 0 moves at (0.2, -0.1): the others relative to it.
        e.observe(0, &mut o);
        let want = [-0.2, 0.1, -0.5, 0.6];
        for (a, b) in o[14..].iter().zip(want) {
            assert!((a - b).abs() < 1e-6, "{o:?}");
        }
        // Everything before the channels is the paper's observation.
        let mut paper = Vec::new();
        let mut plain = Navigation::new(NavigationConfig::default()).unwrap();
        plain.set_state(state);
        plain.observe(0, &mut paper);
        assert_eq!(o[..14], paper[..14]);
        assert!(paper[14..].iter().all(|v| *v == 0.0));
    }

    #[test]
    fn own_landmark_first_lists_the_agents_landmark_then_the_others_in_agent_order() {
        let mut e = Navigation::new(NavigationConfig { own_landmark_first: true, ..Default::default() }).unwrap();
        e.set_state(hand_state());
        let mut o = Vec::new();
        e.observe(1, &mut o);
        assert_eq!(o.len(), 18);
        // Landmark 1 first, then 0 and 2, as the other agents 0 and 2 follow.
        let want = [0.9, 0.0, 0.2, 0.4, 0.4, 0.5];
        for (a, b) in o[4..10].iter().zip(want) {
            assert!((a - b).abs() < 1e-6, "{o:?}");
        }
        // Agent 0 owns the first landmark already: the same as the paper's order.
        let mut paper = Vec::new();
        env_with(hand_state(), true).observe(0, &mut paper);
        e.observe(0, &mut o);
        assert_eq!(o, paper);
        // Agent 2: landmark 2, then 0, 1.
        e.observe(2, &mut o);
        let want = [0.0, 0.0, -0.2, -0.1, 0.5, -0.5];
        for (a, b) in o[4..10].iter().zip(want) {
            assert!((a - b).abs() < 1e-6, "{o:?}");
        }
    }

    #[test]
    fn rewards_and_collision_counts() {
        // Agents 0 and 1 are 0.1 apart (< 0.14): both collide; agent 2 is alone and on its landmark.
        let e = env_with(hand_state(), true);
        assert!((e.reward(0) - (-0.5 - 2.0)).abs() < 1e-6); // |(0.3,0.4)| = 0.5, self + agent 1
        assert!((e.reward(1) - (-0.9 - 2.0)).abs() < 1e-6);
        assert!((e.reward(2) - (-1.0)).abs() < 1e-6); // only itself
        let e = env_with(hand_state(), false);
        assert!((e.reward(0) - (-0.5 - 1.0)).abs() < 1e-6);
        assert!((e.reward(2) - 0.0).abs() < 1e-6);
    }

    #[test]
    fn physics_of_one_step() {
        // Agent 2 alone, at rest, pushes +x: v = 5 * 0.1 = 0.5, x += 0.05.
        let mut e = env_with(hand_state(), true);
        e.advance(&[0, 0, 2]);
        let s = e.state();
        assert!((s.vel[2][0] - 0.5).abs() < 1e-6);
        assert!((s.pos[2][0] - 0.55).abs() < 1e-6);
        // Agent 0 no-op: velocity damped by 0.25 (contact with agent 1 is negligible at 0.1 > 0.14? no:
        // 0.1 < 0.14, so they push apart along x).
        let penetration = softplus(-(0.1 - 0.14) / 1e-3) * 1e-3; // ~0.04
        let f = 100.0 * penetration; // along -x for agent 0
        assert!((s.vel[0][0] - (0.2 * 0.75 - f * 0.1)).abs() < 1e-4, "{:?}", s.vel[0]);
        assert!((s.vel[0][1] - (-0.1 * 0.75)).abs() < 1e-6);
        assert!((s.vel[1][0] - f * 0.1).abs() < 1e-4);
    }

    #[test]
    fn episode_truncates_after_max_steps_and_same_seed_same_episode() {
        let mut e = Navigation::new(NavigationConfig::default()).unwrap();
        let mut out = Transition::default();
        e.reset(Some(7), &mut out).unwrap();
        let first = out.clone();
        for t in 1..=25 {
            e.step(&[1.0, 2.0, 3.0], &mut out).unwrap();
            assert_eq!(out.agents[0].truncated, t == 25);
            assert!(!out.agents[0].terminated);
        }
        let mut again = Transition::default();
        e.reset(Some(7), &mut again).unwrap();
        assert_eq!(first, again);
        let err = e.step(&[7.0, 0.0, 0.0], &mut out).unwrap_err().to_string();
        assert!(err.contains("agent_0"), "{err}");
    }

    /// Agent `i` pushes along the axis with the larger gap to where its own landmark is,
    /// allowing for its current velocity, and idles when close.
    fn greedy_action(s: &NavigationState, i: usize) -> f32 {
        let dx = s.landmarks[i][0] - s.pos[i][0] - 0.3 * s.vel[i][0];
        let dy = s.landmarks[i][1] - s.pos[i][1] - 0.3 * s.vel[i][1];
        if dx.abs().max(dy.abs()) < 0.03 {
            0.0
        } else if dx.abs() > dy.abs() {
            if dx < 0.0 { 1.0 } else { 2.0 }
        } else if dy < 0.0 {
            3.0
        } else {
            4.0
        }
    }

    /// Greedy play ([`greedy_action`]) reaches the paper's scale (random: about -150).
    #[test]
    fn greedy_play_reaches_the_papers_scale_and_random_does_not() {
        let mut e = Navigation::new(NavigationConfig::default()).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let mut out = Transition::default();
        let (mut greedy, mut random) = (0.0, 0.0);
        for ep in 0..200u64 {
            for (policy, total) in [(0, &mut greedy), (1, &mut random)] {
                e.reset(Some(ep), &mut out).unwrap();
                for _ in 0..25 {
                    let s = e.state().clone();
                    let actions: Vec<f32> = (0..3)
                        .map(|i| {
                            if policy == 1 {
                                return rng.random_range(0..5) as f32;
                            }
                            greedy_action(&s, i)
                        })
                        .collect();
                    e.step(&actions, &mut out).unwrap();
                    *total += out.agents.iter().map(|a| a.reward as f64).sum::<f64>() / 200.0;
                }
            }
        }
        eprintln!("greedy {greedy} random {random}");
        assert!(greedy > -110.0, "greedy {greedy}");
        assert!(random < -140.0 && random > -175.0, "random {random}");
    }

    /// The env's own planner (`control = "planner"`, depth 3: each agent looks 3 steps ahead
    /// over its own force, damping and dt, blind to the others) scores about -95.6 over many
    /// episodes: the paper's -95.8 for MACRPO is the level of such a controller, and the greedy
    /// one is about 2 below it. Measured: these 100 episodes (seeds 0-99) -94.8,
    /// greedy -97.0; seeds 0-299 -95.6 at depths 3, 5 and 6 alike. Which 100 episodes are
    /// played moves the mean by about 1 (`macrpo eval RUN --baseline planner` scores it on a
    /// run's own evaluation episodes). The planner's actions replace the ones given, which
    /// must still be valid.
    #[test]
    fn the_planner_control_reaches_the_papers_score() {
        let c = NavigationConfig::default();
        let mut planner =
            Navigation::new(NavigationConfig { control: NavigationControl::Planner, planner_depth: 3, ..c.clone() })
                .unwrap();
        let mut greedy_env = Navigation::new(c).unwrap();
        let mut out = Transition::default();
        let episodes = 100;
        let (mut planned, mut greedy) = (0.0, 0.0);
        for ep in 0..episodes as u64 {
            for (e, total) in [(&mut planner, &mut planned), (&mut greedy_env, &mut greedy)] {
                e.reset(Some(ep), &mut out).unwrap();
                let plans = e.config.control == NavigationControl::Planner;
                for _ in 0..25 {
                    let s = e.state().clone();
                    // The planner env ignores these: the greedy ones, or no-ops.
                    let actions: Vec<f32> = (0..3).map(|i| if plans { 0.0 } else { greedy_action(&s, i) }).collect();
                    e.step(&actions, &mut out).unwrap();
                    *total += out.agents.iter().map(|a| a.reward as f64).sum::<f64>() / episodes as f64;
                }
            }
        }
        eprintln!("planner {planned:.2} greedy {greedy:.2}");
        assert!(planned > -97.0 && planned < -93.5, "planner {planned}");
        assert!(planned > greedy + 1.0, "planner {planned}, greedy {greedy}");
        assert!(planner.step(&[5.0, 0.0, 0.0], &mut out).is_err(), "an invalid action is still an error");
    }

    /// A 4-step episode of the default env, reset and then set to `state`.
    fn four_step_episode_from(state: NavigationState) -> (Navigation, Transition) {
        let mut e = Navigation::new(NavigationConfig { max_steps: 4, ..Default::default() }).unwrap();
        let mut out = Transition::default();
        e.reset(Some(3), &mut out).unwrap();
        e.set_state(state);
        (e, out)
    }

    /// The episode metrics on a hand-made episode: agents 0 and 1 start 0.1 apart (within
    /// 2 x 0.07) at rest and push toward each other (force 5 each), which the contact force
    /// balances at a penetration of 0.05 (100 x 0.05 = 5): they stay in contact, 2 contacts a
    /// step, 8 in 4 steps. Agent 2 sits on its landmark. The sums are checked against the
    /// per-step rewards the env returned.
    #[test]
    fn episode_metrics_add_up_to_the_score() {
        let (mut e, mut out) = four_step_episode_from(NavigationState {
            pos: vec![[0.0, 0.0], [0.1, 0.0], [0.5, 0.5]],
            vel: vec![[0.0, 0.0]; 3],
            landmarks: vec![[0.3, 0.4], [1.0, 0.0], [0.5, 0.5]],
            t: 0,
        });
        let mut score = 0.0f64;
        let mut contacts = 0u64;
        for _ in 0..4 {
            e.step(&[2.0, 1.0, 0.0], &mut out).unwrap();
            score += out.agents.iter().map(|a| a.reward as f64).sum::<f64>();
            contacts += (0..3).map(|i| e.contacts(i) as u64).sum::<u64>();
        }
        let m: std::collections::HashMap<String, f64> = e.episode_metrics().into_iter().collect();
        assert!((m["reward_landmark_distance"] + m["reward_collisions"] - score).abs() < 1e-4, "{m:?} score {score}");
        assert_eq!(m["contacts"], contacts as f64);
        assert_eq!(contacts, 8, "agents 0 and 1 in contact after every step");
        // 12 agent-steps of the self term, and one more per contact.
        assert_eq!(m["reward_collisions"], -(12.0 + contacts as f64));
        assert_eq!(m["contacts_parked"], 0.0, "agents 0 and 1 are far from their landmarks");
        let s = e.state();
        let mean = (0..3).map(|i| dist(s.pos[i], s.landmarks[i]) as f64).sum::<f64>() / 3.0;
        assert!((m["final_distance"] - mean).abs() < 1e-9);
        e.reset(None, &mut out).unwrap();
        let m: std::collections::HashMap<String, f64> = e.episode_metrics().into_iter().collect();
        assert_eq!((m["reward_collisions"], m["contacts"]), (0.0, 0.0), "a reset starts the sums again");
    }

    /// Agents 0 and 1 on their own landmarks 0.1 apart, pressing toward each other: they stay
    /// within collision distance of each other and of their landmarks (the contact force holds
    /// them about 0.09 apart), so every contact is a parked one. Agent 2 heads for its landmark
    /// through agent 1: that contact is not parked.
    #[test]
    fn parked_contacts_are_counted_apart() {
        let (mut e, mut out) = four_step_episode_from(NavigationState {
            pos: vec![[0.0, 0.0], [0.1, 0.0], [0.1, 0.5]],
            vel: vec![[0.0, 0.0], [0.0, 0.0], [0.0, -1.5]],
            landmarks: vec![[0.0, 0.0], [0.1, 0.0], [0.1, -1.0]],
            t: 0,
        });
        e.step(&[2.0, 1.0, 3.0], &mut out).unwrap();
        assert_eq!((e.contacts(0), e.parked_contacts(0), e.parked_contacts(1)), (1, 1, 1));
        // Agent 2 comes down onto agent 1 (-y, from 0.5 at speed 1.5), the others keep pressing.
        let (mut contacts, mut parked, mut passing) = (0, 0, 0);
        for _ in 0..3 {
            e.step(&[2.0, 1.0, 3.0], &mut out).unwrap();
            contacts += (0..3).map(|i| e.contacts(i)).sum::<usize>();
            parked += (0..3).map(|i| e.parked_contacts(i)).sum::<usize>();
            passing += e.contacts(2);
            assert_eq!(e.parked_contacts(2), 0, "agent 2 is far from its landmark");
            assert!(
                e.parked_contacts(1) <= e.contacts(1) && e.parked_contacts(1) <= 1,
                "only agent 0 is parked beside 1"
            );
        }
        assert!(passing > 0, "agent 2 touches on its way");
        assert_eq!(contacts, parked + 2 * passing, "every contact is parked or agent 2's");
        let m: std::collections::HashMap<String, f64> = e.episode_metrics().into_iter().collect();
        assert_eq!(m["contacts"], (2 + contacts) as f64);
        assert_eq!(m["contacts_parked"], (2 + parked) as f64);
    }
}
