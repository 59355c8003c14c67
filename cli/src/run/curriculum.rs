//! The curriculum's rules on a run: the stage an iteration trains in, promotion, and which
//! evaluations count towards a stage's best (`checkpoints/best`, the plot and the summary).

use super::records::parse_metrics;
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

/// The best evaluation of each curriculum stage over a run's metrics rows, kept up to date one
/// row at a time, so that an iteration does not parse the whole table again (it grows with the
/// run: at 6,000 iterations that cost more than the iteration's own compute). Only evaluations
/// on a stage's own settings count ([`RowStage::own_settings`]): those made part of the way
/// through its ramp ran on settings between the previous stage's and its own, often easier
/// ones, and would keep a checkpoint of the ramp as the stage's best.
#[derive(Debug, Default)]
pub struct BestEvaluations {
    /// (stage, best mean, its iteration) of each stage seen, the first of equal means kept.
    stages: Vec<(usize, f64, usize)>,
    /// The stage of the newest evaluated row.
    newest_stage: Option<usize>,
    /// Where each row stands.
    tracker: StageTracker,
}

impl BestEvaluations {
    /// From metrics CSV text (header and rows) and the run's stages.
    pub fn of(records: &str, origin: &Path, tracker: StageTracker) -> Result<Self> {
        let mut best = Self { tracker, ..Self::default() };
        for row in parse_metrics(records.as_bytes(), origin)? {
            best.add(&row);
        }
        Ok(best)
    }

    /// Takes in the next row; rows without an evaluation, and those evaluated part of the way
    /// through their stage's ramp, change no best score.
    pub fn add(&mut self, row: &std::collections::BTreeMap<String, f64>) {
        let at = self.tracker.place(row);
        let col = |k: &str| row.get(k).copied().unwrap_or(f64::NAN);
        let evaluated = col("eval_episodes") > 0.0;
        if !evaluated {
            return;
        }
        self.newest_stage = Some(at.stage);
        let score = col("eval_mean");
        if !score.is_finite() || !at.own_settings {
            return;
        }
        let iteration = col("iteration") as usize;
        match self.stages.iter_mut().find(|(s, _, _)| *s == at.stage) {
            Some(entry) if score > entry.1 => *entry = (at.stage, score, iteration),
            Some(_) => {}
            None => self.stages.push((at.stage, score, iteration)),
        }
    }

    /// The best (mean, iteration) of the newest evaluated row's stage: what
    /// `checkpoints/best` holds.
    pub fn current(&self) -> Option<(f64, usize)> {
        let stage = self.newest_stage?;
        self.stages.iter().find(|(s, _, _)| *s == stage).map(|&(_, score, iteration)| (score, iteration))
    }
}

/// A run's learning curve in a few numbers (`macrpo summary`, the reports).
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    /// The last recorded iteration.
    pub iterations: usize,
    /// Env steps collected up to it.
    pub env_steps: f64,
    /// Iterations with an evaluation.
    pub evaluations: usize,
    /// The mean of the last (up to) 10 evaluations' means.
    pub recent_mean: f64,
    /// The best evaluation that `checkpoints/best` keeps, (mean, iteration): the newest stage's,
    /// from its ramp's end on.
    pub best: Option<(f64, usize)>,
    /// The newest evaluation's mean.
    pub last: f64,
    /// The sum of the iterations' rollout, advantage, update and evaluation times, in minutes
    /// (checkpoint writes and start-up excluded).
    pub compute_minutes: f64,
}

impl Summary {
    /// The summary of the run in `run_dir` (its `metrics.csv` and scenario).
    pub fn of_run(run_dir: &Path) -> Result<Self> {
        let path = run_dir.join(super::METRICS_FILE);
        let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
        let rows = parse_metrics(text.as_bytes(), &path)?;
        let mut best = BestEvaluations { tracker: StageTracker::of_run(run_dir)?, ..BestEvaluations::default() };
        let mut means = Vec::new();
        let mut compute_s = 0.0;
        for row in &rows {
            best.add(row);
            let col = |k: &str| row.get(k).copied().filter(|v| v.is_finite()).unwrap_or(0.0);
            if col("eval_episodes") > 0.0 {
                means.push(row.get("eval_mean").copied().unwrap_or(f64::NAN));
            }
            compute_s += col("rollout_s") + col("advantage_s") + col("update_s") + col("eval_s");
        }
        let (Some(&last), Some(last_row)) = (means.last(), rows.last()) else {
            bail!("{}: no evaluated iteration", path.display());
        };
        let recent = &means[means.len().saturating_sub(10)..];
        Ok(Summary {
            iterations: last_row.get("iteration").copied().unwrap_or(0.0) as usize,
            env_steps: last_row.get("env_steps").copied().unwrap_or(f64::NAN),
            evaluations: means.len(),
            recent_mean: recent.iter().sum::<f64>() / recent.len() as f64,
            best: best.current(),
            last,
            compute_minutes: compute_s / 60.0,
        })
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
        for (k, stage) in self.scenario.curriculum.iter().enumerate() {
            if stage.set.is_empty() {
                continue;
            }
            let state = CurriculumState { stage: k, ..Default::default() };
            let label = self.label(&state);
            let staged = self.settings(&state, usize::MAX)?;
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
        }
        Ok(())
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn best_evaluations_follow_the_newest_stage_row_by_row() {
        // Hand-made rows: iteration, eval_episodes, eval_mean, stage.
        let text = "iteration,eval_episodes,eval_mean,stage\n\
                    1,4,-10,0\n2,0,,0\n3,4,-5,0\n4,4,-5,0\n5,4,-20,1\n6,4,NaN,1\n7,0,,1\n";
        let best = BestEvaluations::of(text, Path::new("metrics.csv"), StageTracker::default()).unwrap();
        // Stage 1 is the newest evaluated one: its best is iteration 5, not stage 0's -5.
        assert_eq!(best.current(), Some((-20.0, 5)));
        let mut best =
            BestEvaluations::of(&text[..text.find("5,4").unwrap()], Path::new("m"), StageTracker::default()).unwrap();
        // The first of equal means wins.
        assert_eq!(best.current(), Some((-5.0, 3)));
        let row = |it: f64, n: f64, mean: f64, stage: f64| {
            std::collections::BTreeMap::from([
                ("iteration".to_string(), it),
                ("eval_episodes".to_string(), n),
                ("eval_mean".to_string(), mean),
                ("stage".to_string(), stage),
            ])
        };
        best.add(&row(5.0, 0.0, f64::NAN, 0.0));
        assert_eq!(best.current(), Some((-5.0, 3)), "a row without evaluation changes nothing");
        best.add(&row(6.0, 4.0, -4.0, 0.0));
        assert_eq!(best.current(), Some((-4.0, 6)));
        assert_eq!(
            BestEvaluations::of("iteration,eval_episodes\n1,0\n", Path::new("m"), StageTracker::default())
                .unwrap()
                .current(),
            None
        );
    }

    /// A stage that ramps over 3 iterations, entered after iteration 2, trains iterations 3 and
    /// 4 at 1/3 and 2/3 of the way and 5 on at its own settings (`Stage::ramp_fraction`): only
    /// evaluations from 5 on can be its best, however high the ramp's; until then the stage
    /// has none.
    #[test]
    fn evaluations_in_a_ramp_are_not_a_stages_best() {
        let text = "iteration,eval_episodes,eval_mean,stage\n\
                    1,4,-10,0\n2,4,-8,0\n3,4,-1,1\n4,4,-2,1\n";
        let best = BestEvaluations::of(text, Path::new("m"), StageTracker::new(&[0, 3])).unwrap();
        assert_eq!(best.current(), None, "the newest stage has no evaluation at its own settings yet");
        let text = format!("{text}5,4,-6,1\n6,4,-7,1\n7,0,,1\n8,4,-5,1\n");
        assert_eq!(
            BestEvaluations::of(&text, Path::new("m"), StageTracker::new(&[0, 3])).unwrap().current(),
            Some((-5.0, 8))
        );
        // Without the ramp the ramp's -1 would be the stage's best.
        assert_eq!(
            BestEvaluations::of(&text, Path::new("m"), StageTracker::new(&[0, 0])).unwrap().current(),
            Some((-1.0, 3))
        );
    }

    /// Twelve iterations, hand-made: a stage ramped over 3 iterations entered at iteration 7
    /// scores its own settings from 9 on, so the ramp's -1 at 7 is not its best; the mean of
    /// the last 10 evaluations skips the unevaluated iteration 10.
    #[test]
    fn a_summary_takes_the_best_of_the_newest_stage_past_its_ramp() {
        let dir = tempfile::tempdir().unwrap();
        let mut text =
            String::from("iteration,env_steps,eval_episodes,eval_mean,stage,rollout_s,advantage_s,update_s,eval_s\n");
        let means = [-30.0, -20.0, -25.0, -22.0, -21.0, -24.0, -1.0, -3.0, -9.0, f64::NAN, -8.0, -12.0];
        for (k, mean) in means.iter().enumerate() {
            let (it, stage) = (k + 1, usize::from(k + 1 >= 7));
            let (n, m) = if mean.is_nan() { (0, String::new()) } else { (4, mean.to_string()) };
            text += &format!("{it},{},{n},{m},{stage},1.5,0.5,3,1\n", it * 100);
        }
        std::fs::write(dir.path().join("metrics.csv"), &text).unwrap();
        std::fs::write(
            dir.path().join("scenario.toml"),
            "[env]\nkind = \"navigation\"\n[[curriculum]]\nname = \"a\"\npromote = { after_iterations = 6 }\n\
             [[curriculum]]\nname = \"b\"\nramp_iterations = 3\n",
        )
        .unwrap();
        let s = Summary::of_run(dir.path()).unwrap();
        assert_eq!((s.iterations, s.env_steps, s.evaluations), (12, 1200.0, 11));
        // The last 10 evaluations: iterations 2-9, 11 and 12.
        let recent = (-20.0 - 25.0 - 22.0 - 21.0 - 24.0 - 1.0 - 3.0 - 9.0 - 8.0 - 12.0) / 10.0;
        assert!((s.recent_mean - recent).abs() < 1e-12, "{}", s.recent_mean);
        assert_eq!(s.best, Some((-8.0, 11)));
        assert_eq!(s.last, -12.0);
        assert!((s.compute_minutes - 12.0 * 6.0 / 60.0).abs() < 1e-12);
        // Without the ramp the stage's best would be the -1 of iteration 7.
        std::fs::write(dir.path().join("scenario.toml"), "[env]\nkind = \"navigation\"\n").unwrap();
        assert_eq!(Summary::of_run(dir.path()).unwrap().best, Some((-1.0, 7)));
    }
}
