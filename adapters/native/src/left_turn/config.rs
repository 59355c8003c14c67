//! The left turn's configuration: the reward weights, how the cars are driven, the episode's
//! limits and start ranges, with their defaults and range checks.

use super::LANE_WIDTH;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// Weights of the reward terms (the scenario's curriculum stages change them).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct LeftTurnRewards {
    /// Per metre of progress along the route.
    pub progress: f64,
    /// Once, on reaching the end of the route.
    pub goal: f64,
    /// Once, on a collision (subtracted).
    pub collision: f64,
    /// Once, when a car's episode ends without reaching its goal for any reason but the time
    /// limit: a collision (on top of `collision`), spinning, a skipped waypoint, falling
    /// back, or a lane violation while `end_on_lane_violation` is on (subtracted). 0 in
    /// DeepDrive-Zero and the paper, where those ends cost nothing but the reward not earned,
    /// so a policy that finds driving costly can end its episode for free.
    pub fail: f64,
    /// Per g of acceleration above `gforce_threshold` (subtracted, per step).
    pub gforce: f64,
    /// g-forces at or below this are free (g).
    pub gforce_threshold: f64,
    /// Per m/s^3 of jerk (subtracted, per step).
    pub jerk: f64,
    /// Per unit of change of the steering action between actions, in the action's own units
    /// (-1 to 1 spans the full steering range, +-pi/6 rad), as the authors' DeepDrive-Zero
    /// charges it (subtracted, per step).
    pub steer_change: f64,
    /// Per unit of change of the throttle action between actions, in the action's own units
    /// (1 is 3.625 m/s^2) (subtracted, per step).
    pub accel_change: f64,
    /// Per metre a corner of the car is across a line of its lane, the deepest corner on each
    /// side summed (subtracted, per step; DeepDrive-Zero's lane penalty, no margin).
    pub lane: f64,
}

impl Default for LeftTurnRewards {
    /// The weights of the original code's env (DeepDrive-Zero's `intersection_2_agents` as
    /// the MACRPO authors' code, kargarisaac/macrpo, sets it up).
    fn default() -> Self {
        LeftTurnRewards {
            progress: 0.5,
            goal: 1.0,
            collision: 4.0,
            fail: 0.0,
            gforce: 6e-6,
            gforce_threshold: 0.05,
            jerk: 3.3e-6,
            steer_change: 0.0,
            accel_change: 0.0,
            lane: 0.1,
        }
    }
}

/// How the cars are driven.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum LeftTurnActions {
    /// Steer, accel, brake, each in [-1, 1] (the paper's setting).
    #[default]
    Continuous,
    /// DeepDrive-Zero's 16 "comfortable" discrete actions (for discrete-action baselines):
    /// idle, or one of 5 steering choices (decay, 1 degree left / right, a comfortable large
    /// turn left / right) times 3 speed choices (maintain, decrease, increase); see
    /// [`comfortable_targets`](super::comfortable_targets).
    Comfortable,
}

/// Configuration of the unprotected left turn.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct LeftTurnConfig {
    /// Physics tick (s).
    pub tick_s: f64,
    /// Ticks per action (the controls ramp over them).
    pub ticks_per_action: usize,
    /// Episode time limit (s); reaching it truncates both cars.
    pub timeout_s: f64,
    /// Reward weights.
    pub reward: LeftTurnRewards,
    /// End a car's episode when it leaves its lane (the paper's last curriculum stage): a
    /// corner more than `lane_tolerance_m` across a line of its lane.
    pub end_on_lane_violation: bool,
    /// How far a corner may be across a lane line before it counts as leaving the lane, for
    /// `end_on_lane_violation` and the `lane_violation` metric (m; DeepDrive-Zero's 0.25). The
    /// lane penalty is paid from the line on.
    pub lane_tolerance_m: f64,
    /// End an episode when a car's heading has turned more than this from its start (degrees).
    pub max_heading_change_deg: f64,
    /// End an episode when a car falls this far behind its best progress (m).
    pub max_backwards_m: f64,
    /// A waypoint passed farther than this from it counts as skipped, ending the episode (m).
    pub waypoint_tolerance_m: f64,
    /// A car within this distance of its route's end has reached its goal (m).
    pub goal_radius_m: f64,
    /// Car 0's start y is drawn uniformly from this range (m).
    pub car0_start_y: [f64; 2],
    /// Car 1's start y is drawn uniformly from this range (m).
    pub car1_start_y: [f64; 2],
    /// Continuous controls or the 16 comfortable discrete actions.
    pub actions: LeftTurnActions,
}

impl Default for LeftTurnConfig {
    fn default() -> Self {
        LeftTurnConfig {
            tick_s: 1.0 / 60.0,
            ticks_per_action: 6,
            timeout_s: 60.0,
            reward: LeftTurnRewards::default(),
            end_on_lane_violation: false,
            lane_tolerance_m: 0.25,
            max_heading_change_deg: 400.0,
            max_backwards_m: 2.0,
            waypoint_tolerance_m: LANE_WIDTH,
            goal_radius_m: 1.0,
            car0_start_y: [6.0, 18.0],
            car1_start_y: [33.0, 47.0],
            actions: LeftTurnActions::Continuous,
        }
    }
}

impl LeftTurnConfig {
    /// Checks ranges; the error names the field.
    pub fn validate(&self) -> std::result::Result<(), macrpo_env::FieldError> {
        let bad = |f: &str, m: &str| Err(macrpo_env::FieldError::new(f, m));
        if !(self.tick_s > 0.0 && self.tick_s < 1.0) {
            return bad("tick_s", "must be in (0, 1) seconds");
        }
        if self.ticks_per_action == 0 {
            return bad("ticks_per_action", "must be at least 1");
        }
        if !(self.timeout_s > 0.0 && self.timeout_s.is_finite()) {
            return bad("timeout_s", "must be a positive number of seconds");
        }
        for (name, v) in [
            ("max_heading_change_deg", self.max_heading_change_deg),
            ("max_backwards_m", self.max_backwards_m),
            ("waypoint_tolerance_m", self.waypoint_tolerance_m),
            ("goal_radius_m", self.goal_radius_m),
        ] {
            if !(v > 0.0 && v.is_finite()) {
                return bad(name, "must be positive");
            }
        }
        if !(self.lane_tolerance_m >= 0.0 && self.lane_tolerance_m.is_finite()) {
            return bad("lane_tolerance_m", "must be a distance >= 0 (m)");
        }
        for (name, r) in [("car0_start_y", self.car0_start_y), ("car1_start_y", self.car1_start_y)] {
            if !(r[0] <= r[1] && r[0].is_finite() && r[1].is_finite()) {
                return bad(name, "must be [low, high] with low <= high");
            }
        }
        let w = &self.reward;
        for (name, v) in [
            ("reward.progress", w.progress),
            ("reward.goal", w.goal),
            ("reward.collision", w.collision),
            ("reward.fail", w.fail),
            ("reward.gforce", w.gforce),
            ("reward.gforce_threshold", w.gforce_threshold),
            ("reward.jerk", w.jerk),
            ("reward.steer_change", w.steer_change),
            ("reward.accel_change", w.accel_change),
            ("reward.lane", w.lane),
        ] {
            if !(v >= 0.0 && v.is_finite()) {
                return bad(name, "must be a number >= 0");
            }
        }
        Ok(())
    }
}
