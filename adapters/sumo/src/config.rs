//! `[env.sumo]`: a SUMO network (`network.rs`), its demand (`demand.rs`), how the simulation
//! runs, which signals and which vehicles (`vehicles.rs`) learn and what they see and are
//! rewarded for. Every field has a default; `scenarios/README.md` is the guide to this format
//! for traffic engineers.
//!
//! These types are the one definition of every setting: the adapter's Python half receives
//! them resolved (every default written out) and has no defaults, ranges or term lists of its
//! own. The range checks here need no simulator; what only SUMO can tell (an edge a flow names,
//! a signal id, whether a route file loads, a program's yellow) is checked when the env is
//! made, by the adapter with SUMO, and reported with the same dotted field names.

pub use crate::demand::{Demand, Flow, Number, Parameter, RandomTrips};
pub use crate::network::Network;
use crate::vehicles::Vehicles;
use macrpo_env::{FieldError, PathUse};
use macrpo_python::Supervision;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::PathBuf;

/// A SUMO scenario: traffic signals, vehicles, or both as agents.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct SumoConfig {
    /// Name of the env in messages and recordings (empty: `sumo`).
    pub name: String,
    /// The road network.
    pub network: Network,
    /// The traffic.
    pub demand: Demand,
    /// Time step, warm-up, horizon and SUMO's own options.
    pub simulation: Simulation,
    /// Which signals learn, their decisions, observations and rewards.
    pub signals: Signals,
    /// Which vehicles learn, their actions, observations and rewards (none by default).
    pub vehicles: Vehicles,
    /// Numbers drawn anew for every episode, referenced by name from `demand.scale` and a
    /// flow's `vehicles_per_hour`, e.g. `[env.sumo.parameters.demand] range = [0.8, 1.2]`.
    pub parameters: BTreeMap<String, Parameter>,
    /// Python functions for what this file cannot say.
    pub hooks: Hooks,
    /// Worker processes: each hosts exactly one simulation (libsumo allows no more), so there
    /// is one per env; this field is fixed at 0 (one per env) and kept for the shape of
    /// `[env.pettingzoo]`.
    pub workers: usize,
    /// Pin each simulation's worker to the CPU of the env thread that steps it (envs in
    /// contiguous blocks, env thread k on CPU k): a request and its reply then stay on one
    /// core, which on this VM made the bridge cost nothing instead of about 35 %
    /// (BENCHMARKS.md). Turn it off to run several trainings on one machine.
    pub pin_cpus: bool,
    /// Worker restarts after crashes allowed per worker before the run stops with an error.
    pub max_restarts: usize,
    /// Seconds a simulation may take for one decision or reset (its first start has
    /// `create_timeout_s`) before it is taken for hung: its worker is killed and restarted like a crashed one, its episode discarded (0:
    /// wait for ever).
    pub reply_timeout_s: f64,
    /// Seconds a worker may take to make one env (start Python, import the simulator, load
    /// its network) before it is taken for hung and killed (0: wait for ever). Apart from
    /// `reply_timeout_s` because a start can take far longer than a step.
    pub create_timeout_s: f64,
}

impl Default for SumoConfig {
    fn default() -> Self {
        SumoConfig {
            name: String::new(),
            network: Network::default(),
            demand: Demand::default(),
            simulation: Simulation::default(),
            signals: Signals::default(),
            vehicles: Vehicles::default(),
            parameters: BTreeMap::new(),
            hooks: Hooks::default(),
            workers: 0,
            pin_cpus: Supervision::default().pin_cpus,
            max_restarts: Supervision::default().max_restarts,
            reply_timeout_s: Supervision::default().reply_timeout_s,
            create_timeout_s: Supervision::default().create_timeout_s,
        }
    }
}

/// What SUMO does with collisions (`--collision.action`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum CollisionAction {
    /// Teleport the vehicle behind (SUMO's default).
    Teleport,
    /// Only warn.
    Warn,
    /// Nothing.
    None,
    /// Remove both vehicles.
    Remove,
}

/// How the simulation runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct Simulation {
    /// SUMO's clock, in seconds, when an episode starts (its warm-up first); route files'
    /// departures and flows' `begin`/`end` are on this clock. Unset: the `.sumocfg`'s `begin`,
    /// else 0.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub begin: Option<f64>,
    /// SUMO's time step, seconds.
    pub step_length: f64,
    /// Seconds simulated with the network's own signal programs before the agents act (so
    /// the network is not empty when they start).
    pub warmup: f64,
    /// Seconds of simulated time the agents act after the warm-up; then the episode is
    /// truncated.
    pub horizon: f64,
    /// A vehicle stuck this many seconds is teleported (SUMO's `--time-to-teleport`; -1:
    /// never).
    pub time_to_teleport: f64,
    /// What SUMO does with a collision.
    pub collision_action: CollisionAction,
    /// Check collisions inside junctions too (`--collision.check-junctions`).
    pub collision_check_junctions: bool,
    /// A vehicle that cannot be inserted for this many seconds is dropped
    /// (`--max-depart-delay`; -1: it waits). Waiting vehicles count in the delay; dropped ones
    /// do not (SUMO lists them nowhere).
    pub max_depart_delay: f64,
    /// Further SUMO options, e.g. `["--lateral-resolution", "0.8"]`.
    pub sumo_args: Vec<String>,
    /// Where SUMO's warnings go: `log` (in training, to `logs/sumo-<pid>.log` in the run
    /// directory, the terminal showing none; elsewhere as `show`) or `show` (the terminal, as
    /// SUMO prints them).
    pub warnings: Warnings,
    /// Seconds a vehicle on the road may stand still (SUMO's waiting time: below 0.1 m/s
    /// since it last moved, planned stops aside) before the episode ends as a gridlock (0:
    /// never). Checked at every decision; the signals then get `signals.gridlock_penalty` and
    /// the episode's metrics count it (`gridlock`). Longer than any red a sane program shows;
    /// with `time_to_teleport` at or below it SUMO clears jams first.
    pub gridlock_after: f64,
}

impl Default for Simulation {
    fn default() -> Self {
        Simulation {
            begin: None,
            step_length: 1.0,
            warmup: 0.0,
            horizon: 3600.0,
            time_to_teleport: -1.0,
            collision_action: CollisionAction::Teleport,
            collision_check_junctions: false,
            max_depart_delay: -1.0,
            sumo_args: Vec::new(),
            warnings: Warnings::Log,
            gridlock_after: 300.0,
        }
    }
}

/// Where SUMO's warnings go (`simulation.warnings`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum Warnings {
    /// To the run directory's `logs/` (in training; elsewhere shown).
    Log,
    /// To the terminal, as SUMO prints them.
    Show,
}

/// Who drives the signals.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum Control {
    /// The agents (training and evaluating policies).
    Agents,
    /// The network's own signal programs, untouched (the agents' actions are ignored): their
    /// own green and yellow durations, not `min_green`, `max_green` or `yellow_time`.
    FixedTime,
    /// SUMO's actuated logic on the programs' phases, from the warm-up's end: each green lasts
    /// `min_green` to `max_green`, extended while its detectors see vehicles coming; yellows
    /// last `yellow_time` (the program's when 0); the decision interval plays no part.
    Actuated,
    /// Max-pressure (Varaiya 2013): at each decision the allowed green of highest pressure,
    /// over its green movements l -> m the vehicles on lane l minus those on lane m; with the
    /// learner's masks (`min_green`, `max_green`) and transitions (`yellow_time`).
    MaxPressure,
    /// Max-wave (greedy): at each decision the allowed green whose incoming lanes hold the most
    /// halting vehicles; masks and transitions as for max-pressure.
    MaxWave,
}

/// An observation term of a signal; per incoming lane unless said otherwise.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum ObservationTerm {
    /// One-hot of the current green phase (the next one during yellow); per signal.
    Phase,
    /// 1 when the current green may end (it has lasted `min_green`); per signal.
    MinGreen,
    /// Seconds in the current green / `max_green`, in [0, 1]; per signal.
    TimeInPhase,
    /// Vehicles / the lane's capacity (length / 7.5 m), in [0, 1].
    Density,
    /// Halting vehicles (below 0.1 m/s) / the lane's capacity, in [0, 1].
    Queue,
    /// Moving vehicles within `approach_distance` of the stop line / (that distance / 7.5 m).
    Approaching,
    /// Accumulated waiting time of the lane's vehicles / 100 s, at most 10.
    WaitingTime,
}

/// A reward term of a signal over one decision interval (sumo-rl's names where the meaning is
/// the same).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum RewardTerm {
    /// Fall of the accumulated waiting time on the incoming lanes, / 100 s (sumo-rl's default).
    DiffWaitingTime,
    /// Minus the halting vehicles on the incoming lanes.
    Queue,
    /// Vehicles on the outgoing lanes minus those on the incoming lanes (sumo-rl's sign).
    Pressure,
    /// Mean speed / allowed speed of the vehicles on the incoming lanes (1 when empty).
    AverageSpeed,
    /// Minus the time loss the vehicles on the incoming lanes accrued over the interval, / (the
    /// interval x the lanes' capacity in vehicles, length / 7.5 m): in [-1, 0]. It follows the
    /// delay an engineer measures (the vehicles' summed time loss) and stays bounded in a jam.
    Delay,
    /// Minus the seconds the vehicles waiting to enter the network onto the signal's incoming
    /// edges waited over the interval (their number at the decision x the interval), / (the
    /// interval x the incoming lanes' capacity): in [-1, 0]. What `delay` leaves out: SUMO's
    /// time loss starts at insertion, so a queue backed up past the network's edge costs `delay`
    /// nothing more, while the evaluation's mean delay counts the insertion wait.
    InsertionDelay,
    /// Vehicles that left the incoming lanes into the junction.
    Throughput,
    /// Minus the vehicles on the incoming lanes that braked harder than their type's `decel`
    /// (its comfortable maximum; SUMO's own emergency-braking warning uses `emergencyDecel`).
    EmergencyStops,
}

/// How signals form agent groups (one actor each unless `[algorithm.groups]` says otherwise).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum SignalGrouping {
    /// Signals with the same number of green phases and incoming lanes form a group (`signals`
    /// when all are alike, else `signals-<P>p<L>l`).
    Layout,
    /// One group `signals`: each observation block zero-padded to the widest signal's (the
    /// phase one-hot to the most greens, each lane term to the most lanes), phases beyond a
    /// signal's own masked out.
    Shared,
}

/// The signals that learn.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct Signals {
    /// Whether traffic lights are agents; false: their own programs run and only vehicles
    /// learn (a network without traffic lights has no signal agents when vehicles learn).
    pub learn: bool,
    /// Traffic-light ids (SUMO's `tlLogic` ids) that are agents; empty: every one.
    pub ids: Vec<String>,
    /// Who drives them: `agents`, or a baseline (`macrpo eval --baseline` sets it).
    pub control: Control,
    /// Seconds between decisions (sumo-rl's `delta_time`); a multiple of the step length.
    pub decision_interval: f64,
    /// Seconds of yellow between two greens (0: the duration of the yellow that follows the
    /// green in the network's own program).
    pub yellow_time: f64,
    /// Seconds a green lasts at least.
    pub min_green: f64,
    /// Seconds a green lasts at most: a green that would pass it by going on for one more
    /// decision interval must change; at least `min_green + decision_interval`.
    pub max_green: f64,
    /// What each signal observes, concatenated in this order.
    pub observation: Vec<ObservationTerm>,
    /// Metres before the stop line within which vehicles count as approaching.
    pub approach_distance: f64,
    /// Reward terms and their weights; each term is logged on its own in evaluation.
    #[schemars(schema_with = "reward_weights_schema")]
    pub reward: BTreeMap<RewardTerm, f64>,
    /// How signals form agent groups.
    pub grouping: SignalGrouping,
    /// Reward each signal gets once when a gridlock ends the episode (`simulation.gridlock_after`),
    /// in reward units, <= 0. Ending early must not pay where rewards are negative: make it at
    /// least as bad as the rest of a jammed episode would be, the worst reward per decision /
    /// (1 - gamma), e.g. -100 for `delay` (worst -1) at gamma 0.99.
    pub gridlock_penalty: f64,
}

impl Default for Signals {
    fn default() -> Self {
        Signals {
            learn: true,
            ids: Vec::new(),
            control: Control::Agents,
            decision_interval: 5.0,
            yellow_time: 0.0,
            min_green: 5.0,
            max_green: 50.0,
            observation: vec![
                ObservationTerm::Phase,
                ObservationTerm::MinGreen,
                ObservationTerm::Density,
                ObservationTerm::Queue,
            ],
            approach_distance: 100.0,
            reward: BTreeMap::from([(RewardTerm::DiffWaitingTime, 1.0)]),
            grouping: SignalGrouping::Layout,
            gridlock_penalty: -100.0,
        }
    }
}

/// The schema of `signals.reward`: keys are [`RewardTerm`]s.
fn reward_weights_schema(generator: &mut schemars::SchemaGenerator) -> schemars::Schema {
    weights_schema::<RewardTerm>(generator)
}

/// The schema of a table of weights keyed by the terms of `T` (a unit-variant enum):
/// `propertyNames` are `T`'s names, each also a property with the term's description (for
/// editors' completion), values numbers.
pub(crate) fn weights_schema<T: JsonSchema>(generator: &mut schemars::SchemaGenerator) -> schemars::Schema {
    let terms = T::json_schema(generator);
    let properties: serde_json::Map<String, serde_json::Value> = terms
        .get("oneOf")
        .and_then(serde_json::Value::as_array)
        .into_iter()
        .flatten()
        .filter_map(|term| {
            let mut weight = serde_json::json!({ "type": "number" });
            if let Some(description) = term.get("description") {
                weight["description"] = description.clone();
            }
            Some((term.get("const")?.as_str()?.to_string(), weight))
        })
        .collect();
    schemars::json_schema!({
        "type": "object",
        "properties": properties,
        "propertyNames": generator.subschema_for::<T>(),
        "additionalProperties": { "type": "number" },
    })
}

/// Python hooks, each `FILE.py:FUNCTION` relative to the scenario file (empty: none). They
/// receive read-only state in SI units (`scenarios/README.md`, "Hooks").
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct Hooks {
    /// `reward(state) -> {signal_id: number}`, added to each signal's reward as term `hook`.
    pub reward: String,
    /// `observation(state) -> {signal_id: [numbers]}`, `observation_width` numbers appended
    /// to each signal's observation.
    pub observation: String,
    /// Numbers the observation hook gives per signal.
    pub observation_width: usize,
    /// `reset(sumo, episode)`, called after each warm-up with the libsumo module (it may add
    /// vehicles, close lanes, ...) and `{seed, parameters, time_s}`.
    pub reset: String,
}

pub(crate) fn positive(field: &str, v: f64, unit: &str) -> Result<(), FieldError> {
    if v.is_finite() && v > 0.0 { Ok(()) } else { Err(FieldError::new(field, format!("must be > 0 {unit} (got {v})"))) }
}

pub(crate) fn non_negative(field: &str, v: f64, unit: &str) -> Result<(), FieldError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(FieldError::new(field, format!("must be >= 0 {unit} (got {v})")))
    }
}

fn off_or_non_negative(field: &str, v: f64) -> Result<(), FieldError> {
    if v == -1.0 || (v.is_finite() && v >= 0.0) {
        Ok(())
    } else {
        Err(FieldError::new(field, format!("must be -1 (off) or >= 0 seconds (got {v})")))
    }
}

/// SUMO options the adapter sets itself, and the setting that says them instead.
pub const OWNED_SUMO_OPTIONS: &[(&[&str], &str)] = &[
    (&["-n", "--net-file", "-c", "--configuration-file"], "`network`"),
    (&["-r", "--route-files"], "`demand.route_files`"),
    (&["--scale"], "`demand.scale`"),
    (&["-b", "--begin"], "`simulation.begin`"),
    (&["-e", "--end"], "`simulation.warmup` and `simulation.horizon` (the episode ends at begin + warmup + horizon)"),
    (&["--step-length"], "`simulation.step_length`"),
    (&["--time-to-teleport"], "`simulation.time_to_teleport`"),
    (&["--collision.action"], "`simulation.collision_action`"),
    (&["--collision.check-junctions"], "`simulation.collision_check_junctions`"),
    (&["--max-depart-delay"], "`simulation.max_depart_delay`"),
    (&["--seed", "--random"], "the episode's seed"),
    (&["--keep-after-arrival"], "the adapter (the exact time loss of arrived vehicles)"),
];

/// `simulation.sumo_args` leaves out the options the adapter sets ([`OWNED_SUMO_OPTIONS`]).
fn check_sumo_args(args: &[String]) -> Result<(), FieldError> {
    for arg in args.iter().filter(|a| a.starts_with('-')) {
        let option = arg.split_once('=').map_or(arg.as_str(), |(o, _)| o);
        if let Some((_, by)) = OWNED_SUMO_OPTIONS.iter().find(|(names, _)| names.contains(&option)) {
            return Err(FieldError::new("sumo_args", format!("{option} is set by {by}; leave it out here")));
        }
    }
    Ok(())
}

/// Whether `x` is a whole multiple of `step` (to a millionth of a step).
fn multiple_of(x: f64, step: f64) -> bool {
    let k = (x / step).round();
    k >= 1.0 && (x - k * step).abs() <= 1e-6 * step
}

impl SumoConfig {
    /// Settings that are valid but cannot have an effect or most likely mean something else;
    /// fields relative to `[env.sumo]`.
    pub fn warnings(&self) -> Vec<FieldError> {
        let mut out = Vec::new();
        let idle = Vehicles { max_agents: self.vehicles.max_agents, ..Vehicles::default() };
        if !self.vehicles.enabled() && self.vehicles != idle {
            out.push(FieldError::new(
                "vehicles",
                "max_agents is 0, so no vehicle learns and the table's other settings have no effect",
            ));
        }
        let s = &self.simulation;
        if s.warmup > s.horizon {
            out.push(FieldError::new(
                "simulation.warmup",
                format!(
                    "{} s of every episode run before the agents act, longer than the {} s they act (simulation.horizon): most of each episode's simulated time is not learned from",
                    s.warmup, s.horizon
                ),
            ));
        }
        out
    }

    /// Range checks; the field is relative to `[env.sumo]`.
    pub fn validate(&self) -> Result<(), FieldError> {
        self.network.validate().map_err(|e| e.within("network"))?;
        let has_sumocfg = !self.network.sumocfg.as_os_str().is_empty();
        self.demand.validate(&self.parameters, has_sumocfg).map_err(|e| e.within("demand"))?;
        self.validate_simulation().map_err(|e| e.within("simulation"))?;
        self.validate_signals()?;
        self.vehicles.validate().map_err(|e| e.within("vehicles"))?;
        if self.vehicles.enabled() {
            let (step, interval) = (self.simulation.step_length, self.vehicles.action_interval);
            if !multiple_of(interval, step) {
                return Err(FieldError::new(
                    "vehicles.action_interval",
                    format!("{interval} s is not a multiple of simulation.step_length ({step} s)"),
                ));
            }
            if self.signals.learn && !multiple_of(self.signals.decision_interval, interval) {
                return Err(FieldError::new(
                    "signals.decision_interval",
                    format!(
                        "{} s is not a multiple of vehicles.action_interval ({interval} s): the signals decide every \
                         k-th vehicle step",
                        self.signals.decision_interval
                    ),
                ));
            }
            if !multiple_of(self.simulation.horizon, interval) {
                return Err(FieldError::new(
                    "simulation.horizon",
                    format!(
                        "{} s is not a multiple of vehicles.action_interval ({interval} s)",
                        self.simulation.horizon
                    ),
                ));
            }
        } else if !self.signals.learn {
            return Err(FieldError::new(
                "signals.learn",
                "is false and no vehicle learns (vehicles.max_agents = 0): the env would have no agents",
            ));
        }
        for (name, p) in &self.parameters {
            let field = format!("parameters.{name}");
            match (&p.range, p.choice.is_empty()) {
                (Some([lo, hi]), true) if lo.is_finite() && hi.is_finite() && lo <= hi => {}
                (Some(r), true) => {
                    return Err(FieldError::new(format!("{field}.range"), format!("{r:?} is not [low, high]")));
                }
                (None, false) if p.choice.iter().all(|v| v.is_finite()) => {}
                (None, false) => return Err(FieldError::new(format!("{field}.choice"), "has a non-finite value")),
                (Some(_), false) => return Err(FieldError::new(field, "gives both `range` and `choice`; give one")),
                (None, true) => return Err(FieldError::new(field, "gives neither `range` nor `choice`")),
            }
        }
        self.validate_hooks().map_err(|e| e.within("hooks"))?;
        self.supervision().validate()?;
        if self.workers != 0 {
            return Err(FieldError::new(
                "workers",
                "must be 0: each SUMO simulation needs its own worker process (libsumo allows one per process)",
            ));
        }
        Ok(())
    }

    fn validate_simulation(&self) -> Result<(), FieldError> {
        let s = &self.simulation;
        positive("step_length", s.step_length, "seconds")?;
        non_negative("warmup", s.warmup, "seconds")?;
        positive("horizon", s.horizon, "seconds")?;
        if s.warmup != 0.0 && !multiple_of(s.warmup, s.step_length) {
            return Err(FieldError::new(
                "warmup",
                format!("{} s is not a multiple of step_length ({} s)", s.warmup, s.step_length),
            ));
        }
        off_or_non_negative("time_to_teleport", s.time_to_teleport)?;
        off_or_non_negative("max_depart_delay", s.max_depart_delay)?;
        if let Some(begin) = s.begin {
            non_negative("begin", begin, "seconds")?;
        }
        non_negative("gridlock_after", s.gridlock_after, "seconds")?;
        check_sumo_args(&s.sumo_args)
    }

    fn validate_signals(&self) -> Result<(), FieldError> {
        let g = &self.signals;
        let at = |f: &str| format!("signals.{f}");
        if !(g.gridlock_penalty <= 0.0 && g.gridlock_penalty.is_finite()) {
            return Err(FieldError::new(
                at("gridlock_penalty"),
                format!("must be a number <= 0 (reward units), got {}", g.gridlock_penalty),
            ));
        }
        positive(&at("decision_interval"), g.decision_interval, "seconds")?;
        let step = self.simulation.step_length;
        if !multiple_of(g.decision_interval, step) {
            return Err(FieldError::new(
                at("decision_interval"),
                format!("{} s is not a multiple of simulation.step_length ({step} s)", g.decision_interval),
            ));
        }
        if !self.vehicles.enabled() && !multiple_of(self.simulation.horizon, g.decision_interval) {
            return Err(FieldError::new(
                "simulation.horizon",
                format!(
                    "{} s is not a multiple of signals.decision_interval ({} s)",
                    self.simulation.horizon, g.decision_interval
                ),
            ));
        }
        non_negative(&at("yellow_time"), g.yellow_time, "seconds")?;
        if g.yellow_time > 0.0 && !multiple_of(g.yellow_time, step) {
            return Err(FieldError::new(
                at("yellow_time"),
                format!("{} s is not a multiple of simulation.step_length ({step} s)", g.yellow_time),
            ));
        }
        if g.yellow_time > 0.0 && g.yellow_time >= g.decision_interval {
            return Err(FieldError::new(
                at("decision_interval"),
                format!("must exceed yellow_time ({} s): a change shows yellow, then the new green", g.yellow_time),
            ));
        }
        non_negative(&at("min_green"), g.min_green, "seconds")?;
        if !(g.max_green.is_finite() && g.max_green >= g.min_green + g.decision_interval - 1e-9) {
            // Else a green could reach a decision where it may neither end nor go on.
            return Err(FieldError::new(
                at("max_green"),
                format!(
                    "must be at least min_green + decision_interval ({} s), got {}",
                    g.min_green + g.decision_interval,
                    g.max_green
                ),
            ));
        }
        positive(&at("approach_distance"), g.approach_distance, "metres")?;
        if g.observation.is_empty() && self.hooks.observation.is_empty() {
            return Err(FieldError::new(at("observation"), "is empty: a signal must observe something"));
        }
        let mut seen = std::collections::BTreeSet::new();
        for (k, t) in g.observation.iter().enumerate() {
            if !seen.insert(*t) {
                return Err(FieldError::new(format!("signals.observation[{k}]"), format!("{t:?} is listed twice")));
            }
        }
        if g.reward.is_empty() && self.hooks.reward.is_empty() {
            return Err(FieldError::new(at("reward"), "has no term: give at least one weight"));
        }
        for (term, w) in &g.reward {
            if !w.is_finite() {
                let name = serde_json::to_value(term).ok().and_then(|v| v.as_str().map(str::to_string));
                return Err(FieldError::new(
                    format!("signals.reward.{}", name.unwrap_or_default()),
                    format!("weight {w} is not finite"),
                ));
            }
        }
        if !g.learn && !g.ids.is_empty() {
            return Err(FieldError::new(at("ids"), "names signals, but signals.learn is false (no signal learns)"));
        }
        for (k, id) in g.ids.iter().enumerate() {
            if id.is_empty() || g.ids[..k].contains(id) {
                return Err(FieldError::new(format!("signals.ids[{k}]"), format!("`{id}` is empty or listed twice")));
            }
        }
        Ok(())
    }

    fn validate_hooks(&self) -> Result<(), FieldError> {
        let h = &self.hooks;
        for (field, hook) in [("reward", &h.reward), ("observation", &h.observation), ("reset", &h.reset)] {
            if !hook.is_empty() {
                let (file, function) = hook.rsplit_once(':').unwrap_or(("", ""));
                if file.is_empty() || function.is_empty() || !function.chars().all(|c| c.is_alphanumeric() || c == '_')
                {
                    return Err(FieldError::new(field, format!("`{hook}` is not FILE.py:FUNCTION")));
                }
            }
        }
        match (h.observation.is_empty(), h.observation_width) {
            (true, 0) | (false, 1..) => Ok(()),
            (true, _) => Err(FieldError::new("observation_width", "is set but no observation hook is given")),
            (false, 0) => Err(FieldError::new("observation_width", "must be >= 1 with an observation hook")),
        }
    }

    /// Calls `visit` with every file the config names (see
    /// [`macrpo_env::EnvKind::visit_paths`]); a rewritten hook path keeps its `:FUNCTION`.
    pub fn visit_paths(
        &mut self,
        visit: &mut dyn FnMut(&str, PathUse, &mut PathBuf) -> Result<(), FieldError>,
    ) -> Result<(), FieldError> {
        let n = &mut self.network;
        for (field, use_, p) in [
            ("network.net_file", PathUse::File, &mut n.net_file),
            ("network.sumocfg", PathUse::Referenced, &mut n.sumocfg),
            ("network.nodes", PathUse::File, &mut n.nodes),
            ("network.edges", PathUse::File, &mut n.edges),
            ("network.connections", PathUse::File, &mut n.connections),
        ] {
            if !p.as_os_str().is_empty() {
                visit(field, use_, p)?;
            }
        }
        for (k, p) in self.demand.route_files.iter_mut().enumerate() {
            visit(&format!("demand.route_files[{k}]"), PathUse::File, p)?;
        }
        let h = &mut self.hooks;
        for (field, hook) in
            [("hooks.reward", &mut h.reward), ("hooks.observation", &mut h.observation), ("hooks.reset", &mut h.reset)]
        {
            if let Some((file, function)) = hook.rsplit_once(':') {
                let mut path = PathBuf::from(file);
                visit(field, PathUse::File, &mut path)?;
                *hook = format!("{}:{function}", path.display());
            }
        }
        Ok(())
    }

    /// The env's name in messages.
    pub fn display_name(&self) -> &str {
        if self.name.is_empty() { "sumo" } else { &self.name }
    }
}

macrpo_python::supervision_of!(SumoConfig);

#[cfg(test)]
mod tests {
    use super::*;

    fn grid() -> SumoConfig {
        SumoConfig {
            network: Network { netgenerate: vec!["--grid".into()], ..Default::default() },
            demand: Demand {
                flows: vec![Flow {
                    id: "ns".into(),
                    from: "a".into(),
                    to: "b".into(),
                    vehicles_per_hour: Number::Value(300.0),
                    ..Default::default()
                }],
                ..Default::default()
            },
            ..Default::default()
        }
    }

    fn field_of(c: &SumoConfig) -> String {
        c.validate().err().map(|e| e.field).unwrap_or_default()
    }

    #[test]
    fn a_grid_with_a_flow_is_valid() {
        assert_eq!(grid().validate(), Ok(()));
    }

    /// The vehicles' settings are checked whether vehicles learn or not, and set while none
    /// learns they are a warning; so is a warm-up longer than the horizon.
    #[test]
    fn vehicle_settings_are_checked_without_learning_vehicles_and_warned_about() {
        assert!(grid().warnings().is_empty());
        let mut c = grid();
        c.vehicles.share = 1.5;
        assert_eq!(field_of(&c), "vehicles.share");
        c.vehicles.share = 1.0;
        c.vehicles.shield_gap = -1.0;
        assert_eq!(field_of(&c), "vehicles.shield_gap");
        c.vehicles.shield_gap = 2.5;
        assert_eq!(c.validate(), Ok(()));
        let w = c.warnings();
        assert_eq!(w.len(), 1);
        assert!(w[0].field == "vehicles" && w[0].message.contains("max_agents is 0"), "{w:?}");
        let mut c = grid();
        (c.simulation.warmup, c.simulation.horizon) = (4000.0, 600.0);
        let w = c.warnings();
        assert!(w.len() == 1 && w[0].field == "simulation.warmup", "{w:?}");
    }

    /// Every option the adapter sets is refused in `sumo_args`, naming the setting to use
    /// instead, in both spellings (`--begin 100`, `--begin=100`); `simulation.begin` is seconds
    /// of SUMO's clock, from 0.
    #[test]
    fn sumo_args_leave_out_the_options_the_adapter_sets_and_begin_is_seconds() {
        for (names, by) in OWNED_SUMO_OPTIONS {
            for name in *names {
                for args in [vec![name.to_string(), "1".into()], vec![format!("{name}=1")]] {
                    let mut c = grid();
                    c.simulation.sumo_args = args;
                    let e = c.validate().unwrap_err();
                    assert_eq!(e.field, "simulation.sumo_args");
                    assert!(e.message.contains(by), "{name}: {}", e.message);
                }
            }
        }
        let mut c = grid();
        c.simulation.sumo_args = vec!["--lateral-resolution".into(), "0.8".into(), "--no-warnings".into()];
        assert_eq!(c.validate(), Ok(()));
        c.simulation.begin = Some(25200.0);
        assert_eq!(c.validate(), Ok(()));
        for bad in [-1.0, f64::NAN] {
            c.simulation.begin = Some(bad);
            assert_eq!(c.validate().unwrap_err().field, "simulation.begin");
        }
    }

    #[test]
    fn each_range_error_names_its_field() {
        let mut c = grid();
        c.network.net_file = "x.net.xml".into();
        assert_eq!(field_of(&c), "network");
        let mut c = grid();
        c.network.netgenerate.clear();
        c.network.nodes = "a.nod.xml".into();
        assert_eq!(field_of(&c), "network.edges");
        let mut c = grid();
        c.demand.flows[0].vehicles_per_hour = Number::Parameter("rate".into());
        assert_eq!(field_of(&c), "demand.flows[0].vehicles_per_hour");
        c.parameters.insert("rate".into(), Parameter { range: Some([100.0, 400.0]), choice: vec![] });
        assert_eq!(c.validate(), Ok(()));
        let mut c = grid();
        c.signals.decision_interval = 2.5;
        assert_eq!(field_of(&c), "signals.decision_interval");
        let mut c = grid();
        c.signals.yellow_time = 5.0;
        assert_eq!(field_of(&c), "signals.decision_interval");
        let mut c = grid();
        c.signals.yellow_time = 2.5;
        c.simulation.step_length = 2.0;
        c.simulation.horizon = 1000.0;
        c.signals.decision_interval = 10.0;
        assert_eq!(field_of(&c), "signals.yellow_time");
        let mut c = grid();
        c.signals.learn = false;
        c.vehicles.max_agents = 2;
        c.signals.ids = vec!["A0".into()];
        assert_eq!(field_of(&c), "signals.ids");
        let mut c = grid();
        c.demand.flows[0].depart_lane = String::new();
        assert_eq!(field_of(&c), "demand.flows[0].depart_lane");
        let mut c = grid();
        c.signals.max_green = 4.0;
        assert_eq!(field_of(&c), "signals.max_green");
        let mut c = grid();
        c.simulation.horizon = 1002.0;
        assert_eq!(field_of(&c), "simulation.horizon");
        let mut c = grid();
        c.demand.flows.push(c.demand.flows[0].clone());
        assert_eq!(field_of(&c), "demand.flows[1].id");
        let mut c = grid();
        c.hooks.observation = "h.py:obs".into();
        assert_eq!(field_of(&c), "hooks.observation_width");
        let mut c = grid();
        c.workers = 2;
        assert_eq!(field_of(&c), "workers");
    }

    #[test]
    fn numbers_read_as_values_or_parameter_names() {
        #[derive(Deserialize)]
        struct T {
            a: Number,
            b: Number,
        }
        let t: T = toml::from_str("a = 300\nb = \"rate\"").unwrap();
        assert_eq!(t.a, Number::Value(300.0));
        assert_eq!(t.b, Number::Parameter("rate".into()));
    }
}
