//! The env: the two cars' simultaneous actions, the episode (reset, the physics ticks of a step,
//! the rewards and the terminations), the observations and the episode's metrics.

use super::geometry::{box_distance, dist, routes};
use super::{BOX, Car, LeftTurnActions, LeftTurnConfig, rectangles_collide, wrap};
use crate::Result;
use macrpo_env::{AgentStep, EnvSpec, MultiAgentEnv, Scene, Space, Transition};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Standard gravity (m/s^2), for g-forces.
const G: f64 = 9.81;
/// Observation width.
pub const OBSERVATION_WIDTH: usize = 29;
/// The steering target of a full steering action (rad; DeepDrive-Zero's pi/6).
pub const MAX_STEER_RAD: f64 = PI / 6.0;
/// The acceleration of a full throttle action, and the deceleration of a full brake (m/s^2).
pub const MAX_ACCEL: f64 = 3.625;
/// Action width: steer, accel, brake, each in [-1, 1].
pub const ACTION_WIDTH: usize = 3;

/// Number of comfortable discrete actions.
pub const COMFORTABLE_ACTIONS: usize = 16;

/// Steer (rad), accel (m/s^2) and brake targets of comfortable action `a` for a car whose last
/// targets were `prev` and whose speed went from `speed_before` to `speed` over the last action.
/// Action 0 idles (all zero); for 1..=15, `(a - 1) / 3` picks the steering (decay to 0.9 of the
/// last, 1 degree left, 1 degree right, large left, large right; large = pi / (30 max(v, 1)^2)
/// rad) and `(a - 1) % 3` the speed (maintain: the last accel, 1 % less when speeding up and 1 %
/// more when slowing; decrease: no accel, and brake 1 once the accel already was 0; increase:
/// 1 m/s^2, a comfortable 0.1 g).
pub fn comfortable_targets(a: usize, prev: [f64; 3], speed_before: f64, speed: f64) -> [f64; 3] {
    if a == 0 || a >= COMFORTABLE_ACTIONS {
        return [0.0; 3];
    }
    let one_degree = 1f64.to_radians();
    let large = PI / (30.0 * speed.max(1.0).powi(2));
    let steer = match (a - 1) / 3 {
        0 => 0.9 * prev[0],
        1 => one_degree,
        2 => -one_degree,
        3 => large,
        _ => -large,
    };
    let (accel, brake) = match (a - 1) % 3 {
        0 => {
            let accel = if speed_before < speed {
                prev[1] * 0.99
            } else if speed_before > speed {
                prev[1] * 1.01
            } else {
                prev[1]
            };
            (accel, 0.0)
        }
        1 => (0.0, if prev[1] == 0.0 { 1.0 } else { 0.0 }),
        _ => (1.0, 0.0),
    };
    [steer, accel, brake]
}

/// Why a car's episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Outcome {
    /// Within `goal_radius_m` of the route's end.
    Goal,
    /// Its rectangle touched the other car's.
    Collision,
    /// Turned more than `max_heading_change_deg`.
    Spun,
    /// Passed a waypoint too far from it.
    SkippedWaypoint,
    /// Fell behind its best progress by more than `max_backwards_m`.
    Backwards,
    /// Left its lane (a corner beyond `lane_tolerance_m`) while `end_on_lane_violation` is on.
    LaneViolation,
    /// The time limit (a truncation).
    Timeout,
}

impl Outcome {
    /// An end that is neither the goal nor the time limit (it pays `reward.fail`).
    pub fn is_failure(self) -> bool {
        !matches!(self, Outcome::Goal | Outcome::Timeout)
    }
}

/// The left-turn env.
#[derive(Debug, Clone)]
pub struct LeftTurn {
    config: LeftTurnConfig,
    pub(super) spec: EnvSpec,
    rng: ChaCha8Rng,
    /// The two cars: 0 turns left, 1 goes straight.
    pub cars: [Car; 2],
    /// Actions taken.
    pub steps: usize,
    pub(super) last_terms: [Vec<(String, f64)>; 2],
    /// Each reward term summed over the episode's steps and both cars, in the order of
    /// `last_terms` (the episode's `reward_<term>` metrics; together they make its score).
    pub term_totals: Vec<(String, f64)>,
    /// What the episode's metrics need: per car, whether it ever left its lane (a corner beyond
    /// `lane_tolerance_m`), whether it ever drove in reverse, when it first came within
    /// `ARRIVAL_M` of the intersection box and when it first entered it (s).
    pub left_lane: [bool; 2],
    /// See `left_lane`.
    pub reversed: [bool; 2],
    /// See `left_lane`.
    pub arrived_s: [Option<f64>; 2],
    /// See `left_lane`.
    pub entered_s: [Option<f64>; 2],
}

/// A car moving backwards faster than this is driving in reverse, for the `reversed` metric
/// (m/s). DeepDrive-Zero allows it (negative accel below zero speed), and so does this port.
pub const REVERSE_SPEED: f64 = 0.1;
/// A car counts as arriving at the intersection within this distance of its box (m).
pub const ARRIVAL_M: f64 = 10.0;
/// Cars arriving within this many seconds of one another arrive together (a contested
/// crossing, where the turning car should yield).
pub const TOGETHER_S: f64 = 2.0;

impl LeftTurn {
    /// Creates the env; it needs a `reset` before stepping.
    pub fn new(config: LeftTurnConfig) -> Result<Self> {
        config.validate()?;
        let action_space = match config.actions {
            LeftTurnActions::Continuous => Space::uniform_box(ACTION_WIDTH, -1.0, 1.0),
            LeftTurnActions::Comfortable => Space::Discrete { n: COMFORTABLE_ACTIONS },
        };
        let spec = EnvSpec {
            name: "left_turn".into(),
            agents: vec!["left_turner".into(), "straight".into()],
            observation_spaces: vec![Space::uniform_box(OBSERVATION_WIDTH, f32::NEG_INFINITY, f32::INFINITY); 2],
            action_spaces: vec![action_space; 2],
            groups: Vec::new(),
            idle_steps: false,
        };
        let [r0, r1] = routes(12.0, 40.0);
        Ok(LeftTurn {
            config,
            spec,
            rng: ChaCha8Rng::seed_from_u64(0),
            cars: [Car::at_start(r0), Car::at_start(r1)],
            steps: 0,
            last_terms: [Vec::new(), Vec::new()],
            term_totals: Vec::new(),
            left_lane: [false; 2],
            reversed: [false; 2],
            arrived_s: [None; 2],
            entered_s: [None; 2],
        })
    }

    /// The configuration.
    pub fn config(&self) -> &LeftTurnConfig {
        &self.config
    }

    /// Simulated seconds since the episode started.
    pub fn time_s(&self) -> f64 {
        self.steps as f64 * self.config.ticks_per_action as f64 * self.config.tick_s
    }

    /// Car `i`'s observation (29 numbers, [`OBSERVATION_WIDTH`]; vectors in the car's frame:
    /// x forward, y left).
    pub fn observe(&self, i: usize, out: &mut Vec<f32>) {
        out.clear();
        let me = &self.cars[i];
        let other = &self.cars[1 - i];
        let (c, s) = (me.heading.cos(), me.heading.sin());
        let local = |v: [f64; 2]| [v[0] * c + v[1] * s, -v[0] * s + v[1] * c];
        let pts = &me.route.points;
        let w1 = pts[me.next.min(pts.len() - 1)];
        let w2 = pts[(me.next + 1).min(pts.len() - 1)];
        let angle_to = |w: [f64; 2]| wrap((w[1] - me.pos[1]).atan2(w[0] - me.pos[0]) - me.heading);
        let d1 = dist(me.pos, w1);
        let mut o: Vec<f64> = vec![angle_to(w1), angle_to(w2), d1, d1 + dist(w1, w2)];
        if other.active {
            let rel = [other.velocity[0] - me.velocity[0], other.velocity[1] - me.velocity[1]];
            o.extend(local(rel));
            o.extend(local(other.velocity));
            o.extend(local(other.acceleration));
            for corner in other.corners() {
                o.push(angle_to(corner));
                o.push(dist(me.pos, corner));
            }
        } else {
            // The other car has left: nothing moving, its corners far away.
            o.extend([0.0; 6]);
            for _ in 0..4 {
                o.extend([0.0, 100.0]);
            }
        }
        o.extend(local(me.velocity));
        o.extend(local(me.acceleration));
        o.push(me.applied[0] / MAX_STEER_RAD);
        o.push(me.applied[1] / MAX_ACCEL);
        o.push(me.applied[2] / MAX_ACCEL);
        o.push(me.speed);
        o.extend(me.lane_distances());
        o.push(if i == 0 { 1.0 } else { 0.0 });
        out.extend(o.iter().map(|v| *v as f32));
    }

    /// Whether car 0 must yield now: it is inside the intersection box while car 1 has not
    /// reached it yet.
    pub fn car0_must_yield(&self) -> bool {
        let (c0, c1) = (&self.cars[0], &self.cars[1]);
        let inside = |p: [f64; 2]| (BOX[0]..=BOX[1]).contains(&p[0]) && (BOX[0]..=BOX[1]).contains(&p[1]);
        c0.active && c1.active && inside(c0.pos) && c1.pos[1] > BOX[1]
    }

    /// Targets of an action: steer (rad), accel (m/s^2), brake.
    pub fn targets(action: &[f32]) -> [f64; 3] {
        let a = |k: usize| (action[k] as f64).clamp(-1.0, 1.0);
        [a(0) * MAX_STEER_RAD, a(1) * MAX_ACCEL, MAX_ACCEL * (1.0 + a(2)) / 2.0]
    }
}

impl MultiAgentEnv for LeftTurn {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, seed: Option<u64>, out: &mut Transition) -> macrpo_env::Result<()> {
        if let Some(seed) = seed {
            self.rng = ChaCha8Rng::seed_from_u64(seed);
        }
        let c = &self.config;
        let y0 = self.rng.random_range(c.car0_start_y[0]..=c.car0_start_y[1]);
        let y1 = self.rng.random_range(c.car1_start_y[0]..=c.car1_start_y[1]);
        let [r0, r1] = routes(y0, y1);
        self.cars = [Car::at_start(r0), Car::at_start(r1)];
        self.steps = 0;
        self.last_terms = [Vec::new(), Vec::new()];
        self.term_totals.clear();
        self.left_lane = [false; 2];
        self.reversed = [false; 2];
        self.arrived_s = [None; 2];
        self.entered_s = [None; 2];
        out.agents.resize(2, AgentStep::default());
        for i in 0..2 {
            let mut obs = std::mem::take(&mut out.agents[i].obs);
            self.observe(i, &mut obs);
            out.agents[i] = AgentStep { active: true, obs, ..Default::default() };
        }
        Ok(())
    }

    fn step(&mut self, actions: &[f32], out: &mut Transition) -> macrpo_env::Result<()> {
        let width = self.spec.action_spaces[0].width();
        if actions.len() < 2 * width || actions.iter().any(|a| !a.is_finite()) {
            return Err(macrpo_env::EnvError::InvalidAction {
                env: self.spec.name.clone(),
                agent: self.spec.agents[0].clone(),
                detail: format!("expected {} finite numbers", 2 * width),
            });
        }
        // Continuous controls outside [-1, 1] are clipped (a Gaussian policy samples beyond its
        // box); a discrete action must be one of the 16.
        let discrete = self.config.actions == LeftTurnActions::Comfortable;
        for i in 0..2 {
            if discrete
                && self.cars[i].active
                && !self.spec.action_spaces[i].contains(&actions[i * width..(i + 1) * width])
            {
                return Err(macrpo_env::EnvError::InvalidAction {
                    env: self.spec.name.clone(),
                    agent: self.spec.agents[i].clone(),
                    detail: format!(
                        "{:?} is outside {:?}",
                        &actions[i * width..(i + 1) * width],
                        self.spec.action_spaces[i]
                    ),
                });
            }
        }
        let cfg = self.config.clone();
        let w = &cfg.reward;
        let was_active = [self.cars[0].active, self.cars[1].active];
        let before: [[f64; 2]; 2] = [self.cars[0].velocity, self.cars[1].velocity];
        let prev_acc = [self.cars[0].acceleration, self.cars[1].acceleration];
        let mut change_terms = [[0.0f64; 2]; 2];
        let mut ramps = [[[0.0f64; 3]; 2]; 2];
        for i in 0..2 {
            if !was_active[i] {
                continue;
            }
            let car = &mut self.cars[i];
            let new = match cfg.actions {
                LeftTurnActions::Continuous => Self::targets(&actions[i * width..(i + 1) * width]),
                LeftTurnActions::Comfortable => {
                    comfortable_targets(actions[i] as usize, car.target, car.speed_before, car.speed)
                }
            };
            car.speed_before = car.speed;
            // In units of the normalised action, as the authors' DeepDrive-Zero charges them
            // (`abs(prev_action[0] - action[0])`, commit 8ac2986 of deepdrive/deepdrive-zero).
            change_terms[i] =
                [(new[0] - car.target[0]).abs() / MAX_STEER_RAD, (new[1] - car.target[1]).abs() / MAX_ACCEL];
            ramps[i] = [car.target, new];
            car.target = new;
        }
        let n_ticks = cfg.ticks_per_action;
        let mut collided = false;
        for tick in 1..=n_ticks {
            let f = tick as f64 / n_ticks as f64;
            for i in 0..2 {
                if was_active[i] {
                    let [from, to] = ramps[i];
                    let ctl = |k: usize| from[k] + f * (to[k] - from[k]);
                    self.cars[i].tick(ctl(0), ctl(1), ctl(2), cfg.tick_s);
                }
            }
            if was_active[0] && was_active[1] && rectangles_collide(&self.cars[0].corners(), &self.cars[1].corners()) {
                collided = true;
                break;
            }
        }
        self.steps += 1;
        let action_s = n_ticks as f64 * cfg.tick_s;
        let yield_now = self.car0_must_yield();
        let timeout = self.time_s() >= cfg.timeout_s - 1e-9;
        let mut rewards = [0.0f64; 2];
        for i in 0..2 {
            if !was_active[i] {
                continue;
            }
            let car = &mut self.cars[i];
            car.acceleration =
                [(car.velocity[0] - before[i][0]) / action_s, (car.velocity[1] - before[i][1]) / action_s];
            let (s, _) = car.route.project(car.pos);
            let progress = s - car.progress;
            car.progress = s;
            car.best_progress = car.best_progress.max(s);
            // Waypoints passed: reached if close, else skipped.
            let mut skipped = false;
            while car.next < car.route.points.len() && s >= car.route.at[car.next] {
                if dist(car.pos, car.route.points[car.next]) > cfg.waypoint_tolerance_m
                    && car.next + 1 < car.route.points.len()
                {
                    skipped = true;
                }
                car.next += 1;
            }
            let g = (car.acceleration[0].powi(2) + car.acceleration[1].powi(2)).sqrt() / G;
            let jerk = ((car.acceleration[0] - prev_acc[i][0]).powi(2)
                + (car.acceleration[1] - prev_acc[i][1]).powi(2))
            .sqrt()
                / action_s;
            let lane = car.lane_distances();
            let outside: f64 = lane.iter().map(|d| (-d).max(0.0)).sum();
            let left_lane = lane.iter().any(|d| *d < -cfg.lane_tolerance_m);
            let now = self.steps as f64 * action_s;
            self.left_lane[i] |= left_lane;
            self.reversed[i] |= car.speed < -REVERSE_SPEED;
            let to_box = box_distance(car.pos);
            if to_box <= ARRIVAL_M && self.arrived_s[i].is_none() {
                self.arrived_s[i] = Some(now);
            }
            if to_box == 0.0 && self.entered_s[i].is_none() {
                self.entered_s[i] = Some(now);
            }
            let progress_term = w.progress * if i == 0 && yield_now { -progress.abs() } else { progress };
            let at_goal = dist(car.pos, *car.route.points.last().unwrap_or(&car.pos)) <= cfg.goal_radius_m;
            // A lane violation outranks the goal, as in DeepDrive-Zero's `get_done` (it checks
            // the lane before the win): a car that leaves its lane on the step it arrives has
            // not succeeded.
            let outcome = if collided {
                Some(Outcome::Collision)
            } else if cfg.end_on_lane_violation && left_lane {
                Some(Outcome::LaneViolation)
            } else if at_goal {
                Some(Outcome::Goal)
            } else if car.turned.abs() > cfg.max_heading_change_deg.to_radians() {
                Some(Outcome::Spun)
            } else if skipped {
                Some(Outcome::SkippedWaypoint)
            } else if car.best_progress - s > cfg.max_backwards_m {
                Some(Outcome::Backwards)
            } else if timeout {
                Some(Outcome::Timeout)
            } else {
                None
            };
            let terms = vec![
                ("progress".to_string(), progress_term),
                ("gforce".to_string(), if g > w.gforce_threshold { -w.gforce * g } else { 0.0 }),
                ("jerk".to_string(), -w.jerk * jerk),
                ("steer_change".to_string(), -w.steer_change * change_terms[i][0]),
                ("accel_change".to_string(), -w.accel_change * change_terms[i][1]),
                ("lane".to_string(), -w.lane * outside),
                ("goal".to_string(), if outcome == Some(Outcome::Goal) { w.goal } else { 0.0 }),
                ("collision".to_string(), if collided { -w.collision } else { 0.0 }),
                ("fail".to_string(), if outcome.is_some_and(Outcome::is_failure) { -w.fail } else { 0.0 }),
            ];
            if let Some(o) = outcome {
                car.outcome = Some(o);
                car.active = false;
            }
            rewards[i] = terms.iter().map(|(_, v)| v).sum();
            if self.term_totals.is_empty() {
                self.term_totals = terms.iter().map(|(name, _)| (format!("reward_{name}"), 0.0)).collect();
            }
            for ((_, total), (_, v)) in self.term_totals.iter_mut().zip(&terms) {
                *total += v;
            }
            self.last_terms[i] = terms;
        }
        out.agents.resize(2, AgentStep::default());
        for i in 0..2 {
            let mut obs = std::mem::take(&mut out.agents[i].obs);
            if was_active[i] {
                self.observe(i, &mut obs);
            } else {
                obs.clear();
            }
            let outcome = self.cars[i].outcome;
            out.agents[i] = AgentStep {
                active: was_active[i],
                obs,
                reward: rewards[i] as f32,
                terminated: was_active[i] && outcome.is_some_and(|o| o != Outcome::Timeout),
                truncated: was_active[i] && outcome == Some(Outcome::Timeout),
                ..Default::default()
            };
        }
        Ok(())
    }

    /// `success` (both cars reached their goals), `collision`, `lane_violation` (a car left its
    /// lane at some step: a corner beyond `lane_tolerance_m`), `reversed` (a car drove in
    /// reverse at some step, faster than [`REVERSE_SPEED`]), `contested` (the cars arrived at the intersection within
    /// [`TOGETHER_S`] of each other) and, for contested episodes only, `yielded` (the straight
    /// car entered the box first); and `reward_<term>` for each reward term (`progress`,
    /// `gforce`, `jerk`, `steer_change`, `accel_change`, `lane`, `goal`, `collision`, `fail`): its sum
    /// over the episode and both cars, so that they add up to the episode's score and show
    /// which weight a policy pays for.
    fn episode_metrics(&self) -> Vec<(String, f64)> {
        let flag = |b: bool| if b { 1.0 } else { 0.0 };
        let outcome = |i: usize| self.cars[i].outcome;
        let contested = matches!(self.arrived_s, [Some(a), Some(b)] if (a - b).abs() <= TOGETHER_S);
        let yielded = match self.entered_s {
            [_, None] => 0.0,
            [None, Some(_)] => 1.0,
            [Some(t0), Some(t1)] => flag(t1 < t0),
        };
        vec![
            ("success".into(), flag(outcome(0) == Some(Outcome::Goal) && outcome(1) == Some(Outcome::Goal))),
            ("collision".into(), flag(outcome(0) == Some(Outcome::Collision))),
            ("lane_violation".into(), flag(self.left_lane.iter().any(|b| *b))),
            ("reversed".into(), flag(self.reversed.iter().any(|b| *b))),
            ("contested".into(), flag(contested)),
            ("yielded".into(), if contested { yielded } else { f64::NAN }),
        ]
        .into_iter()
        .chain(self.term_totals.iter().cloned())
        .collect()
    }

    fn scene(&self) -> Option<Scene> {
        self.scene_description()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::left_turn::car::tests::straight_car;
    use crate::left_turn::{CAR_LENGTH, CAR_WIDTH, CENTRE_LINE, LANE_WIDTH};

    fn env() -> LeftTurn {
        let mut e = LeftTurn::new(LeftTurnConfig::default()).unwrap();
        let mut tr = Transition::default();
        e.reset(Some(3), &mut tr).unwrap();
        e
    }

    #[test]
    fn straight_line_with_the_control_ramp() {
        // One action of accel 1 (3.625 m/s^2) from rest: the applied accel ramps k/6 * 3.625
        // over the 6 ticks; by hand v_k = 0.999 (v_{k-1} + dt a_k), x_k = x_{k-1} + v_k dt.
        let mut e = env();
        e.cars[0] = straight_car(0.0);
        let mut tr = Transition::default();
        e.step(&[0.0, 1.0, -1.0, 0.0, 0.0, -1.0], &mut tr).unwrap();
        let dt = 1.0 / 60.0;
        let (mut v, mut x) = (0.0f64, 0.0f64);
        for k in 1..=6 {
            v = 0.999 * (v + dt * 3.625 * k as f64 / 6.0);
            x += v * dt;
        }
        let c = &e.cars[0];
        assert!((c.speed - v).abs() < 1e-12, "{} vs {v}", c.speed);
        assert!((c.pos[0] - x).abs() < 1e-12 && c.pos[1].abs() < 1e-12 && c.heading.abs() < 1e-12);
        assert_eq!(c.applied, [0.0, 3.625, 0.0]);
        // About dt * 3.625 * (1 + ... + 6) / 6 = 0.2115 m/s, less the friction.
        assert!((v - 0.2109).abs() < 1e-4, "{v}");
    }

    #[test]
    fn observation_layout_on_a_constructed_state() {
        let mut e = env();
        // Car 0 at (27, 20) heading north at 5 m/s; car 1 at (24.039, 40) heading south, still.
        let c0 = &mut e.cars[0];
        c0.route = routes(10.0, 40.0)[0].clone();
        c0.pos = [27.0, 20.0];
        c0.heading = PI / 2.0;
        c0.speed = 5.0;
        c0.velocity = [0.0, 5.0];
        c0.acceleration = [0.0, 1.0];
        c0.applied = [PI / 12.0, 3.625 / 2.0, 0.0];
        c0.next = 1;
        let c1 = &mut e.cars[1];
        c1.pos = [24.039, 40.0];
        c1.heading = -PI / 2.0;
        c1.velocity = [0.0, 0.0];
        c1.acceleration = [0.0, 0.0];
        let mut o = Vec::new();
        e.observe(0, &mut o);
        assert_eq!(o.len(), OBSERVATION_WIDTH);
        let o: Vec<f64> = o.iter().map(|v| *v as f64).collect();
        let close = |a: f64, b: f64| (a - b).abs() < 1e-4;
        let w1 = [27.087, 22.515];
        let w2 = [22.515, 27.087];
        let ang = |w: [f64; 2]| wrap((w[1] - 20.0).atan2(w[0] - 27.0) - PI / 2.0);
        assert!(close(o[0], ang(w1)) && close(o[1], ang(w2)));
        assert!(close(o[2], dist([27.0, 20.0], w1)) && close(o[3], o[2] + dist(w1, w2)));
        // Other car relative velocity in car 0's frame (x forward = north, y left = west): (-5, 0).
        assert!(close(o[4], -5.0) && close(o[5], 0.0));
        assert!(close(o[6], 0.0) && close(o[7], 0.0) && close(o[8], 0.0) && close(o[9], 0.0));
        for (k, corner) in e.cars[1].corners().iter().enumerate() {
            assert!(close(o[10 + 2 * k], ang(*corner)), "corner {k} angle");
            assert!(close(o[11 + 2 * k], dist([27.0, 20.0], *corner)), "corner {k} distance");
        }
        assert!(close(o[18], 5.0) && close(o[19], 0.0)); // own velocity, forward
        assert!(close(o[20], 1.0) && close(o[21], 0.0)); // own acceleration
        assert!(close(o[22], 0.5) && close(o[23], 0.5) && close(o[24], 0.0)); // applied, action units
        assert!(close(o[25], 5.0)); // speed
        // Lane (DeepDrive-Zero's, by corners): the northbound lane runs from the centre line
        // x = 25.563 (left) to x = 28.611 (right); the car's corners are at x = 27 -+ 1.150338.
        // Its front corners (y 22.588) are already in the box, where no lane holds; the rear
        // ones give the same distances, the car heading due north.
        assert!(close(o[26], 27.0 - CAR_WIDTH / 2.0 - 25.563), "{}", o[26]);
        assert!(close(o[27], 28.611 - 27.0 - CAR_WIDTH / 2.0), "{}", o[27]);
        assert_eq!(o[28], 1.0);
        let mut o1 = Vec::new();
        e.observe(1, &mut o1);
        assert_eq!(o1[28], 0.0);
    }

    fn step_all(e: &mut LeftTurn, a: [f32; 6]) -> Transition {
        let mut tr = Transition::default();
        e.step(&a, &mut tr).unwrap();
        tr
    }

    const IDLE: [f32; 6] = [0.0, 0.0, -1.0, 0.0, 0.0, -1.0];

    #[test]
    fn each_termination_cause() {
        // Collision: car 1 placed 1 cm from car 0's nose, driving into it.
        let mut e = env();
        let p0 = e.cars[0].pos;
        e.cars[1].place([24.039, p0[1] + CAR_LENGTH + 0.01], -PI / 2.0);
        e.cars[1].pos[0] = p0[0];
        e.cars[1].speed = 5.0;
        let tr = step_all(&mut e, IDLE);
        assert_eq!(e.cars[0].outcome, Some(Outcome::Collision));
        assert_eq!(e.cars[1].outcome, Some(Outcome::Collision));
        assert!(tr.agents.iter().all(|a| a.terminated && !a.truncated));
        // -4 for the collision, plus a few centimetres of progress and (car 1, placed across
        // the lanes) its lane term.
        assert!(tr.agents.iter().all(|a| a.reward < -3.9 && a.reward > -4.5), "{:?}", tr.agents);
        // Goal: car 1 half a metre before the end of its route; car 0 goes on.
        let mut e = env();
        e.cars[1].place([24.039, 4.139 + 0.5], -PI / 2.0);
        let tr = step_all(&mut e, IDLE);
        assert_eq!(e.cars[1].outcome, Some(Outcome::Goal));
        assert!(tr.agents[1].terminated && (tr.agents[1].reward - 1.0).abs() < 0.01, "{}", tr.agents[1].reward);
        assert!(!tr.agents[0].terminated && e.cars[0].active);
        // The next step: car 1 is gone (inactive, no data), car 0 still acts.
        let tr = step_all(&mut e, IDLE);
        assert!(!tr.agents[1].active && tr.agents[0].active);
        // Spin.
        let mut e = env();
        e.cars[0].turned = 401f64.to_radians();
        step_all(&mut e, IDLE);
        assert_eq!(e.cars[0].outcome, Some(Outcome::Spun));
        // Skipped waypoint: car 0 past its second waypoint's arc length, 5 m to its side.
        let mut e = env();
        e.cars[0].pos = [20.0, 24.0];
        step_all(&mut e, IDLE);
        assert_eq!(e.cars[0].outcome, Some(Outcome::SkippedWaypoint));
        // Backwards: its best progress 3 m ahead of where it is.
        let mut e = env();
        e.cars[0].best_progress = 3.0;
        step_all(&mut e, IDLE);
        assert_eq!(e.cars[0].outcome, Some(Outcome::Backwards));
        // Lane violation, only when configured.
        for end in [false, true] {
            let mut e = LeftTurn::new(LeftTurnConfig { end_on_lane_violation: end, ..Default::default() }).unwrap();
            e.reset(Some(3), &mut Transition::default()).unwrap();
            let p = e.cars[1].pos;
            e.cars[1].place([p[0] + 2.0, p[1]], -PI / 2.0);
            let tr = step_all(&mut e, IDLE);
            assert_eq!(e.cars[1].outcome == Some(Outcome::LaneViolation), end);
            assert!(tr.agents[1].reward < 0.0, "the lane term is paid either way");
        }
        // Timeout: a truncation of both cars.
        let mut e = env();
        e.steps = 599;
        let tr = step_all(&mut e, IDLE);
        assert!(tr.agents.iter().all(|a| a.truncated && !a.terminated));
    }

    #[test]
    fn lanes_are_deepdrive_zeros_corners_against_lane_lines_with_the_box_free_for_the_turn() {
        let mut e = env();
        let half_w = CAR_WIDTH / 2.0;
        // Car 1, due south, 0.2 m of a corner across the centre line: penalised, not a violation.
        let x = CENTRE_LINE + 0.2 - half_w;
        e.cars[1].place([x, 40.0], -PI / 2.0);
        let [l, r] = e.cars[1].lane_distances();
        assert!((l - -0.2).abs() < 1e-9 && (r - (x - half_w - BOX[0])).abs() < 1e-9, "{l} {r}");
        let tr = step_all(&mut e, IDLE);
        let lane = e.last_terms[1].iter().find(|(n, _)| n == "lane").unwrap().1;
        assert!(lane < -0.1 * 0.19 && lane > -0.1 * 0.21, "{lane}");
        assert!(!e.left_lane[1] && tr.agents[1].reward < 0.0);
        // 0.3 m across: beyond the 0.25 m tolerance, a violation (and, when configured, the end).
        for end in [false, true] {
            let mut e = LeftTurn::new(LeftTurnConfig { end_on_lane_violation: end, ..Default::default() }).unwrap();
            e.reset(Some(3), &mut Transition::default()).unwrap();
            e.cars[1].place([CENTRE_LINE + 0.3 - half_w, 40.0], -PI / 2.0);
            step_all(&mut e, IDLE);
            assert!(e.left_lane[1]);
            assert_eq!(e.cars[1].outcome == Some(Outcome::LaneViolation), end);
        }
        // Car 0 anywhere inside the box is free: half a lane width each side, whatever its pose.
        let mut e = env();
        e.cars[0].place([25.5, 25.5], 2.3);
        assert_eq!(e.cars[0].lane_distances(), [LANE_WIDTH / 2.0; 2]);
        // Leaving the box westwards, only its corners already out of the box count: nose out,
        // heading due west, 0.4 m north of the lane centre; its right (north) corners are then
        // 1.524 - 1.150 - 0.4 = -0.026 m across the road's edge.
        let y = 27.087 + 0.4;
        e.cars[0].place([BOX[0] + 1.0, y], PI);
        let [l, r] = e.cars[0].lane_distances();
        assert!((l - (y - half_w - CENTRE_LINE)).abs() < 1e-9 && (r - (BOX[1] - y - half_w)).abs() < 1e-9, "{l} {r}");
        // Entirely in the box (its nose 0.1 m short of the edge): free again.
        e.cars[0].place([BOX[0] + CAR_LENGTH / 2.0 + 0.1, y], PI);
        assert_eq!(e.cars[0].lane_distances(), [LANE_WIDTH / 2.0; 2]);
    }

    #[test]
    fn a_failed_end_pays_the_fail_weight_once_and_a_goal_or_timeout_does_not() {
        let mut config = LeftTurnConfig::default();
        config.reward.fail = 10.0;
        // Car 1 drives forward for 1 s, then in full reverse falls 2 m behind its best progress
        // (a failure); car 0 idles.
        let mut e = LeftTurn::new(config).unwrap();
        let mut tr = Transition::default();
        e.reset(Some(1), &mut tr).unwrap();
        let mut fails = Vec::new();
        for t in 0..100 {
            let accel = if t < 10 { 1.0 } else { -1.0 };
            e.step(&[0.0, 0.0, -1.0, 0.0, accel, -1.0], &mut tr).unwrap();
            let terms = e.scene().unwrap().reward_terms;
            fails.push(terms[1].iter().find(|(n, _)| n == "fail").unwrap().1);
            if !tr.agents[1].active || tr.agents[1].terminated {
                break;
            }
        }
        assert_eq!(e.cars[1].outcome, Some(Outcome::Backwards));
        assert_eq!(fails.iter().filter(|f| **f != 0.0).count(), 1, "{fails:?}");
        assert_eq!(*fails.last().unwrap(), -10.0);
        let fail_total = e.episode_metrics().into_iter().find(|(n, _)| n == "reward_fail").unwrap().1;
        assert_eq!(fail_total, -10.0);
        assert!(Outcome::Collision.is_failure() && Outcome::LaneViolation.is_failure());
        assert!(!Outcome::Goal.is_failure() && !Outcome::Timeout.is_failure());
    }

    #[test]
    fn driving_in_reverse_is_possible_and_reported() {
        // DeepDrive-Zero's negative accel drives a car at rest backwards; the 2 m backwards rule
        // ends it later. Car 1 full reverse accel, no brake, for 4 actions (the first ramps up
        // to it): about -1.3 m/s after 0.4 s.
        let mut e = env();
        let a = [0.0, 0.0, -1.0, 0.0, -1.0, -1.0];
        for _ in 0..4 {
            step_all(&mut e, a);
        }
        assert!(e.cars[1].speed < -1.0, "{}", e.cars[1].speed);
        assert!(e.reversed[1] && !e.reversed[0]);
        let metrics = e.episode_metrics();
        assert_eq!(metrics.iter().find(|(n, _)| n == "reversed").unwrap().1, 1.0);
    }

    #[test]
    fn car0_yields_while_in_the_box_and_car1_approaches() {
        let mut e = env();
        e.cars[0].place([26.0, 23.6], 2.0);
        e.cars[0].speed = 3.0;
        assert!(e.car0_must_yield());
        let tr = step_all(&mut e, IDLE);
        let scene = e.scene().unwrap();
        let progress = scene.reward_terms[0].iter().find(|(n, _)| n == "progress").unwrap().1;
        assert!(progress < 0.0, "moving on while car 1 approaches costs: {progress}");
        assert!(tr.agents[0].reward < 0.0);
    }

    #[test]
    fn continuous_controls_outside_the_box_are_clipped() {
        let mut e = env();
        let mut tr = Transition::default();
        e.step(&[5.0, 1.4, -3.0, -2.0, -7.0, 9.0], &mut tr).unwrap();
        assert_eq!(e.cars[0].applied, [PI / 6.0, 3.625, 0.0]);
        assert_eq!(e.cars[1].applied, [-PI / 6.0, -3.625, 3.625]);
        assert!(e.step(&[f32::NAN, 0.0, 0.0, 0.0, 0.0, 0.0], &mut tr).is_err());
    }

    #[test]
    fn comfortable_discrete_actions() {
        let deg = 1f64.to_radians();
        assert_eq!(comfortable_targets(0, [0.2, 1.0, 0.0], 3.0, 4.0), [0.0; 3]);
        // 1..3: decay the steering, with maintain / decrease / increase speed.
        assert_eq!(comfortable_targets(1, [0.2, 1.0, 0.0], 3.0, 4.0), [0.9 * 0.2, 0.99, 0.0]); // speeding up
        assert_eq!(comfortable_targets(1, [0.2, 1.0, 0.0], 4.0, 3.0), [0.9 * 0.2, 1.01, 0.0]); // slowing
        assert_eq!(comfortable_targets(2, [0.2, 1.0, 0.0], 3.0, 3.0), [0.9 * 0.2, 0.0, 0.0]);
        assert_eq!(comfortable_targets(2, [0.2, 0.0, 0.0], 3.0, 3.0), [0.9 * 0.2, 0.0, 1.0]); // then brake
        assert_eq!(comfortable_targets(3, [0.0; 3], 3.0, 3.0), [0.0, 1.0, 0.0]);
        assert_eq!(comfortable_targets(4, [0.0; 3], 3.0, 3.0)[0], deg);
        assert_eq!(comfortable_targets(8, [0.0; 3], 3.0, 3.0)[0], -deg);
        // Large turns: pi / (30 v^2), v at least 1.
        assert!((comfortable_targets(11, [0.0; 3], 2.0, 2.0)[0] - PI / 120.0).abs() < 1e-15);
        assert!((comfortable_targets(15, [0.0; 3], 0.5, 0.5)[0] + PI / 30.0).abs() < 1e-15);
        // The env takes them as a 16-way discrete space and rejects others.
        let mut e =
            LeftTurn::new(LeftTurnConfig { actions: LeftTurnActions::Comfortable, ..Default::default() }).unwrap();
        assert_eq!(e.spec().action_spaces[0], Space::Discrete { n: 16 });
        let mut tr = Transition::default();
        e.reset(Some(1), &mut tr).unwrap();
        e.step(&[3.0, 6.0], &mut tr).unwrap();
        assert_eq!(e.cars[0].applied, [0.0, 1.0, 0.0]);
        assert!(e.cars[0].speed > 0.0);
        assert!(e.step(&[16.0, 0.0], &mut tr).is_err());
    }

    #[test]
    fn episode_metrics_report_success_collision_and_yielding() {
        let metric = |e: &LeftTurn, name: &str| e.episode_metrics().iter().find(|(n, _)| n == name).unwrap().1;
        // Both at their goals.
        let mut e = env();
        e.cars[0].place([2.4, 27.087], PI);
        e.cars[1].place([24.039, 4.6], -PI / 2.0);
        step_all(&mut e, IDLE);
        assert_eq!(metric(&e, "success"), 1.0);
        assert_eq!(metric(&e, "collision"), 0.0);
        assert!(metric(&e, "yielded").is_nan(), "nobody arrived together");
        // A collision.
        let mut e = env();
        let p0 = e.cars[0].pos;
        e.cars[1].place([24.039, p0[1] + CAR_LENGTH + 0.01], -PI / 2.0);
        e.cars[1].pos[0] = p0[0];
        e.cars[1].speed = 5.0;
        step_all(&mut e, IDLE);
        assert_eq!((metric(&e, "success"), metric(&e, "collision")), (0.0, 1.0));
        // Arriving together: the straight car enters first (yielded), then the other way round.
        for (first, want) in [(1usize, 1.0), (0, 0.0)] {
            let mut e = env();
            e.arrived_s = [Some(1.0), Some(2.0)];
            e.entered_s = [None, None];
            e.entered_s[first] = Some(3.0);
            e.entered_s[1 - first] = Some(4.0);
            assert_eq!(metric(&e, "contested"), 1.0);
            assert_eq!(metric(&e, "yielded"), want);
        }
        let mut e = env();
        e.arrived_s = [Some(1.0), Some(9.0)];
        assert_eq!(metric(&e, "contested"), 0.0);
    }

    #[test]
    fn a_lane_violation_on_the_arrival_step_outranks_the_goal_when_episodes_end_on_it() {
        // Car 1 at its goal (24.039, 4.139) but 0.5 m west of its lane centre, turned 20
        // degrees: a corner is well beyond the 0.25 m tolerance. Car 0 at its start.
        for (end_on_lane, want) in [(false, Outcome::Goal), (true, Outcome::LaneViolation)] {
            let mut e = env();
            e.config.end_on_lane_violation = end_on_lane;
            e.config.reward.fail = 10.0;
            e.cars[1].place([23.539, 4.4], -PI / 2.0 - 0.35);
            assert!(e.cars[1].lane_distances().iter().any(|d| *d < -0.25), "{:?}", e.cars[1].lane_distances());
            step_all(&mut e, IDLE);
            assert_eq!(e.cars[1].outcome, Some(want));
            let terms = &e.last_terms[1];
            let term = |n: &str| terms.iter().find(|(k, _)| k == n).unwrap().1;
            let (goal, fail) = if end_on_lane { (0.0, -10.0) } else { (1.0, 0.0) };
            assert_eq!((term("goal"), term("fail")), (goal, fail));
        }
    }

    #[test]
    fn same_seed_same_episode_and_rewards_sum_their_terms() {
        let run = |seed| {
            let mut e = LeftTurn::new(LeftTurnConfig::default()).unwrap();
            let mut tr = Transition::default();
            e.reset(Some(seed), &mut tr).unwrap();
            let mut out = vec![tr.agents[0].obs.clone()];
            for t in 0..30 {
                let a = (t % 5) as f32 / 5.0;
                e.step(&[a, 0.8, -1.0, -a, 0.6, -1.0], &mut tr).unwrap();
                let scene = e.scene().unwrap();
                for k in 0..2 {
                    if tr.agents[k].active {
                        let sum: f64 = scene.reward_terms[k].iter().map(|(_, v)| v).sum();
                        assert!((sum - tr.agents[k].reward as f64).abs() < 1e-4);
                    }
                }
                out.push(tr.agents[0].obs.clone());
                if e.spec().episode_over(&tr) {
                    break;
                }
            }
            out
        };
        assert_eq!(run(5), run(5));
        assert_ne!(run(5), run(6));
    }

    /// The `reward_<term>` metrics add up to the episode's score (both cars' rewards summed),
    /// under the paper's comfort weights, where every term is non-zero.
    #[test]
    fn reward_term_metrics_add_up_to_the_score() {
        let mut config = LeftTurnConfig::default();
        let w = &mut config.reward;
        (w.gforce, w.jerk, w.steer_change, w.accel_change, w.lane) = (0.1, 3.3e-6, 3.0, 0.05, 0.3);
        let mut e = LeftTurn::new(config).unwrap();
        let mut tr = Transition::default();
        e.reset(Some(3), &mut tr).unwrap();
        let mut score = 0.0;
        for t in 0..600 {
            let a = ((t % 7) as f32 - 3.0) / 3.0;
            e.step(&[a, 0.9, -1.0, -a, 0.7, -1.0], &mut tr).unwrap();
            score += tr.agents.iter().filter(|s| s.active).map(|s| s.reward as f64).sum::<f64>();
            if e.spec().episode_over(&tr) {
                break;
            }
        }
        let metrics = e.episode_metrics();
        let terms: Vec<_> = metrics.iter().filter(|(n, _)| n.starts_with("reward_")).collect();
        assert_eq!(terms.len(), 9, "{metrics:?}");
        for name in ["reward_steer_change", "reward_accel_change", "reward_progress", "reward_lane"] {
            assert!(terms.iter().any(|(n, v)| n == name && *v != 0.0), "{name}: {terms:?}");
        }
        let total: f64 = terms.iter().map(|(_, v)| v).sum();
        assert!((total - score).abs() < 1e-3 * score.abs().max(1.0), "{total} vs {score}");
    }
}
