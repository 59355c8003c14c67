//! The algorithm's configuration: the `[algorithm]` section of a scenario file.

use macrpo_env::FieldError;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// The paper's ablations (section 5.2). Each one is a choice of network and of how much
/// information the advantage and the critic combine across agents.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum Variant {
    /// Feed-forward actor and critic, single-agent GAE.
    FfNic,
    /// Feed-forward actor and critic, the combined advantage of eq. 3-6.
    FfIca,
    /// LSTM actor and critic, single-agent GAE, one critic sequence per agent.
    LstmNic,
    /// LSTM actor and critic, eq. 3-6, one critic sequence per agent.
    LstmIca,
    /// The full method: LSTM actor, eq. 3-6, LSTM critic over the meta-trajectory.
    #[default]
    LstmIcf,
}

impl Variant {
    /// The name used in scenario files.
    pub fn name(self) -> &'static str {
        match self {
            Variant::FfNic => "ff-nic",
            Variant::FfIca => "ff-ica",
            Variant::LstmNic => "lstm-nic",
            Variant::LstmIca => "lstm-ica",
            Variant::LstmIcf => "lstm-icf",
        }
    }

    /// Whether actor and critic have an LSTM (else a Linear layer of the same width).
    pub fn recurrent(self) -> bool {
        matches!(self, Variant::LstmNic | Variant::LstmIca | Variant::LstmIcf)
    }

    /// Whether the advantage combines agents (eq. 3-6) rather than single-agent GAE.
    pub fn combines_advantage(self) -> bool {
        !matches!(self, Variant::FfNic | Variant::LstmNic)
    }

    /// Whether the critic reads the meta-trajectory (one hidden state per env carried across
    /// agents) rather than one sequence per agent.
    pub fn meta_trajectory(self) -> bool {
        matches!(self, Variant::LstmIcf)
    }
}

/// Learning-rate schedule over iterations.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum LrSchedule {
    /// The learning rate stays at its initial value.
    #[default]
    Constant,
    /// Cosine from the initial value to `lr_final` over `lr_horizon` iterations, then constant.
    Cosine,
}

/// What the critic reads at each meta-step, beside the acting agent's observation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum CriticInput {
    /// The acting agent's observation only.
    #[default]
    Observation,
    /// The observation and the agent's previous action (one-hot when discrete, zero at start).
    ObservationAndPreviousAction,
}

/// Target the critic regresses on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum ReturnTarget {
    /// The discounted return of eq. 3 with the weighted rewards and bootstrap of eq. 4 (the
    /// paper's; the bootstrap is consistent only at beta = 1: `core::advantage::Bootstrap`).
    #[default]
    Discounted,
    /// Eq. 3's discounted return of eq. 4's weighted rewards, bootstrapped from the agent's own
    /// final value `V(o_T^i)` (the estimate of the return it continues) instead of eq. 4's
    /// weighted mean of all agents' values.
    DiscountedOwn,
    /// The lambda-return: advantage (eq. 5) plus the value estimate.
    Lambda,
}

/// The divisor N of eq. 4 and 6 (`core::advantage::Divisor`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum AdvantageDivisor {
    /// The agents active at each step, `N_t` (agents that joined and have not left).
    #[default]
    ActiveAgents,
    /// The env's possible agents (agent slots), whoever is present.
    PossibleAgents,
}

/// How the rewards learning sees are scaled (`algorithm.reward_scale`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum RewardScaleMode {
    /// The env's rewards as they are (the paper).
    #[default]
    None,
    /// Divided by the running standard deviation of the agents' discounted returns (with the
    /// run's `gamma`), kept over the whole run and in its checkpoints: for envs whose reward
    /// sizes are far from 1 or change as the policy learns (traffic: a jam's waiting times).
    ReturnStd,
}

/// Which code computes the networks' forward and backward passes. Both give the same numbers
/// (to f32 rounding; `core/tests/fused_vs_stock.rs`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum Kernels {
    /// The hand-fused CPU kernels of `macrpo_core::fused` (f32 nets; others fall back to stock).
    #[default]
    Fused,
    /// candle's stock tensor ops, one op at a time (the reference; any device and dtype).
    Stock,
}

/// Hyperparameters of MACRPO. Defaults are the paper's navigation column (appendix A).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct AlgorithmConfig {
    /// Which ablation to train (`ff-nic`, `ff-ica`, `lstm-nic`, `lstm-ica`, `lstm-icf`).
    pub variant: Variant,
    /// Weight of the other agents' rewards and values in eq. 4 and 6, in [0, 1].
    pub beta: f64,
    /// The divisor N of eq. 4 and 6: `active-agents` (at each step, the agents present then)
    /// or `possible-agents` (the env's agent slots). Equal for envs whose agents all stay
    /// for the whole episode.
    pub advantage_divisor: AdvantageDivisor,
    /// The form of eq. 6's delta: `paper` (as written; with beta < 1 a fitted critic still
    /// leaves a delta of about `(N - 1) r_i / N^2` per step, README "Results") or `normalised`
    /// (TD errors of the eq. 4 rewards the critic learns, weighted by beta and divided by the
    /// weights' sum `1 + beta (N_t - 1)`; equal to the paper's at beta = 1 with the
    /// `active-agents` divisor or when every agent is present).
    pub delta_form: crate::advantage::DeltaForm,
    /// Actor hidden width (units of the Linear and LSTM layers).
    pub actor_hidden: usize,
    /// Critic hidden width.
    pub critic_hidden: usize,
    /// Training windows per minibatch (actor windows; the critic's are split into as many batches).
    pub batch_windows: usize,
    /// Discount factor gamma, in [0, 1].
    pub gamma: f64,
    /// GAE lambda, in [0, 1].
    pub gae_lambda: f64,
    /// PPO ratio clip epsilon, > 0.
    pub clip: f64,
    /// Passes over the iteration's data.
    pub epochs: usize,
    /// Global gradient-norm limit of each network (L2 norm), > 0.
    pub max_grad_norm: f64,
    /// Entropy bonus coefficient c in eq. 7 (at the first iteration, with `entropy_final`).
    pub entropy_coef: f64,
    /// The entropy coefficient at the end of the learning-rate schedule: unset (the paper),
    /// `entropy_coef` throughout; set, it follows `lr_schedule` from `entropy_coef` to this
    /// value over `lr_horizon` iterations, as the learning rates do (with a constant schedule
    /// it stays at `entropy_coef`). >= 0.
    pub entropy_final: Option<f64>,
    /// Initial Adam learning rate of the actor.
    pub actor_lr: f64,
    /// Initial Adam learning rate of the critic.
    pub critic_lr: f64,
    /// Learning-rate schedule (`constant` or `cosine`).
    pub lr_schedule: LrSchedule,
    /// Final learning rate of the cosine schedule.
    pub lr_final: f64,
    /// Iterations the cosine schedule spans (the original code: 601 for navigation).
    pub lr_horizon: usize,
    /// Length of a truncated-BPTT training window, in steps (the critic's: meta-steps, unless
    /// `critic_sequence_length` is set).
    pub sequence_length: usize,
    /// Length of the critic's training windows, in meta-steps (one agent's observation each,
    /// so N of them make one time step); unset: `sequence_length`, as in the paper. The critic's
    /// windows are cut into as many minibatches as the actor's, so longer ones make fewer,
    /// longer windows per minibatch and the same meta-steps.
    pub critic_sequence_length: Option<usize>,
    /// Randomise the agent order of the meta-trajectory once per rollout (only when N > 2).
    pub randomize_agent_order: bool,
    /// What the critic reads.
    pub critic_input: CriticInput,
    /// Critic regression target.
    pub return_target: ReturnTarget,
    /// Normalise advantages per minibatch (off in the paper).
    pub normalize_advantages: bool,
    /// Added to every active agent's reward before eq. 3-6, for learning only (reward units
    /// per agent-step; 0, the paper's, leaves the rewards as they are). Evaluation scores and
    /// training scores keep the env's rewards. Where episodes only end by truncation, as in
    /// navigation, a constant per agent-step changes no policy's rank, only where the critic's
    /// targets sit: navigation's paper reward has a constant -1 per agent-step (each agent
    /// counts itself as a collision), and 1 here cancels it. Where agents can end an episode
    /// early, an offset rewards or penalises ending it: keep 0 there.
    pub reward_offset: f64,
    /// Scale the rewards learning sees (`none`, the paper's; or `return-std`: divided by the
    /// running standard deviation of the agents' discounted returns, `crate::reward_scale`).
    /// Scores and evaluations keep the env's rewards.
    pub reward_scale: RewardScaleMode,
    /// Clip the value update like PPO2 does, with this epsilon (0 = off, the paper's choice).
    pub value_clip: f64,
    /// Stop an update's epochs once an epoch's mean approximate KL between the new policy and
    /// the one that collected the data passes 1.5 x this (nats); unset (the paper): every
    /// epoch runs. > 0.
    pub target_kl: Option<f64>,
    /// Initial log standard deviation of a Gaussian policy (natural log of action units).
    pub initial_log_std: f64,
    /// Upper bound on a Gaussian policy's log standard deviation (natural log of action
    /// units), kept by projecting the trainable log-std onto it after every actor optimizer
    /// step; none (the default, and the paper) leaves it unbounded. Where the env clips the
    /// actions, the entropy bonus can widen the policy without limit (multiwalker: from 1 to
    /// 2.3 in 90 minutes; reports/multiwalker/bounded-std tried a bound of 0 there).
    pub max_log_std: Option<f64>,
    /// Implementation of the networks (`fused` CPU kernels or candle's `stock` ops); not a
    /// hyperparameter: both compute the same function.
    pub kernels: Kernels,
    /// Which agents share an actor (`[algorithm.groups]`, `crate::groups`): by the env's own
    /// groups, one shared actor, one per agent, or a map; per-group actor sizes and rates.
    pub groups: crate::groups::GroupsConfig,
}

impl Default for AlgorithmConfig {
    fn default() -> Self {
        AlgorithmConfig {
            variant: Variant::LstmIcf,
            beta: 1.0,
            advantage_divisor: AdvantageDivisor::ActiveAgents,
            delta_form: crate::advantage::DeltaForm::Paper,
            actor_hidden: 128,
            critic_hidden: 128,
            batch_windows: 1500,
            gamma: 0.99,
            gae_lambda: 0.95,
            clip: 0.2,
            epochs: 10,
            max_grad_norm: 1.0,
            entropy_coef: 0.01,
            entropy_final: None,
            actor_lr: 5e-3,
            critic_lr: 5e-3,
            lr_schedule: LrSchedule::Cosine,
            lr_final: 1e-5,
            lr_horizon: 601,
            sequence_length: 3,
            critic_sequence_length: None,
            randomize_agent_order: true,
            critic_input: CriticInput::Observation,
            return_target: ReturnTarget::Discounted,
            normalize_advantages: false,
            reward_offset: 0.0,
            reward_scale: RewardScaleMode::None,
            value_clip: 0.0,
            target_kl: None,
            initial_log_std: 0.0,
            max_log_std: None,
            kernels: Kernels::Fused,
            groups: crate::groups::GroupsConfig::default(),
        }
    }
}

impl AlgorithmConfig {
    /// Checks every range; the error is `(field, message)`.
    pub fn validate(&self) -> Result<(), FieldError> {
        fn unit(field: &'static str, v: f64) -> Result<(), FieldError> {
            if (0.0..=1.0).contains(&v) {
                Ok(())
            } else {
                Err(FieldError::new(field, format!("must be in [0, 1], got {v}")))
            }
        }
        fn positive(field: &'static str, v: f64) -> Result<(), FieldError> {
            if v > 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err(FieldError::new(field, format!("must be a positive number, got {v}")))
            }
        }
        fn at_least_one(field: &'static str, v: usize) -> Result<(), FieldError> {
            if v >= 1 { Ok(()) } else { Err(FieldError::new(field, "must be at least 1".to_string())) }
        }
        unit("beta", self.beta)?;
        unit("gamma", self.gamma)?;
        unit("gae_lambda", self.gae_lambda)?;
        at_least_one("actor_hidden", self.actor_hidden)?;
        at_least_one("critic_hidden", self.critic_hidden)?;
        at_least_one("batch_windows", self.batch_windows)?;
        at_least_one("epochs", self.epochs)?;
        at_least_one("sequence_length", self.sequence_length)?;
        if let Some(l) = self.critic_sequence_length {
            at_least_one("critic_sequence_length", l)?;
        }
        at_least_one("lr_horizon", self.lr_horizon)?;
        positive("clip", self.clip)?;
        positive("max_grad_norm", self.max_grad_norm)?;
        positive("actor_lr", self.actor_lr)?;
        positive("critic_lr", self.critic_lr)?;
        positive("lr_final", self.lr_final)?;
        if !(self.entropy_coef >= 0.0 && self.entropy_coef.is_finite()) {
            return Err(FieldError::new("entropy_coef", format!("must be >= 0, got {}", self.entropy_coef)));
        }
        if let Some(e) = self.entropy_final
            && !(e >= 0.0 && e.is_finite())
        {
            return Err(FieldError::new("entropy_final", format!("must be >= 0, got {e}")));
        }
        if !self.reward_offset.is_finite() {
            return Err(FieldError::new("reward_offset", format!("must be finite, got {}", self.reward_offset)));
        }
        if let Some(kl) = self.target_kl {
            positive("target_kl", kl)?;
        }
        if !(self.value_clip >= 0.0 && self.value_clip.is_finite()) {
            return Err(FieldError::new("value_clip", format!("must be >= 0, got {}", self.value_clip)));
        }
        if !self.initial_log_std.is_finite() || self.initial_log_std.abs() > 10.0 {
            return Err(FieldError::new("initial_log_std", "must be within [-10, 10]".to_string()));
        }
        if let Some(max) = self.max_log_std {
            if !max.is_finite() || max.abs() > 10.0 {
                return Err(FieldError::new("max_log_std", format!("must be within [-10, 10], got {max}")));
            }
            if self.initial_log_std > max {
                return Err(FieldError::new(
                    "initial_log_std",
                    format!("{} is above max_log_std = {max}", self.initial_log_std),
                ));
            }
        }
        self.groups.validate().map_err(|e| e.within("groups"))?;
        Ok(())
    }

    /// Length of the critic's training windows, in meta-steps.
    pub fn critic_window(&self) -> usize {
        self.critic_sequence_length.unwrap_or(self.sequence_length)
    }

    /// The learning-rate multiplier-free value at `iteration` (0-based) for an initial `lr`.
    pub fn learning_rate(&self, lr: f64, iteration: usize) -> f64 {
        self.scheduled(lr, self.lr_final, iteration)
    }

    /// The entropy coefficient of eq. 7 at `iteration` (0-based): `entropy_coef`, or with
    /// `entropy_final` set the schedule of the learning rates from one to the other.
    pub fn entropy_coef_at(&self, iteration: usize) -> f64 {
        match self.entropy_final {
            None => self.entropy_coef,
            Some(last) => self.scheduled(self.entropy_coef, last, iteration),
        }
    }

    /// `lr_schedule` from `first` to `last` over `lr_horizon` iterations, at `iteration`.
    fn scheduled(&self, first: f64, last: f64, iteration: usize) -> f64 {
        match self.lr_schedule {
            LrSchedule::Constant => first,
            LrSchedule::Cosine => {
                let progress = (iteration as f64 / self.lr_horizon as f64).min(1.0);
                last + 0.5 * (first - last) * (1.0 + (std::f64::consts::PI * progress).cos())
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cosine_schedule_ends_at_final_rate() {
        let c = AlgorithmConfig::default();
        assert_eq!(c.learning_rate(5e-3, 0), 5e-3);
        assert!((c.learning_rate(5e-3, 601) - 1e-5).abs() < 1e-12);
        assert!((c.learning_rate(5e-3, 10_000) - 1e-5).abs() < 1e-12);
        let mid = c.learning_rate(5e-3, 300);
        assert!(mid < 2.6e-3 && mid > 2.4e-3);
    }

    #[test]
    fn entropy_follows_the_learning_rate_schedule_only_when_asked() {
        let c = AlgorithmConfig { entropy_coef: 0.01, lr_horizon: 1800, ..Default::default() };
        assert_eq!(c.entropy_coef_at(0), 0.01);
        assert_eq!(c.entropy_coef_at(1799), 0.01);
        let c = AlgorithmConfig { entropy_final: Some(0.001), ..c };
        assert!((c.entropy_coef_at(0) - 0.01).abs() < 1e-12);
        // Halfway along the cosine: the mean of the two, 0.0055.
        assert!((c.entropy_coef_at(900) - 0.0055).abs() < 1e-12);
        assert!((c.entropy_coef_at(1800) - 0.001).abs() < 1e-12);
        assert!((c.entropy_coef_at(5000) - 0.001).abs() < 1e-12);
        let flat = AlgorithmConfig { lr_schedule: LrSchedule::Constant, ..c.clone() };
        assert_eq!(flat.entropy_coef_at(1800), 0.01);
        let bad = AlgorithmConfig { entropy_final: Some(-1.0), ..c };
        assert_eq!(bad.validate().unwrap_err().field, "entropy_final");
    }

    #[test]
    fn variants_switch_the_right_parts() {
        assert!(Variant::LstmIcf.meta_trajectory() && Variant::LstmIcf.recurrent());
        assert!(!Variant::LstmIca.meta_trajectory() && Variant::LstmIca.combines_advantage());
        assert!(!Variant::FfNic.recurrent() && !Variant::FfNic.combines_advantage());
        assert!(!Variant::FfIca.recurrent() && Variant::FfIca.combines_advantage());
    }

    #[test]
    fn validation_names_the_field() {
        let c = AlgorithmConfig { beta: 1.5, ..Default::default() };
        assert_eq!(c.validate().unwrap_err().field, "beta");
        let c = AlgorithmConfig { max_log_std: Some(f64::NAN), ..Default::default() };
        assert_eq!(c.validate().unwrap_err().field, "max_log_std");
        let c = AlgorithmConfig { initial_log_std: 0.5, max_log_std: Some(0.0), ..Default::default() };
        let e = c.validate().unwrap_err();
        assert_eq!(e.field, "initial_log_std");
        assert!(e.message.contains("above max_log_std"), "{}", e.message);
        assert!(AlgorithmConfig { max_log_std: Some(0.0), ..Default::default() }.validate().is_ok());
    }
}
