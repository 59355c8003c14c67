//! `[env.sumo.vehicles]`: which vehicles learn, how they act, what they observe and what they are
//! rewarded for. The adapter's Python half is `python/macrpo_sumo_vehicles.py` (with its
//! shield, box check and observation terms beside it); its module doc says what each choice
//! does in SUMO.

use macrpo_env::FieldError;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Learning vehicles among SUMO's own traffic (none unless `max_agents > 0`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct Vehicles {
    /// Agent slots (`vehicle_0` ...): at most this many vehicles learn at once; a picked
    /// vehicle that departs while every slot is taken is driven by SUMO (metric `unslotted`).
    /// 0: no vehicle learns.
    pub max_agents: usize,
    /// Which vehicles may learn (any of the lists; all empty: every vehicle).
    pub select: VehicleSelect,
    /// Share of the selected vehicles that learn (the penetration rate), in (0, 1]; a vehicle
    /// is picked by a hash of the episode seed and its id, so the same seeds pick the same ones.
    pub share: f64,
    /// Who drives the learning vehicles: `agents`, or `sumo` (SUMO's driver model; the
    /// `sumo-driver` baseline, which `macrpo eval --baseline` sets).
    pub control: VehicleControl,
    /// `continuous` (one number in [-1, 1]: a share of `max_accel` or `max_decel`) or
    /// `discrete` (keep, accelerate, brake; with `lane_change` also left, right).
    pub action: VehicleAction,
    /// Seconds between a vehicle's actions (one env step); a multiple of
    /// `simulation.step_length`. With learning signals, `signals.decision_interval` must be a
    /// multiple of it.
    pub action_interval: f64,
    /// Largest acceleration a continuous action asks for, m/s^2.
    pub max_accel: f64,
    /// Largest deceleration a continuous action asks for, m/s^2 (a positive number).
    pub max_decel: f64,
    /// The discrete `accelerate` action, m/s^2.
    pub discrete_accel: f64,
    /// The discrete `brake` action, m/s^2 (a positive number).
    pub discrete_decel: f64,
    /// Discrete actions 3 and 4 ask SUMO to change one lane left or right.
    pub lane_change: bool,
    /// SUMO's checks on the speed an action asks for.
    pub safety: Safety,
    /// With `safety = "shield"`: seconds by which a vehicle must have left a conflict point
    /// before a foe it must yield to can reach it (the foe counted as accelerating), or it is
    /// stopped before the junction.
    pub shield_gap: f64,
    /// What each vehicle observes, concatenated in this order.
    pub observation: Vec<VehicleObservationTerm>,
    /// Metres ahead within which the junction, its conflict points and a signal are seen.
    pub observe_distance: f64,
    /// Nearest vehicles observed (padded with zeros and a presence flag of 0).
    pub neighbours: usize,
    /// Metres within which a vehicle counts as a neighbour.
    pub neighbour_radius: f64,
    /// Conflict points with foe vehicles observed (SUMO's junction foes; see the `conflicts`
    /// term for their order).
    pub conflicts: usize,
    /// Reward terms and their weights; each term is logged on its own in evaluation.
    #[schemars(schema_with = "vehicle_reward_schema")]
    pub reward: BTreeMap<VehicleRewardTerm, f64>,
}

impl Default for Vehicles {
    fn default() -> Self {
        use VehicleObservationTerm as O;
        Vehicles {
            max_agents: 0,
            select: VehicleSelect::default(),
            share: 1.0,
            control: VehicleControl::Agents,
            action: VehicleAction::Continuous,
            action_interval: 1.0,
            max_accel: 2.6,
            max_decel: 4.5,
            discrete_accel: 2.0,
            discrete_decel: 3.0,
            lane_change: false,
            safety: Safety::Sumo,
            shield_gap: 1.0,
            observation: vec![
                O::Speed,
                O::Acceleration,
                O::Lane,
                O::Route,
                O::Junction,
                O::Conflicts,
                O::Signal,
                O::Neighbours,
            ],
            observe_distance: 100.0,
            neighbours: 4,
            neighbour_radius: 50.0,
            conflicts: 2,
            reward: BTreeMap::from([
                (VehicleRewardTerm::TimeLoss, 1.0),
                (VehicleRewardTerm::Arrival, 1.0),
                (VehicleRewardTerm::Collision, 10.0),
                (VehicleRewardTerm::EmergencyBraking, 1.0),
            ]),
        }
    }
}

/// Which vehicles may learn: a vehicle matching any list (its type, its flow, its route).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct VehicleSelect {
    /// Vehicle type ids (`vType`).
    pub types: Vec<String>,
    /// Flow ids (a flow's vehicles are `<flow>.<n>`), of `demand.flows` or a route file.
    pub flows: Vec<String>,
    /// Route ids of a route file.
    pub routes: Vec<String>,
}

/// Who drives the learning vehicles.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum VehicleControl {
    /// The policy's actions.
    Agents,
    /// SUMO's own driver model (the actions are ignored): the baseline.
    Sumo,
}

/// A vehicle's action space.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum VehicleAction {
    /// One number in [-1, 1], clipped: the acceleration as a share of `max_accel` or `max_decel`.
    Continuous,
    /// 0 keep the speed, 1 accelerate, 2 brake (3 left, 4 right with `lane_change`).
    Discrete,
}

/// SUMO's checks on the speeds the policy asks for (its speed mode).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum Safety {
    /// Every check (speed mode 31): safe speed to the leader, acceleration bounds, right of way,
    /// red lights. SUMO lowers an unsafe speed, so a policy cannot cause collisions.
    Sumo,
    /// Safe speed to the vehicle ahead, acceleration bounds and red lights (speed mode 23), but
    /// not the right of way: the policy decides when to enter the junction and whom to yield
    /// to, and may collide there.
    Junction,
    /// No check at all (speed mode 32): the policy's speed is the vehicle's.
    Off,
    /// `junction` with the adapter's shield on the entry: the policy decides when to enter,
    /// but a speed that would commit the vehicle to entering while a foe it must yield to comes
    /// within `shield_gap` of it at their conflict point is lowered to one that stops at the
    /// line; once in, it clears the junction at no less than the accelerate action.
    Shield,
}

/// An observation term of a vehicle (normalised numbers).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum VehicleObservationTerm {
    /// Own speed / the allowed speed (1 number).
    Speed,
    /// Own acceleration / `max_accel`, in [-3, 3] (1).
    Acceleration,
    /// Lane index / (lanes - 1), inside a junction (0/1), lane changes needed for the route / 2
    /// (3).
    Lane,
    /// Share of the route driven, remaining route / 1000 m (2).
    Route,
    /// Distance to the next junction / `observe_distance`, inside a junction (0/1) (2).
    Junction,
    /// Per conflict point with a foe vehicle (`conflicts` of them: those this vehicle must yield
    /// to first, then by the foe's time to reach the point): present, own distance, the foe's
    /// distance (both / `observe_distance`), whether this vehicle must yield, the foe's speed /
    /// the allowed speed, own and the foe's time to the point / 10 s (1 when stopped) (7 each).
    Conflicts,
    /// The next signal within `observe_distance`: present, distance, red, yellow, green (5).
    Signal,
    /// Per neighbour (nearest first, `neighbours` of them): present, position ahead and to the
    /// left / `neighbour_radius`, relative velocity ahead and to the left / 15 m/s, cos and sin
    /// of the relative heading (7 each).
    Neighbours,
}

/// A reward term of a vehicle over one action interval; more is better.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum VehicleRewardTerm {
    /// Metres driven / (the allowed speed x the interval): about 1 at the speed limit.
    Progress,
    /// Minus the time lost in the interval (SUMO's time loss, s).
    TimeLoss,
    /// +1 when the vehicle arrives.
    Arrival,
    /// -1 when it collides (as collider or victim).
    Collision,
    /// -1 when it braked harder than its type's `decel` in the interval.
    EmergencyBraking,
    /// Minus the mean absolute jerk over the interval, m/s^3.
    Jerk,
    /// Minus the mean squared acceleration over the interval, m^2/s^4.
    Acceleration,
    /// Minus the seconds it was halting (below 0.1 m/s).
    Waiting,
    /// Minus the lane changes it needs to follow its route.
    LaneKeeping,
    /// -1 when the shield (`safety = "shield"`) changed its speed in the interval.
    Shield,
}

/// The schema of `vehicles.reward`, as for the signals' weights.
fn vehicle_reward_schema(generator: &mut schemars::SchemaGenerator) -> schemars::Schema {
    crate::config::weights_schema::<VehicleRewardTerm>(generator)
}

impl Vehicles {
    /// Whether vehicles learn.
    pub fn enabled(&self) -> bool {
        self.max_agents > 0
    }

    /// Range checks, whether vehicles learn or not (a wrong value is wrong either way); fields
    /// relative to `[env.sumo.vehicles]`.
    pub fn validate(&self) -> Result<(), FieldError> {
        if self.max_agents > 1024 {
            return Err(FieldError::new("max_agents", format!("{} slots is more than 1024", self.max_agents)));
        }
        if !(self.share > 0.0 && self.share <= 1.0) {
            return Err(FieldError::new("share", format!("must be in (0, 1], got {}", self.share)));
        }
        for (field, v) in [
            ("action_interval", self.action_interval),
            ("max_accel", self.max_accel),
            ("max_decel", self.max_decel),
            ("discrete_accel", self.discrete_accel),
            ("discrete_decel", self.discrete_decel),
            ("observe_distance", self.observe_distance),
            ("neighbour_radius", self.neighbour_radius),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(FieldError::new(field, format!("must be > 0, got {v}")));
            }
        }
        if !(self.shield_gap.is_finite() && self.shield_gap >= 0.0) {
            return Err(FieldError::new("shield_gap", format!("must be >= 0 s, got {}", self.shield_gap)));
        }
        if self.reward.contains_key(&VehicleRewardTerm::Shield) && self.safety != Safety::Shield {
            return Err(FieldError::new("reward.shield", "needs safety = \"shield\""));
        }
        for (field, n) in [("neighbours", self.neighbours), ("conflicts", self.conflicts)] {
            if n == 0 || n > 64 {
                return Err(FieldError::new(field, format!("must be 1 to 64, got {n}")));
            }
        }
        if self.lane_change && self.action != VehicleAction::Discrete {
            return Err(FieldError::new("lane_change", "needs action = \"discrete\""));
        }
        if self.observation.is_empty() {
            return Err(FieldError::new("observation", "is empty: a vehicle must observe something"));
        }
        let mut seen = std::collections::BTreeSet::new();
        for (k, t) in self.observation.iter().enumerate() {
            if !seen.insert(*t) {
                let name = serde_json::to_value(t).ok().and_then(|v| v.as_str().map(str::to_string));
                return Err(FieldError::new(
                    "observation",
                    format!("`{}` is listed twice (entries {k} and before)", name.unwrap_or_default()),
                ));
            }
        }
        if self.reward.is_empty() {
            return Err(FieldError::new("reward", "has no term: give at least one weight"));
        }
        for (term, w) in &self.reward {
            if !w.is_finite() {
                let name = serde_json::to_value(term).ok().and_then(|v| v.as_str().map(str::to_string));
                return Err(FieldError::new(
                    format!("reward.{}", name.unwrap_or_default()),
                    format!("weight {w} is not finite"),
                ));
            }
        }
        for (list, ids) in
            [("types", &self.select.types), ("flows", &self.select.flows), ("routes", &self.select.routes)]
        {
            if let Some(k) = ids.iter().position(String::is_empty) {
                return Err(FieldError::new(format!("select.{list}[{k}]"), "is empty"));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn on() -> Vehicles {
        Vehicles { max_agents: 4, ..Default::default() }
    }

    #[test]
    fn off_by_default_and_the_defaults_are_valid_when_on() {
        assert!(!Vehicles::default().enabled());
        assert_eq!(Vehicles::default().validate(), Ok(()));
        let wrong = Vehicles { share: 7.0, ..Default::default() }.validate().err().map(|e| e.field);
        assert_eq!(wrong.as_deref(), Some("share"), "checked while off too");
        assert_eq!(on().validate(), Ok(()));
    }

    #[test]
    fn each_range_error_names_its_field() {
        let field = |v: Vehicles| v.validate().err().map(|e| e.field).unwrap_or_default();
        assert_eq!(field(Vehicles { share: 0.0, ..on() }), "share");
        assert_eq!(field(Vehicles { max_decel: -1.0, ..on() }), "max_decel");
        assert_eq!(field(Vehicles { neighbours: 0, ..on() }), "neighbours");
        assert_eq!(field(Vehicles { lane_change: true, ..on() }), "lane_change");
        assert_eq!(field(Vehicles { shield_gap: -0.5, ..on() }), "shield_gap");
        let shield_term = BTreeMap::from([(VehicleRewardTerm::Shield, 1.0)]);
        assert_eq!(field(Vehicles { reward: shield_term.clone(), ..on() }), "reward.shield");
        assert_eq!(Vehicles { reward: shield_term, safety: Safety::Shield, ..on() }.validate(), Ok(()));
        assert_eq!(field(Vehicles { observation: vec![], ..on() }), "observation");
        assert_eq!(field(Vehicles { reward: BTreeMap::new(), ..on() }), "reward");
        let nan = Vehicles { reward: BTreeMap::from([(VehicleRewardTerm::Jerk, f64::NAN)]), ..on() };
        assert_eq!(field(nan), "reward.jerk");
        let select = VehicleSelect { flows: vec![String::new()], ..Default::default() };
        assert_eq!(field(Vehicles { select, ..on() }), "select.flows[0]");
    }
}
