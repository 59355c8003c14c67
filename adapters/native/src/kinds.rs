//! The native envs as env kinds scenario files name: `navigation` and `left-turn`.

use crate::navigation::NavigationControl;
use crate::{LeftTurn, LeftTurnConfig, NativeError, Navigation, NavigationConfig};
use macrpo_env::{EnvError, EnvFactory, EnvKind, EnvPlan, FieldError, MultiAgentEnv};

/// The factory of a native env: every env of a run is `new(config)`, its own seeded copy.
fn factory_of<C, E>(kind: &'static str, config: &C, new: fn(C) -> Result<E, NativeError>) -> EnvFactory
where
    C: Clone + Send + Sync + 'static,
    E: MultiAgentEnv + 'static,
{
    let config = config.clone();
    Box::new(move |_| {
        let env = new(config.clone()).map_err(|NativeError::Config(field)| EnvError::Config {
            env: kind.to_string(),
            detail: field.to_string(),
        })?;
        Ok(Box::new(env) as Box<dyn MultiAgentEnv>)
    })
}

/// `kind = "navigation"`, settings in `[env.navigation]`: the paper's cooperative navigation.
#[derive(Debug, Clone, Copy, Default)]
pub struct NavigationKind;

impl EnvKind for NavigationKind {
    const KIND: &'static str = "navigation";
    const TABLE: &'static str = "navigation";
    type Config = NavigationConfig;

    fn validate(config: &NavigationConfig) -> Result<(), FieldError> {
        config.validate()
    }

    fn factory(config: &NavigationConfig, _plan: EnvPlan) -> macrpo_env::Result<EnvFactory> {
        Ok(factory_of(Self::KIND, config, Navigation::new))
    }

    fn baselines() -> &'static [&'static str] {
        &["planner", "avoiding-planner"]
    }

    /// `planner`: the env's dynamics-aware planner moves every agent
    /// ([`crate::navigation::planned_action`], at `planner_depth`), blind to the others;
    /// `avoiding-planner` also steers clear of them ([`crate::navigation::avoiding_actions`]).
    fn with_baseline(config: &NavigationConfig, name: &str) -> Option<NavigationConfig> {
        let control = match name {
            "planner" => NavigationControl::Planner,
            "avoiding-planner" => NavigationControl::AvoidingPlanner,
            _ => return None,
        };
        Some(NavigationConfig { control, ..config.clone() })
    }
}

/// `kind = "left-turn"`, settings in `[env.left_turn]`: DeepDrive-Zero's unprotected left turn.
#[derive(Debug, Clone, Copy, Default)]
pub struct LeftTurnKind;

impl EnvKind for LeftTurnKind {
    const KIND: &'static str = "left-turn";
    const TABLE: &'static str = "left_turn";
    type Config = LeftTurnConfig;

    fn validate(config: &LeftTurnConfig) -> Result<(), FieldError> {
        config.validate()
    }

    fn factory(config: &LeftTurnConfig, _plan: EnvPlan) -> macrpo_env::Result<EnvFactory> {
        Ok(factory_of(Self::KIND, config, LeftTurn::new))
    }
}
