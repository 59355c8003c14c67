//! Trained policies loaded back from checkpoints, and the evaluations that compare them
//! (baselines, the untrained policy).

use super::{curriculum::Curriculum, dir::RunDir, training::trainer_for};
use crate::scenario::{self, Scenario};
use anyhow::{Context, Result, bail};
use macrpo_core::checkpoint::{self, CurriculumState};
use macrpo_core::groups::GroupPlan;
use macrpo_core::ppo::Learner;
use macrpo_core::{EvalPolicy, EvalReport, Trainer};
use macrpo_env::MultiAgentEnv;
use std::path::{Path, PathBuf};

/// `scenario`'s evaluation with its env driven by the env kind's baseline controller `name`
/// (`macrpo eval --baseline`, e.g. SUMO's `fixed-time`): the same evaluation envs and seeds as
/// training's evaluation, a random policy whose actions the controller ignores.
pub fn evaluate_baseline(scenario: &Scenario, name: &str, episodes: usize) -> Result<EvalReport> {
    let mut s = scenario.clone();
    s.env = s.env.with_baseline(name).map_err(anyhow::Error::msg)?;
    let make = s.env_factory()?;
    let mut envs = macrpo_core::trainer::eval_envs(&s.run, &*make)?;
    Ok(macrpo_core::trainer::evaluate_random(&mut envs, &s.algorithm, episodes, s.run.seed)?)
}

/// `scenario`'s untrained policy (the networks a new run of it starts from) played on `envs`
/// (its evaluation envs) from the seeds training evaluates on: what `macrpo eval --untrained`
/// compares a trained policy with.
pub fn evaluate_untrained(
    scenario: &Scenario,
    envs: &mut macrpo_env::VecEnv,
    episodes: usize,
    policy: EvalPolicy,
) -> Result<EvalReport> {
    let plan = GroupPlan::resolve(envs.spec(), &scenario.algorithm)?;
    let (learner, _) = macrpo_core::trainer::untrained_learner(&scenario.algorithm, &scenario.run, &plan)?;
    Ok(macrpo_core::trainer::evaluate(envs, &learner, episodes, policy, scenario.run.seed)?)
}

/// A trained policy loaded from a checkpoint alone: the learner, rebuilt from the shapes the
/// checkpoint stores, and the settings of the curriculum stage it was saved in. No env is built
/// until one is asked for.
#[derive(Debug)]
pub struct LoadedRun {
    /// The networks.
    pub learner: Learner,
    /// The checkpoint's scenario in its curriculum stage's settings (paths relative to the run
    /// directory).
    pub scenario: Scenario,
    /// The checkpoint file.
    pub checkpoint: PathBuf,
    /// Iterations the checkpoint had completed.
    pub iteration: usize,
    /// Its curriculum position.
    pub curriculum: CurriculumState,
    /// The env's agent names the networks were trained for, in slot order.
    pub agents: Vec<String>,
}

impl LoadedRun {
    /// The run's evaluation envs (as many as training evaluates on).
    pub fn eval_envs(&self) -> Result<macrpo_env::VecEnv> {
        let make = self.scenario.env_factory()?;
        let envs = macrpo_core::trainer::eval_envs(&self.scenario.run, &*make)?;
        self.check(envs.spec())?;
        Ok(envs)
    }

    /// Plays `episodes` with the env driven by baseline `name` (`macrpo eval RUN --baseline`)
    /// where it takes over, the trained policy everywhere else: a baseline of one group (SUMO's
    /// `sumo-driver` drives the vehicles) leaves the other groups (the signals) to the policy.
    /// Same seeds as [`LoadedRun::evaluate`].
    pub fn evaluate_baseline(&self, name: &str, episodes: usize, policy: EvalPolicy) -> Result<EvalReport> {
        let mut s = self.scenario.clone();
        s.env = s.env.with_baseline(name).map_err(anyhow::Error::msg)?;
        let make = s.env_factory()?;
        let mut envs = macrpo_core::trainer::eval_envs(&s.run, &*make)?;
        self.check(envs.spec())?;
        Ok(macrpo_core::trainer::evaluate(&mut envs, &self.learner, episodes, policy, s.run.seed)?)
    }

    /// Plays `episodes` on `envs` (from [`LoadedRun::eval_envs`]), from the seeds training
    /// evaluates on.
    pub fn evaluate(&self, envs: &mut macrpo_env::VecEnv, episodes: usize, policy: EvalPolicy) -> Result<EvalReport> {
        Ok(macrpo_core::trainer::evaluate(envs, &self.learner, episodes, policy, self.scenario.run.seed)?)
    }

    /// The run's first evaluation env.
    pub fn env(&self) -> Result<Box<dyn MultiAgentEnv>> {
        let make = self.scenario.env_factory()?;
        let env = make(self.scenario.run.envs)?;
        self.check(env.spec())?;
        Ok(env)
    }

    /// The env has the agents, groups and spaces the networks were trained for.
    fn check(&self, spec: &macrpo_env::EnvSpec) -> Result<()> {
        let now = GroupPlan::resolve(spec, &self.scenario.algorithm)?;
        let trained = &self.learner.plan;
        if !now.same_spaces(trained) || spec.num_agents() != self.agents.len() || spec.agents != self.agents {
            bail!(
                "{} was trained for {}; env `{}` now has {}",
                self.checkpoint.display(),
                trained.describe(&self.agents),
                spec.name,
                now.describe(&spec.agents)
            );
        }
        Ok(())
    }
}

/// The checkpoint file `target` names: itself, or a run directory's newest checkpoint.
pub fn checkpoint_of(target: &Path) -> Result<PathBuf> {
    if target.is_dir() {
        RunDir::open(target)?.latest_checkpoint()?.with_context(|| format!("{} has no checkpoint", target.display()))
    } else {
        Ok(target.to_path_buf())
    }
}

/// The name a checkpoint's embedded scenario goes by in messages (`iter-N.safetensors
/// (embedded scenario)`), and the directory its relative paths are relative to: the run
/// directory the checkpoint is in (`DIR/checkpoints/iter-N.safetensors` belongs to `DIR`), else
/// the checkpoint's directory.
fn embedded_origin(ckpt: &Path) -> (PathBuf, PathBuf) {
    let absolute = std::path::absolute(ckpt).unwrap_or_else(|_| ckpt.to_path_buf());
    let parent = absolute.parent().unwrap_or_else(|| Path::new("."));
    let run_dir = match parent.parent() {
        Some(dir) if parent.file_name().is_some_and(|n| n == "checkpoints") && dir.join("scenario.toml").is_file() => {
            dir
        }
        _ => parent,
    };
    let origin = ckpt.with_file_name(format!(
        "{} (embedded scenario)",
        ckpt.file_name().and_then(|n| n.to_str()).unwrap_or("checkpoint")
    ));
    (origin, run_dir.to_path_buf())
}

/// The scenario a checkpoint was trained with, `overrides` (`--set`) applied, in the settings
/// of the curriculum stage it is in.
pub fn checkpoint_scenario(ckpt: &Path, loaded: &checkpoint::Loaded, overrides: &[String]) -> Result<Scenario> {
    let (origin, run_dir) = embedded_origin(ckpt);
    let text = scenario::upgrade_resolved(&loaded.meta.scenario);
    let (s, _) = scenario::apply_overrides_relative_to(&origin, &run_dir, &text, overrides)?;
    // The settings of the iteration a resumed run trains next.
    Curriculum { scenario: &s, file: &origin }.settings(&loaded.meta.curriculum, loaded.meta.iteration + 1)
}

/// A trainer of `s` (from [`checkpoint_scenario`]) in the checkpoint's state: weights, Adam
/// moments and steps, iteration, RNG and curriculum position; what a resumed run would go on
/// from (`macrpo bench --from`).
pub fn restored_trainer(s: &Scenario, loaded: &checkpoint::Loaded) -> Result<Trainer> {
    let mut trainer = trainer_for(s)?;
    trainer.restore(loaded).with_context(|| format!("restoring {}", loaded.path().display()))?;
    Ok(trainer)
}

/// Loads the policy of a checkpoint file or of a run directory's newest checkpoint. The
/// embedded scenario's paths are relative to the run directory the checkpoint is in
/// (`DIR/checkpoints/iter-N.safetensors` belongs to `DIR`), else to the checkpoint's directory.
pub fn load_run(target: &Path) -> Result<LoadedRun> {
    let ckpt = checkpoint_of(target)?;
    let loaded = checkpoint::load(&ckpt)?;
    let (origin, run_dir) = embedded_origin(&ckpt);
    let s = scenario::parse_relative_to(&origin, &run_dir, &scenario::upgrade_resolved(&loaded.meta.scenario))?;
    // Evaluate and record in the env settings of the curriculum stage the checkpoint is in, at
    // the point of its ramp the run would train next (as a resumed run would).
    let staged =
        Curriculum { scenario: &s, file: &origin }.settings(&loaded.meta.curriculum, loaded.meta.iteration + 1)?;
    let (plan, agents) = match checkpoint::stored_plan(&loaded, &s.algorithm)? {
        Some(plan) => {
            let mut agents = vec![String::new(); plan.agents()];
            for g in &loaded.meta.groups {
                for (slot, name) in plan
                    .groups
                    .iter()
                    .find(|p| p.name == g.name)
                    .map_or(&[][..], |p| &p.agents[..])
                    .iter()
                    .zip(&g.agents)
                {
                    agents[*slot] = name.clone();
                }
            }
            (plan, agents)
        }
        // Format 1 stored no shapes: they are the env's, as they were when it was trained.
        None => {
            let env = staged.env_factory()?(staged.run.envs)?;
            (GroupPlan::resolve(env.spec(), &s.algorithm)?, env.spec().agents.clone())
        }
    };
    let learner = checkpoint::load_learner(&loaded, &s.algorithm, s.run.tensor_threads, &plan)?;
    Ok(LoadedRun {
        learner,
        scenario: staged,
        checkpoint: ckpt,
        iteration: loaded.meta.iteration,
        curriculum: loaded.meta.curriculum.clone(),
        agents,
    })
}
