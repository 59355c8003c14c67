//! `[env.highway]`: which highway-env env, how many vehicles learn, how they act, and
//! highway-env's own settings passed through. Every field has a default; `scenarios/README.md`
//! ("highway-env") is the guide.
//!
//! The checks here need no Python; what only highway-env can tell (an env id it does not have,
//! a setting its env does not know) is checked when the env is made and reported with the same
//! dotted field names.

use macrpo_env::FieldError;
use macrpo_python::Supervision;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// A highway-env env whose controlled vehicles are the agents.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct HighwayConfig {
    /// Name of the env in messages and recordings (empty: `highway <env_id>`).
    pub name: String,
    /// highway-env's env id. Its envs that report per-agent rewards and terminations are the
    /// multi-agent intersections: `intersection-multi-agent-v2` (the newest), or v0 and v1
    /// (the same env for this adapter, whose drivers look for the vehicle ahead on their own
    /// lane only, not on the lanes it connects to).
    pub env_id: String,
    /// Learning (controlled) vehicles, highway-env's `controlled_vehicles`: vehicle k enters
    /// from arm k of the intersection. Agents are `vehicle_0` ... `vehicle_<N-1>`.
    pub vehicles: usize,
    /// How every learning vehicle acts: `discrete` (highway-env's DiscreteMetaAction,
    /// longitudinal: 0 slower, 1 keep, 2 faster, towards target speeds of 0, 4.5 and 9 m/s,
    /// steering by its route-following controller) or `continuous` (ContinuousAction:
    /// acceleration and steering in [-1, 1], scaled to +-5 m/s^2 and +-60 degrees).
    pub action: Action,
    /// Take a vehicle off the road at the step it leaves (crashed or arrived), and with it
    /// every other crashed vehicle; `false`: highway-env's road as it is (arrived vehicles
    /// drive on, crashed ones stand where they crashed for the rest of the episode).
    pub remove_on_leave: bool,
    /// highway-env's settings of the env, merged into its defaults (nested tables key by key),
    /// e.g. `duration = 13` (s), `spawn_probability = 0.6`, `collision_reward = -5`,
    /// `[observation.observation_config] vehicles_count = 15` (the observation each vehicle
    /// gets: Kinematics unless `type` says otherwise), `[action.action_config] target_speeds`.
    /// `controlled_vehicles`, `action.type` and `observation.type` are the adapter's (set by
    /// `vehicles`, `action`, and MultiAgent* always).
    pub config: BTreeMap<String, serde_json::Value>,
    /// Worker processes hosting the envs (0: one per core, never more than training envs).
    pub workers: usize,
    /// Pin worker k, and env thread k, to CPU k of those this process may use (see
    /// `[env.pettingzoo] pin_cpus`). Turn it off to run several trainings on one machine.
    pub pin_cpus: bool,
    /// Worker restarts after crashes allowed per worker before the run stops with an error.
    pub max_restarts: usize,
    /// Seconds a worker may take to answer one step or reset (making the env has
    /// `create_timeout_s`) before it is taken for hung: it is killed and restarted like a crashed one, and its
    /// episodes are discarded (0: wait for ever).
    pub reply_timeout_s: f64,
    /// Seconds a worker may take to make one env (start Python, import the simulator, load
    /// its network) before it is taken for hung and killed (0: wait for ever). Apart from
    /// `reply_timeout_s` because a start can take far longer than a step.
    pub create_timeout_s: f64,
}

/// The meta-action of the learning vehicles.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum Action {
    /// DiscreteMetaAction: slower, keep, faster.
    #[default]
    Discrete,
    /// ContinuousAction: acceleration and steering.
    Continuous,
}

impl Default for HighwayConfig {
    fn default() -> Self {
        HighwayConfig {
            name: String::new(),
            env_id: "intersection-multi-agent-v2".into(),
            vehicles: 2,
            action: Action::Discrete,
            remove_on_leave: true,
            config: BTreeMap::new(),
            workers: 0,
            pin_cpus: Supervision::default().pin_cpus,
            max_restarts: Supervision::default().max_restarts,
            reply_timeout_s: Supervision::default().reply_timeout_s,
            create_timeout_s: Supervision::default().create_timeout_s,
        }
    }
}

/// Most learning vehicles: one per arm. highway-env puts vehicle k + 4 on vehicle k's lane
/// about 5 m (normal, sd 5 m) from it, so that the two overlap at the start about half the time.
pub const MAX_VEHICLES: usize = 4;

impl HighwayConfig {
    /// Range checks; the field is relative to `[env.highway]`.
    pub fn validate(&self) -> Result<(), FieldError> {
        let id_chars = |c: char| c.is_ascii_alphanumeric() || "-_./:".contains(c);
        if self.env_id.is_empty() || !self.env_id.chars().all(id_chars) {
            return Err(FieldError::new(
                "env_id",
                format!("`{}` is not a gymnasium env id such as intersection-multi-agent-v2", self.env_id),
            ));
        }
        if !(1..=MAX_VEHICLES).contains(&self.vehicles) {
            return Err(FieldError::new(
                "vehicles",
                format!(
                    "must be 1 to {MAX_VEHICLES}, one per arm (highway-env starts a fifth on the first one's lane, often inside it), not {}",
                    self.vehicles
                ),
            ));
        }
        self.supervision().validate()?;
        let owned: [(&[&str], &str); 4] = [
            (&["controlled_vehicles"], "set by `vehicles`, the number of learning vehicles"),
            (
                &["action", "type"],
                "the adapter drives every vehicle through MultiAgentAction; pick the meta-action with `action`",
            ),
            (&["action", "action_config", "type"], "set by `action` (discrete or continuous)"),
            (
                &["observation", "type"],
                "the adapter observes every vehicle through MultiAgentObservation; pick what each sees with `[env.highway.config.observation.observation_config] type`",
            ),
        ];
        for (path, why) in owned {
            let mut at = self.config.get(path[0]);
            for key in &path[1..] {
                at = at.and_then(|v| v.get(key));
            }
            if at.is_some() {
                return Err(FieldError::new(format!("config.{}", path.join(".")), why));
            }
        }
        // highway-env's timing: the episode's length (s), decisions and simulation steps a second.
        for key in ["duration", "policy_frequency", "simulation_frequency"] {
            let Some(v) = self.config.get(key) else { continue };
            if !v.as_f64().is_some_and(|x| x > 0.0 && x.is_finite()) {
                return Err(FieldError::new(format!("config.{key}"), format!("must be a positive number, not {v}")));
            }
        }
        for key in ["action", "observation"] {
            let Some(v) = self.config.get(key) else { continue };
            let Some(table) = v.as_object() else {
                return Err(FieldError::new(format!("config.{key}"), format!("must be a table, not {v}")));
            };
            let inner = format!("{key}_config");
            for (k, v) in table {
                if *k != inner {
                    return Err(FieldError::new(
                        format!("config.{key}.{k}"),
                        format!("each vehicle's {key} settings go in `[env.highway.config.{key}.{inner}]`"),
                    ));
                }
                if !v.is_object() {
                    return Err(FieldError::new(format!("config.{key}.{k}"), format!("must be a table, not {v}")));
                }
            }
        }
        // What each vehicle observes must hold at least one number (what any other observation
        // setting leaves empty is caught when the env is made, from its spaces).
        if let Some(seen) = self.config.get("observation").and_then(|o| o.get("observation_config")) {
            let at = |k: &str| format!("config.observation.observation_config.{k}");
            if let Some(v) = seen.get("vehicles_count")
                && v.as_u64().is_none_or(|n| n < 1)
            {
                return Err(FieldError::new(
                    at("vehicles_count"),
                    format!("must be a whole number of at least 1 (the vehicle itself counts), not {v}"),
                ));
            }
            if let Some(v) = seen.get("features")
                && v.as_array().is_none_or(|f| f.is_empty())
            {
                return Err(FieldError::new(at("features"), format!("must name at least one feature, not {v}")));
            }
        }
        Ok(())
    }

    /// The env as messages name it, e.g. `highway intersection-multi-agent-v2`.
    pub fn label(&self) -> String {
        if self.name.is_empty() { format!("highway {}", self.env_id) } else { format!("highway {}", self.name) }
    }

    /// Worker processes a run with `train_envs` training envs uses: `workers`, or one per
    /// core, at least 1 and at most one per training env.
    pub fn worker_count(&self, train_envs: usize) -> usize {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let w = if self.workers == 0 { cores } else { self.workers };
        w.clamp(1, train_envs.max(1))
    }
}

macrpo_python::supervision_of!(HighwayConfig);

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> HighwayConfig {
        toml::from_str(text).unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn defaults_are_valid_and_highway_envs_multi_agent_intersection() {
        let c = HighwayConfig::default();
        c.validate().unwrap();
        assert_eq!((c.env_id.as_str(), c.vehicles, c.action), ("intersection-multi-agent-v2", 2, Action::Discrete));
        assert_eq!(c.label(), "highway intersection-multi-agent-v2");
    }

    #[test]
    fn settings_the_adapter_owns_are_refused_with_their_field() {
        for (text, field) in [
            ("[config]\ncontrolled_vehicles = 3\n", "config.controlled_vehicles"),
            ("[config.action]\ntype = \"DiscreteAction\"\n", "config.action.type"),
            ("[config.action.action_config]\ntype = \"ContinuousAction\"\n", "config.action.action_config.type"),
            ("[config.observation]\ntype = \"Kinematics\"\n", "config.observation.type"),
            ("[config]\nobservation = 3\n", "config.observation"),
            ("[config.observation]\nvehicles_count = 5\n", "config.observation.vehicles_count"),
            ("[config.action]\naction_config = 3\n", "config.action.action_config"),
        ] {
            let e = parse(text).validate().unwrap_err();
            assert_eq!(e.field, field, "{text}: {e:?}");
        }
        // What each vehicle observes is the user's.
        parse("[config.observation.observation_config]\ntype = \"OccupancyGrid\"\n").validate().unwrap();
    }

    #[test]
    fn ranges() {
        assert_eq!(parse("vehicles = 0\n").validate().unwrap_err().field, "vehicles");
        assert_eq!(parse("vehicles = 5\n").validate().unwrap_err().field, "vehicles");
        parse("vehicles = 4\naction = \"continuous\"\n").validate().unwrap();
        assert_eq!(parse("env_id = \"a b\"\n").validate().unwrap_err().field, "env_id");
        assert_eq!(parse("reply_timeout_s = -1.0\n").validate().unwrap_err().field, "reply_timeout_s");
        assert!(toml::from_str::<HighwayConfig>("action = \"steer\"\n").is_err());
    }

    #[test]
    fn timing_settings_are_positive_numbers() {
        for (text, field) in [
            ("[config]\nduration = -1\n", "config.duration"),
            ("[config]\nduration = 0.0\n", "config.duration"),
            ("[config]\npolicy_frequency = 0\n", "config.policy_frequency"),
            ("[config]\nsimulation_frequency = \"15\"\n", "config.simulation_frequency"),
            ("[config]\nsimulation_frequency = true\n", "config.simulation_frequency"),
        ] {
            let e = parse(text).validate().unwrap_err();
            assert_eq!(e.field, field, "{text}: {e:?}");
            assert!(e.message.starts_with("must be a positive number, not "), "{text}: {e:?}");
        }
        parse("[config]\nduration = 13\npolicy_frequency = 2.5\nsimulation_frequency = 15\n").validate().unwrap();
    }
}
