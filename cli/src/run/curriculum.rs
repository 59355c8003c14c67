//! The curriculum's rules on a run: the stage an iteration trains in, promotion, and which
//! evaluations count towards a stage's best (`checkpoints/best`, the plot and the summary).

use crate::scenario::{self, Scenario};
use anyhow::{Context, Result, bail};
use macrpo_core::checkpoint::CurriculumState;
use macrpo_core::groups::GroupPlan;
use macrpo_core::{IterationReport, Trainer};
use std::path::Path;

/// Where one `metrics.csv` row stands in the run's curriculum.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RowStage {
    /// The row's stage (0 for rows of runs from before the `stage` column).
    pub stage: usize,
    /// The iteration of the stage's first row.
    pub first_iteration: usize,
    /// The first row of a stage after the first.
    pub starts_stage: bool,
    /// The row trained on its stage's own settings (its ramp, if any, is over): only such
    /// evaluations count towards the stage's best.
    pub own_settings: bool,
    /// The first row of a ramped stage on its own settings.
    pub ends_ramp: bool,
}

/// Places a run's `metrics.csv` rows in its curriculum, one row at a time in order: the one
/// rule of which evaluations score a stage's own settings, used by `checkpoints/best`, the
/// plot's stage marks and `macrpo summary`.
#[derive(Debug, Default, Clone)]
pub struct StageTracker {
    /// Each stage's ramp, in iterations, by stage index (none: no ramps).
    ramps: Vec<usize>,
    /// (stage, the iteration of its first row) of each stage seen.
    first_rows: Vec<(usize, usize)>,
}

impl StageTracker {
    /// A tracker for stages ramped over `ramps[k]` iterations ([`Stage::ramp_iterations`],
    /// 0: not ramped).
    ///
    /// [`Stage::ramp_iterations`]: crate::scenario::Stage::ramp_iterations
    pub fn new(ramps: &[usize]) -> Self {
        Self { ramps: ramps.to_vec(), first_rows: Vec::new() }
    }

    /// A tracker of the stages of scenario `s`.
    pub fn of_scenario(s: &Scenario) -> Self {
        Self::new(&s.curriculum.iter().map(|stage| stage.ramp_iterations).collect::<Vec<_>>())
    }

    /// A tracker of a run directory's resolved scenario; one of no stages for a directory
    /// without `scenario.toml` (a bare `metrics.csv`).
    pub fn of_run(run_dir: &Path) -> Result<Self> {
        if !run_dir.join("scenario.toml").is_file() {
            return Ok(Self::default());
        }
        let (s, _) = super::RunDir::open(run_dir)?.scenario()?;
        Ok(Self::of_scenario(&s))
    }

    /// Takes in the next row.
    pub fn place(&mut self, row: &std::collections::BTreeMap<String, f64>) -> RowStage {
        let col = |k: &str| row.get(k).copied().unwrap_or(f64::NAN);
        // A row without a `stage` value is in stage 0.
        let stage = Some(col("stage")).filter(|v| v.is_finite()).unwrap_or(0.0) as usize;
        let iteration = col("iteration") as usize;
        let (first_iteration, starts_stage) = match self.first_rows.iter().find(|(s, _)| *s == stage) {
            Some(&(_, first)) => (first, false),
            None => {
                let later = !self.first_rows.is_empty();
                self.first_rows.push((stage, iteration));
                (iteration, later)
            }
        };
        // A stage entered after iteration `first - 1` trains iteration i at `Stage::ramp_fraction`
        // (i - first + 1) / ramp: its own settings from i = first - 1 + ramp on.
        let ramp = self.ramps.get(stage).copied().unwrap_or(0);
        let own_from = scenario::first_iteration_on_own_settings(first_iteration, ramp);
        RowStage {
            stage,
            first_iteration,
            starts_stage,
            own_settings: iteration >= own_from,
            ends_ramp: ramp > 0 && iteration == own_from,
        }
    }
}

/// A scenario's curriculum rules applied to a run's position in it ([`CurriculumState`], kept
/// in the checkpoints).
#[derive(Debug)]
pub struct Curriculum<'a> {
    /// The scenario whose `[[curriculum]]` stages these are.
    pub scenario: &'a Scenario,
    /// The file the stages' errors name.
    pub file: &'a Path,
}

impl Curriculum<'_> {
    /// "stage 2/3 comfort" (empty with no curriculum).
    pub fn label(&self, state: &CurriculumState) -> String {
        match self.scenario.curriculum.get(state.stage) {
            Some(st) => format!("stage {}/{} {}", state.stage + 1, self.scenario.curriculum.len(), st.name),
            None => String::new(),
        }
    }

    /// The scenario training iteration `iteration` (counted from 1) runs in, the run being at
    /// `state`: its stage's settings, part of the way through the stage's ramp.
    pub fn settings(&self, state: &CurriculumState, iteration: usize) -> Result<Scenario> {
        let Some(stage) = self.scenario.curriculum.get(state.stage) else {
            return Ok(self.scenario.clone());
        };
        let fraction = stage.ramp_fraction(state.since_iteration, iteration);
        Ok(scenario::ramped_stage_scenario(self.file, self.scenario, state.stage, fraction)?)
    }

    /// Whether the settings of iteration `iteration + 1` differ from those of `iteration`
    /// (the stage is ramping its values).
    pub fn ramps_after(&self, state: &CurriculumState, iteration: usize) -> bool {
        self.scenario
            .curriculum
            .get(state.stage)
            .is_some_and(|stage| stage.ramp_fraction(state.since_iteration, iteration) < 1.0)
    }

    /// Gives `trainer` the envs of the iteration it trains next, in its current stage.
    pub fn enter(&self, trainer: &mut Trainer) -> Result<()> {
        if self.scenario.curriculum.is_empty() {
            return Ok(());
        }
        let staged = self.settings(&trainer.curriculum, trainer.iteration + 1)?;
        let make = staged.env_factory()?;
        trainer
            .replace_envs(&*make)
            .with_context(|| format!("entering curriculum {}", self.label(&trainer.curriculum)))?;
        Ok(())
    }

    /// Checks every stage before training: its settings parse (the scenario parser already
    /// did, naming the stage) and its env has the agents, groups and spaces of the run's, so
    /// that no stage fails hours into a run. Builds one env per stage that changes env
    /// settings.
    pub fn check_stages(&self, run: &macrpo_env::EnvSpec, plan: &GroupPlan) -> Result<()> {
        scenario::each_stage_scenario(self.file, self.scenario, |k, staged| {
            if self.scenario.curriculum[k].set.is_empty() {
                return Ok(());
            }
            let label = self.label(&CurriculumState { stage: k, ..Default::default() });
            let env = staged.env_factory()?(0).with_context(|| format!("checking curriculum {label}"))?;
            let spec = env.spec();
            let staged_plan = GroupPlan::resolve(spec, &self.scenario.algorithm)?;
            if spec.agents != run.agents || staged_plan != *plan {
                bail!(
                    "{}: curriculum {label} changes the agents or spaces of env `{}`: it has {}, the run {}",
                    self.file.display(),
                    run.name,
                    staged_plan.describe(&spec.agents),
                    plan.describe(&run.agents)
                );
            }
            Ok(())
        })
    }

    /// Records an iteration's evaluation; true when the stage's promotion rule says to move on
    /// (then `state` already points at the next stage).
    pub fn after_iteration(&self, state: &mut CurriculumState, report: &IterationReport, iteration: usize) -> bool {
        let s = self.scenario;
        let Some(rule) = s.curriculum.get(state.stage).and_then(|st| st.promote.as_ref()) else {
            return false;
        };
        if state.stage + 1 >= s.curriculum.len() {
            return false;
        }
        if let Some(eval) = &report.eval
            && !rule.metric.is_empty()
        {
            let v = if rule.metric == "score" { eval.mean } else { eval.metric(&rule.metric).unwrap_or(f64::NAN) };
            state.recent.push(v);
            let keep = rule.window.max(1);
            if state.recent.len() > keep {
                state.recent.drain(..state.recent.len() - keep);
            }
        }
        let by_time = rule.after_iterations > 0 && iteration - state.since_iteration >= rule.after_iterations;
        let by_metric = !rule.metric.is_empty()
            && state.recent.len() >= rule.window
            && state
                .recent
                .iter()
                .all(|v| rule.at_least.is_none_or(|lo| *v >= lo) && rule.at_most.is_none_or(|hi| *v <= hi));
        if by_time || by_metric {
            state.stage += 1;
            state.since_iteration = iteration;
            state.recent.clear();
            state.label = self.label(state);
            return true;
        }
        false
    }
}
