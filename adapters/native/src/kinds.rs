//! The native envs as env kinds scenario files name: `navigation` and `left-turn`.

use crate::{LeftTurn, LeftTurnConfig, NativeError, Navigation, NavigationConfig};
use macrpo_env::{EnvError, EnvFactory, EnvKind, EnvPlan, FieldError, MultiAgentEnv};

/// A native env's construction error as an env error of kind `kind`.
fn config_error(kind: &str, e: NativeError) -> EnvError {
    EnvError::Config { env: kind.to_string(), detail: e.to_string() }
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
        let config = config.clone();
        Ok(Box::new(move |_| {
            let env = Navigation::new(config.clone()).map_err(|e| config_error(Self::KIND, e))?;
            Ok(Box::new(env) as Box<dyn MultiAgentEnv>)
        }))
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
        let config = config.clone();
        Ok(Box::new(move |_| {
            let env = LeftTurn::new(config.clone()).map_err(|e| config_error(Self::KIND, e))?;
            Ok(Box::new(env) as Box<dyn MultiAgentEnv>)
        }))
    }
}
