//! `[env.sumo.demand]` and `[env.sumo.parameters]`: the traffic (route files, flows, random
//! trips) and the numbers drawn anew for every episode that its rates may name.

use crate::config::{non_negative, positive};
use macrpo_env::FieldError;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::PathBuf;

/// A number, or the name of a [`Parameter`] drawn per episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(untagged)]
pub enum Number {
    /// This value.
    Value(f64),
    /// The value of `[env.sumo.parameters.<name>]` in this episode.
    Parameter(String),
}

impl Default for Number {
    fn default() -> Self {
        Number::Value(1.0)
    }
}

/// The traffic: route files, flows declared here, or random trips; any mix.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct Demand {
    /// SUMO route files (`.rou.xml`, sorted by departure time), relative to the scenario file.
    pub route_files: Vec<PathBuf>,
    /// Flows, written to a route file when the env starts (sorted by `begin`).
    pub flows: Vec<Flow>,
    /// Random trips from SUMO's `randomTrips.py`, new ones every episode (seeded by it).
    pub random_trips: Option<RandomTrips>,
    /// Multiplies all demand (SUMO's `--scale`): a number > 0 or a parameter's name.
    pub scale: Number,
}

impl Default for Demand {
    fn default() -> Self {
        Demand { route_files: Vec::new(), flows: Vec::new(), random_trips: None, scale: Number::Value(1.0) }
    }
}

/// A flow of vehicles, SUMO's `<flow>` with `vehsPerHour`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct Flow {
    /// Its id (vehicles are `<id>.<n>`); unique.
    pub id: String,
    /// Edge it starts on (with `to`; or give `route`).
    pub from: String,
    /// Edge it ends on.
    pub to: String,
    /// Edges it must pass between `from` and `to`.
    pub via: Vec<String>,
    /// The whole route as edge ids, instead of `from`/`to`.
    pub route: Vec<String>,
    /// Vehicles per hour (a number > 0 or a parameter's name).
    pub vehicles_per_hour: Number,
    /// A vehicle type defined in a route file (empty: SUMO's default car).
    pub vehicle_type: String,
    /// First departure, seconds of simulated time from the start (warm-up included).
    pub begin: f64,
    /// Last departure, seconds (0: until the episode ends).
    pub end: f64,
    /// SUMO's `departLane` (`best`, `random`, `free`, or a lane index).
    pub depart_lane: String,
    /// SUMO's `departSpeed` (`max`, `desired`, `random`, or m/s).
    pub depart_speed: String,
}

impl Default for Flow {
    fn default() -> Self {
        Flow {
            id: String::new(),
            from: String::new(),
            to: String::new(),
            via: Vec::new(),
            route: Vec::new(),
            vehicles_per_hour: Number::Value(0.0),
            vehicle_type: String::new(),
            begin: 0.0,
            end: 0.0,
            depart_lane: "best".into(),
            depart_speed: "max".into(),
        }
    }
}

/// SUMO's `randomTrips.py`, run for every episode with a seed of that episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct RandomTrips {
    /// Seconds between departures (`--period`; smaller is more traffic).
    pub period: f64,
    /// How much likelier trips start and end at the network's fringe (`--fringe-factor`).
    pub fringe_factor: f64,
    /// Shortest straight-line trip, metres (`--min-distance`).
    pub min_distance: f64,
    /// Further `randomTrips.py` options.
    pub args: Vec<String>,
}

impl Default for RandomTrips {
    fn default() -> Self {
        RandomTrips { period: 2.0, fringe_factor: 5.0, min_distance: 100.0, args: Vec::new() }
    }
}

/// A number drawn uniformly at every reset: from `range`, or one of `choice`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct Parameter {
    /// `[low, high]`, drawn uniformly.
    pub range: Option<[f64; 2]>,
    /// Values, one drawn with equal chance.
    pub choice: Vec<f64>,
}

impl Demand {
    /// Range checks; the field is relative to `[env.sumo.demand]` (empty: the table itself).
    /// `parameters` are `[env.sumo.parameters]`; `has_sumocfg`: the network's SUMO
    /// configuration may bring the traffic.
    pub(crate) fn validate(
        &self,
        parameters: &BTreeMap<String, Parameter>,
        has_sumocfg: bool,
    ) -> Result<(), FieldError> {
        let d = self;
        if d.route_files.is_empty() && d.flows.is_empty() && d.random_trips.is_none() && !has_sumocfg {
            return Err(FieldError::new(
                "",
                "has no traffic: give `route_files`, `[[env.sumo.demand.flows]]` or `[env.sumo.demand.random_trips]`",
            ));
        }
        parameter(parameters, "scale", &d.scale)?;
        let mut ids = std::collections::BTreeSet::new();
        for (k, f) in d.flows.iter().enumerate() {
            let at = |field: &str| format!("flows[{k}].{field}");
            let id_ok = !f.id.is_empty() && !f.id.contains(|c: char| c.is_whitespace() || "<>&\"'".contains(c));
            if !id_ok {
                return Err(FieldError::new(at("id"), format!("`{}` is not a usable flow id", f.id)));
            }
            if !ids.insert(f.id.as_str()) {
                return Err(FieldError::new(at("id"), format!("`{}` is the id of an earlier flow too", f.id)));
            }
            match (f.route.is_empty(), f.from.is_empty(), f.to.is_empty()) {
                (true, false, false) => {}
                (false, true, true) if f.via.is_empty() => {}
                (false, _, _) => {
                    return Err(FieldError::new(
                        at("route"),
                        "gives the whole route: leave `from`, `to` and `via` out",
                    ));
                }
                (true, true, _) => return Err(FieldError::new(at("from"), "is needed (or give `route`)")),
                (true, false, true) => return Err(FieldError::new(at("to"), "is needed with `from`")),
            }
            parameter(parameters, &at("vehicles_per_hour"), &f.vehicles_per_hour)?;
            non_negative(&at("begin"), f.begin, "seconds")?;
            for (field, value) in [("depart_lane", &f.depart_lane), ("depart_speed", &f.depart_speed)] {
                if value.trim().is_empty() {
                    return Err(FieldError::new(at(field), "is empty: give one of SUMO's values (`best`, `max`, ...)"));
                }
            }
            if f.end != 0.0 && !(f.end.is_finite() && f.end > f.begin) {
                return Err(FieldError::new(
                    at("end"),
                    format!("must be 0 (the episode's end) or > begin ({})", f.begin),
                ));
            }
        }
        if let Some(r) = &d.random_trips {
            positive("random_trips.period", r.period, "seconds")?;
            if !(r.fringe_factor.is_finite() && r.fringe_factor >= 1.0) {
                return Err(FieldError::new("random_trips.fringe_factor", "must be >= 1"));
            }
            non_negative("random_trips.min_distance", r.min_distance, "metres")?;
        }
        Ok(())
    }
}

/// A number-or-parameter field that must be > 0: a value > 0, or a parameter whose every draw is.
fn parameter(parameters: &BTreeMap<String, Parameter>, field: &str, n: &Number) -> Result<(), FieldError> {
    match n {
        Number::Value(v) => positive(field, *v, ""),
        Number::Parameter(name) if parameters.contains_key(name) => {
            let p = &parameters[name];
            let lowest = p.range.map_or_else(|| p.choice.iter().copied().fold(f64::INFINITY, f64::min), |r| r[0]);
            if lowest > 0.0 {
                Ok(())
            } else {
                Err(FieldError::new(
                    field,
                    format!("names the parameter `{name}`, which can be {lowest}; this field needs a number > 0"),
                ))
            }
        }
        Number::Parameter(name) => {
            let known: Vec<&str> = parameters.keys().map(String::as_str).collect();
            Err(FieldError::new(
                field,
                format!(
                    "names the parameter `{name}`, which [env.sumo.parameters] does not define (it has: {})",
                    if known.is_empty() { "none".to_string() } else { known.join(", ") }
                ),
            ))
        }
    }
}
