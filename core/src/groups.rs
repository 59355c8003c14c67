//! Agent groups: which agents share an actor, and how observations of different widths enter
//! the one centralized critic.
//!
//! A group's agents share one actor network (and its Adam), so they share an observation
//! width and an action space; groups may differ in both, and in their actor's size and
//! learning rate. Where groups come from is `[algorithm.groups]` ([`GroupsConfig`]): the env's
//! own declaration ([`macrpo_env::EnvSpec::groups`], e.g. PettingZoo agent-name prefixes), one
//! group for everyone, one group per agent (the authors' navigation script trains one actor per
//! agent), or an explicit map.
//!
//! **The critic's input.** The critic reads the meta-trajectory of all active agents of all
//! groups, one agent at a time, through one input layer. When every group has the same
//! observation width and action head (per-agent actors on navigation), the input is what it is
//! with one group: the observation (and the previous action), so the critic is the same network
//! whatever the grouping and the shared and per-agent forms compare on an equal critic.
//! Otherwise each group has its own block of input columns (its observation, then its previous
//! action if the critic reads it; zeros in every other group's block) followed by a one-hot of
//! the group. A Linear layer over that input *is* a per-group input layer `W_g x_g + b_g`
//! (the block's columns are `W_g`, the one-hot's column of `g` is `b_g`), while the network
//! stays one Linear, tanh, LSTM, Linear: the fused kernels, the checkpoint layout and every
//! test of the critic hold unchanged. Padding all groups into shared columns instead would
//! make the first layer read a signal's queue length and a vehicle's speed with the same
//! weights. The cost is zero columns in the first layer's product: its width is the sum of
//! the groups' widths instead of the largest.

use crate::config::{AlgorithmConfig, CriticInput};
use crate::inference::encode_action;
use crate::policy::ActionHead;
use crate::{CoreError, Result};
use macrpo_env::{EnvSpec, FieldError};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// How agents are put into groups.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum Grouping {
    /// The groups the env declares (PettingZoo: agent-name prefixes, `speaker_0` -> `speaker`;
    /// native envs: one group `shared`).
    #[default]
    Env,
    /// One group, `shared`, for every agent (parameter sharing).
    Shared,
    /// One group per agent, named after it (one actor per agent).
    PerAgent,
    /// The groups of `map`.
    Map,
}

/// Per-group actor settings; unset fields take the `[algorithm]` values.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct GroupActorConfig {
    /// Hidden width of this group's actor (units); default `algorithm.actor_hidden`.
    pub hidden: Option<usize>,
    /// Initial Adam learning rate of this group's actor; default `algorithm.actor_lr` (the
    /// schedule applies to it the same way).
    pub lr: Option<f64>,
}

/// The `[algorithm.groups]` table.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct GroupsConfig {
    /// How agents are grouped: `env` (as the env declares), `shared`, `per-agent` or `map`.
    pub by: Grouping,
    /// With `by = "map"`: agent name -> group name, for every agent of the env.
    pub map: BTreeMap<String, String>,
    /// Per group name: its actor's settings (`[algorithm.groups.actor.<name>]`).
    pub actor: BTreeMap<String, GroupActorConfig>,
}

impl GroupsConfig {
    /// Checks what can be checked without the env; fields relative to `groups`.
    pub fn validate(&self) -> std::result::Result<(), FieldError> {
        if self.by != Grouping::Map && !self.map.is_empty() {
            return Err(FieldError::new("map", "is only read with by = \"map\""));
        }
        for (name, a) in &self.actor {
            if a.hidden == Some(0) {
                return Err(FieldError::new(format!("actor.{name}.hidden"), "must be at least 1"));
            }
            if let Some(lr) = a.lr
                && !(lr > 0.0 && lr.is_finite())
            {
                return Err(FieldError::new(
                    format!("actor.{name}.lr"),
                    format!("must be a positive number, got {lr}"),
                ));
            }
        }
        Ok(())
    }
}

/// One group as the learner sees it.
#[derive(Debug, Clone, PartialEq)]
pub struct GroupSpec {
    /// Its name (checkpoint tensors and metrics are named after it).
    pub name: String,
    /// Its agents' slots in the env, ascending.
    pub agents: Vec<usize>,
    /// Observation width of its agents.
    pub obs_dim: usize,
    /// Its actor's head.
    pub head: ActionHead,
    /// Its actor's hidden width.
    pub hidden: usize,
    /// Its actor's initial learning rate.
    pub lr: f64,
}

/// Every agent's group.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GroupPlan {
    /// The groups, in the order of their first agent.
    pub groups: Vec<GroupSpec>,
    /// Per agent slot, its group.
    pub of_agent: Vec<usize>,
    /// Whether groups are roles the critic must tell apart even when their spaces are alike
    /// (every grouping but `per-agent`, whose groups are one role split into actors).
    pub roles: bool,
}

fn group_error(field: &str, message: String) -> CoreError {
    CoreError::Config(FieldError::new(format!("algorithm.groups{field}"), message))
}

impl GroupPlan {
    /// The groups of `spec`'s agents under `cfg.groups`; every group's agents must share their
    /// spaces (the error names two agents that do not).
    pub fn resolve(spec: &EnvSpec, cfg: &AlgorithmConfig) -> Result<Self> {
        spec.validate()?;
        let g = &cfg.groups;
        let names: Vec<String> = match g.by {
            Grouping::Env => (0..spec.num_agents()).map(|k| spec.group_of(k).to_string()).collect(),
            Grouping::Shared => vec!["shared".to_string(); spec.num_agents()],
            Grouping::PerAgent => spec.agents.clone(),
            Grouping::Map => {
                if let Some(unknown) = g.map.keys().find(|a| !spec.agents.contains(a)) {
                    return Err(group_error(
                        ".map",
                        format!("names agent `{unknown}`, which env `{}` does not have", spec.name),
                    ));
                }
                spec.agents
                    .iter()
                    .map(|a| {
                        g.map.get(a).cloned().ok_or_else(|| {
                            group_error(".map", format!("gives no group to agent `{a}` (every agent needs one)"))
                        })
                    })
                    .collect::<Result<_>>()?
            }
        };
        let mut groups: Vec<GroupSpec> = Vec::new();
        let mut of_agent = Vec::with_capacity(names.len());
        for (k, name) in names.iter().enumerate() {
            let obs_dim = spec.observation_spaces[k].width();
            let head = ActionHead::for_space(&spec.action_spaces[k])?;
            match groups.iter().position(|x| &x.name == name) {
                Some(i) => {
                    let x = &mut groups[i];
                    if x.obs_dim != obs_dim || x.head != head {
                        let first = &spec.agents[x.agents[0]];
                        return Err(group_error(
                            "",
                            format!(
                                "agents `{first}` and `{}` of group `{name}` have different spaces (observation \
                                 width {} vs {obs_dim}, action {:?} vs {head:?}); a group shares one actor, so put \
                                 them in different groups",
                                spec.agents[k], x.obs_dim, x.head
                            ),
                        ));
                    }
                    x.agents.push(k);
                    of_agent.push(i);
                }
                None => {
                    let actor = g.actor.get(name).cloned().unwrap_or_default();
                    of_agent.push(groups.len());
                    groups.push(GroupSpec {
                        name: name.clone(),
                        agents: vec![k],
                        obs_dim,
                        head,
                        hidden: actor.hidden.unwrap_or(cfg.actor_hidden),
                        lr: actor.lr.unwrap_or(cfg.actor_lr),
                    });
                }
            }
        }
        if let Some(unknown) = g.actor.keys().find(|n| !groups.iter().any(|x| &x.name == *n)) {
            let known: Vec<&str> = groups.iter().map(|x| x.name.as_str()).collect();
            return Err(group_error(
                &format!(".actor.{unknown}"),
                format!("there is no group `{unknown}` (the groups are: {})", known.join(", ")),
            ));
        }
        Ok(GroupPlan { groups, of_agent, roles: g.by != Grouping::PerAgent })
    }

    /// One group `shared` of `agents` agents with these spaces and actor settings (tests,
    /// benches, and envs whose agents all share an actor).
    pub fn single(agents: usize, obs_dim: usize, head: ActionHead, hidden: usize, lr: f64) -> Self {
        GroupPlan {
            groups: vec![GroupSpec { name: "shared".into(), agents: (0..agents).collect(), obs_dim, head, hidden, lr }],
            of_agent: vec![0; agents],
            roles: true,
        }
    }

    /// A line per group: its name, agents (by `names`), observation width and head; what a
    /// checkpoint's networks were built for, in messages.
    pub fn describe(&self, names: &[String]) -> String {
        self.groups
            .iter()
            .map(|g| {
                let agents: Vec<&str> = g.agents.iter().map(|k| names.get(*k).map_or("?", String::as_str)).collect();
                format!(
                    "group `{}`: agents [{}], observations of {}, {:?} actions",
                    g.name,
                    agents.join(", "),
                    g.obs_dim,
                    g.head
                )
            })
            .collect::<Vec<_>>()
            .join("; ")
    }

    /// Whether `other` has the same groups with the same agents and spaces (actor sizes and
    /// rates aside).
    pub fn same_spaces(&self, other: &GroupPlan) -> bool {
        self.of_agent == other.of_agent
            && self.groups.len() == other.groups.len()
            && self
                .groups
                .iter()
                .zip(&other.groups)
                .all(|(a, b)| a.name == b.name && a.agents == b.agents && a.obs_dim == b.obs_dim && a.head == b.head)
    }

    /// The widest observation of any group (the rollout's row stride).
    pub fn obs_stride(&self) -> usize {
        self.groups.iter().map(|g| g.obs_dim).max().unwrap_or(0)
    }

    /// The widest action of any group (the action buffers' stride).
    pub fn action_stride(&self) -> usize {
        self.groups.iter().map(|g| g.head.action_width()).max().unwrap_or(0)
    }

    /// The most action-mask flags of any group.
    pub fn mask_stride(&self) -> usize {
        self.groups.iter().map(|g| g.head.mask_width()).max().unwrap_or(0)
    }

    /// Agent slots N.
    pub fn agents(&self) -> usize {
        self.of_agent.len()
    }

    /// The critic's input layout for what the critic reads.
    pub fn critic_layout(&self, input: CriticInput) -> CriticLayout {
        CriticLayout::new(self, input)
    }
}

/// One group's columns of the critic input.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CriticBlock {
    /// First column of the observation.
    pub offset: usize,
    /// Observation width.
    pub obs_dim: usize,
    /// The group's head (its previous action's encoding follows the observation).
    pub head: ActionHead,
}

/// How an agent's observation (and previous action) is written into a critic input row (see
/// the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct CriticLayout {
    /// Columns of a row.
    pub width: usize,
    /// Per group, its block (all the same block when the groups look alike).
    pub blocks: Vec<CriticBlock>,
    /// First column of the group one-hot (None when the groups share one block).
    pub onehot: Option<usize>,
    /// What the critic reads.
    pub input: CriticInput,
}

impl CriticLayout {
    fn new(plan: &GroupPlan, input: CriticInput) -> Self {
        let block_width = |obs_dim: usize, head: ActionHead| match input {
            CriticInput::Observation => obs_dim,
            CriticInput::ObservationAndPreviousAction => obs_dim + head.outputs(),
        };
        let Some(first) = plan.groups.first() else {
            return CriticLayout { width: 0, blocks: Vec::new(), onehot: None, input };
        };
        if plan.groups.iter().all(|g| g.obs_dim == first.obs_dim && g.head == first.head) {
            // One block; roles alike in their spaces still get a one-hot to tell them apart.
            let block = CriticBlock { offset: 0, obs_dim: first.obs_dim, head: first.head };
            let width = block_width(first.obs_dim, first.head);
            let onehot = (plan.roles && plan.groups.len() > 1).then_some(width);
            return CriticLayout {
                width: width + if onehot.is_some() { plan.groups.len() } else { 0 },
                blocks: vec![block; plan.groups.len()],
                onehot,
                input,
            };
        }
        let mut offset = 0;
        let mut blocks = Vec::with_capacity(plan.groups.len());
        for g in &plan.groups {
            blocks.push(CriticBlock { offset, obs_dim: g.obs_dim, head: g.head });
            offset += block_width(g.obs_dim, g.head);
        }
        CriticLayout { width: offset + plan.groups.len(), blocks, onehot: Some(offset), input }
    }

    /// Writes the critic input row of an agent of `group` into `out` (`width` numbers): its
    /// observation and, if the critic reads it, its previous action in its life (zeros when it
    /// has none), in its group's block; zeros elsewhere; the group one-hot.
    pub fn write(&self, group: usize, obs: &[f32], prev_action: Option<&[f32]>, out: &mut [f32]) {
        let b = self.blocks[group];
        if let Some(o) = self.onehot {
            // Other groups' blocks (when apart) and the one-hot start from zero.
            if b.offset != 0 || self.blocks.iter().any(|x| x.offset != b.offset) {
                out.fill(0.0);
            } else {
                out[o..].fill(0.0);
            }
        }
        let d = b.obs_dim;
        out[b.offset..b.offset + d].copy_from_slice(&obs[..d]);
        if self.input == CriticInput::ObservationAndPreviousAction {
            let rest = &mut out[b.offset + d..b.offset + d + b.head.outputs()];
            rest.fill(0.0);
            if let Some(a) = prev_action {
                encode_action(b.head, &a[..b.head.action_width()], rest);
            }
        }
        if let Some(o) = self.onehot {
            out[o + group] = 1.0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use macrpo_env::Space;

    fn speaker_listener() -> EnvSpec {
        EnvSpec {
            name: "speaker_listener".into(),
            agents: vec!["speaker_0".into(), "listener_0".into()],
            observation_spaces: vec![Space::uniform_box(3, 0.0, 1.0), Space::uniform_box(11, -1.0, 1.0)],
            action_spaces: vec![Space::Discrete { n: 3 }, Space::Discrete { n: 5 }],
            groups: vec!["speaker".into(), "listener".into()],
            idle_steps: false,
        }
    }

    #[test]
    fn groups_follow_the_env_or_the_scenario() {
        let spec = speaker_listener();
        let mut cfg = AlgorithmConfig::default();
        cfg.groups.actor.insert("listener".into(), GroupActorConfig { hidden: Some(32), lr: Some(1e-3) });
        let plan = GroupPlan::resolve(&spec, &cfg).unwrap();
        assert_eq!(plan.of_agent, vec![0, 1]);
        assert_eq!((plan.groups[0].obs_dim, plan.groups[0].hidden), (3, 128));
        assert_eq!((plan.groups[1].obs_dim, plan.groups[1].hidden, plan.groups[1].lr), (11, 32, 1e-3));
        cfg.groups.by = Grouping::Shared;
        let err = GroupPlan::resolve(&spec, &cfg).unwrap_err().to_string();
        assert!(err.contains("agents `speaker_0` and `listener_0` of group `shared` have different spaces"), "{err}");
        cfg.groups.by = Grouping::Map;
        cfg.groups.map.insert("speaker_0".into(), "talker".into());
        let err = GroupPlan::resolve(&spec, &cfg).unwrap_err().to_string();
        assert!(err.contains("algorithm.groups.map") && err.contains("agent `listener_0`"), "{err}");
        cfg.groups.map.insert("listener_0".into(), "listener".into());
        cfg.groups.actor.insert("speaker".into(), GroupActorConfig::default());
        let err = GroupPlan::resolve(&spec, &cfg).unwrap_err().to_string();
        assert!(err.contains("algorithm.groups.actor.speaker") && err.contains("talker, listener"), "{err}");
    }

    #[test]
    fn different_groups_get_their_own_critic_columns() {
        let spec = speaker_listener();
        let plan = GroupPlan::resolve(&spec, &AlgorithmConfig::default()).unwrap();
        let layout = plan.critic_layout(CriticInput::ObservationAndPreviousAction);
        // speaker: 3 obs + 3 action one-hot at 0..6; listener: 11 + 5 at 6..22; one-hot 22..24.
        assert_eq!(layout.width, 24);
        let mut row = vec![9.0f32; 24];
        layout.write(1, &[1.0; 11], Some(&[4.0]), &mut row);
        let mut want = vec![0.0f32; 24];
        want[6..17].fill(1.0);
        want[17 + 4] = 1.0;
        want[23] = 1.0;
        assert_eq!(row, want);
        layout.write(0, &[2.0, 3.0, 4.0], None, &mut row);
        let mut want = vec![0.0f32; 24];
        want[..3].copy_from_slice(&[2.0, 3.0, 4.0]);
        want[22] = 1.0;
        assert_eq!(row, want);
    }

    #[test]
    fn per_agent_groups_of_alike_agents_keep_the_shared_critic_input() {
        let spec = EnvSpec {
            name: "nav".into(),
            agents: vec!["a".into(), "b".into()],
            observation_spaces: vec![Space::uniform_box(4, -1.0, 1.0); 2],
            action_spaces: vec![Space::Discrete { n: 5 }; 2],
            groups: Vec::new(),
            idle_steps: false,
        };
        let cfg = AlgorithmConfig {
            groups: GroupsConfig { by: Grouping::PerAgent, ..Default::default() },
            ..Default::default()
        };
        let plan = GroupPlan::resolve(&spec, &cfg).unwrap();
        assert_eq!(plan.groups.iter().map(|g| g.name.as_str()).collect::<Vec<_>>(), vec!["a", "b"]);
        let layout = plan.critic_layout(CriticInput::Observation);
        assert_eq!((layout.width, layout.onehot), (4, None));
        // The same agents as two roles (a map): one shared block, and a one-hot of the role.
        let mut cfg = cfg;
        cfg.groups.by = Grouping::Map;
        cfg.groups.map = [("a", "red"), ("b", "blue")].map(|(a, g)| (a.to_string(), g.to_string())).into();
        let layout = GroupPlan::resolve(&spec, &cfg).unwrap().critic_layout(CriticInput::Observation);
        assert_eq!((layout.width, layout.onehot), (6, Some(4)));
        let mut row = vec![9.0f32; 6];
        layout.write(1, &[1.0, 2.0, 3.0, 4.0], None, &mut row);
        assert_eq!(row, vec![1.0, 2.0, 3.0, 4.0, 0.0, 1.0]);
    }
}
