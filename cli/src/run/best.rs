//! Which evaluation `checkpoints/best` keeps (by the score or an env metric the scenario's
//! `[output]` names, per curriculum stage) and a run's learning curve in a few numbers.

use super::curriculum::StageTracker;
use super::records::{parse_eval_metrics, parse_metrics, read_eval_metrics};
use crate::scenario::{BestDirection, OutputConfig, SCORE};
use anyhow::{Context, Result, bail};
use std::path::Path;

/// What the best evaluation is chosen by (`output.best_metric`, `output.best_direction`).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct BestRule {
    /// None: the score (`eval_mean`); else an env metric as `eval_metrics.csv` names it.
    pub metric: Option<String>,
    /// Lower values are better.
    pub lower: bool,
}

impl BestRule {
    /// The rule a scenario's `[output]` sets.
    pub fn of(output: &OutputConfig) -> Self {
        let metric = Some(output.best_metric.clone()).filter(|m| m != SCORE);
        BestRule { metric, lower: output.best_direction == Some(BestDirection::Lower) }
    }

    /// "score", or "mean_delay_s (lower is better)".
    pub fn label(&self) -> String {
        match &self.metric {
            None => SCORE.to_string(),
            Some(m) => format!("{m} ({} is better)", if self.lower { "lower" } else { "higher" }),
        }
    }

    /// Whether `value` beats `than`.
    fn beats(&self, value: f64, than: f64) -> bool {
        if self.lower { value < than } else { value > than }
    }
}

/// The best evaluation of each curriculum stage over a run's metrics rows (and its env
/// metrics, when the rule names one), kept up to date one row at a time, so that an iteration
/// does not parse the whole table again (it grows with the run: at 6,000 iterations that cost
/// more than the iteration's own compute). Only evaluations on a stage's own settings count
/// ([`RowStage::own_settings`]): those made part of the way through its ramp ran on settings
/// between the previous stage's and its own, often easier ones, and would keep a checkpoint of
/// the ramp as the stage's best. An evaluation with a gridlock (its env metric `gridlock` above
/// 0) never counts: it ended early, so its delay and score cover less of the episode.
#[derive(Debug, Default)]
pub struct BestEvaluations {
    /// (stage, best value, its iteration) of each stage seen, the first of equal values kept.
    stages: Vec<(usize, f64, usize)>,
    /// The stage of the newest evaluated row.
    newest_stage: Option<usize>,
    /// Where each row stands.
    tracker: StageTracker,
    /// What "best" is by.
    rule: BestRule,
}

impl BestEvaluations {
    /// From metrics CSV text (header and rows), the env's evaluation metrics by iteration
    /// ([`eval_metrics_of`]), the run's stages and the rule.
    pub fn of(records: &str, origin: &Path, eval: &EvalMetrics, tracker: StageTracker, rule: BestRule) -> Result<Self> {
        let mut best = Self { tracker, rule, ..Self::default() };
        for row in parse_metrics(records.as_bytes(), origin)? {
            let iteration = row.get("iteration").copied().unwrap_or(f64::NAN) as usize;
            best.add(&row, eval.get(&iteration))?;
        }
        Ok(best)
    }

    /// Takes in the next row and that iteration's env evaluation metrics; rows without an
    /// evaluation, those evaluated part of the way through their stage's ramp, and those with
    /// a gridlock change no best value. An evaluation without the rule's metric is an error
    /// naming `output.best_metric` and the metrics there are.
    pub fn add(
        &mut self,
        row: &std::collections::BTreeMap<String, f64>,
        eval: Option<&std::collections::BTreeMap<String, f64>>,
    ) -> Result<()> {
        let at = self.tracker.place(row);
        let col = |k: &str| row.get(k).copied().unwrap_or(f64::NAN);
        let evaluated = col("eval_episodes") > 0.0;
        if !evaluated {
            return Ok(());
        }
        self.newest_stage = Some(at.stage);
        let value = match &self.rule.metric {
            None => col("eval_mean"),
            Some(m) => match eval.and_then(|e| e.get(m)) {
                Some(&v) => v,
                None => {
                    let there: Vec<&str> = eval.into_iter().flat_map(|e| e.keys().map(String::as_str)).collect();
                    bail!(
                        "`output.best_metric`: the evaluation of iteration {} has no metric `{m}`; its metrics are: {}",
                        col("iteration"),
                        if there.is_empty() { "none".to_string() } else { there.join(", ") }
                    );
                }
            },
        };
        let gridlock = eval.and_then(|e| e.get("gridlock")).is_some_and(|&g| g > 0.0);
        if !value.is_finite() || !at.own_settings || gridlock {
            return Ok(());
        }
        let iteration = col("iteration") as usize;
        let rule = &self.rule;
        match self.stages.iter_mut().find(|(s, _, _)| *s == at.stage) {
            Some(entry) if rule.beats(value, entry.1) => *entry = (at.stage, value, iteration),
            Some(_) => {}
            None => self.stages.push((at.stage, value, iteration)),
        }
        Ok(())
    }

    /// The best (value, iteration) of the newest evaluated row's stage: what
    /// `checkpoints/best` holds.
    pub fn current(&self) -> Option<(f64, usize)> {
        let stage = self.newest_stage?;
        self.stages.iter().find(|(s, _, _)| *s == stage).map(|&(_, value, iteration)| (value, iteration))
    }

    /// What "best" is by.
    pub fn rule(&self) -> &BestRule {
        &self.rule
    }
}

/// The env's evaluation metrics of a run by iteration: iteration -> {metric: mean}.
pub type EvalMetrics = std::collections::BTreeMap<usize, std::collections::BTreeMap<String, f64>>;

/// `eval_metrics.csv` text (`iteration,name,mean,episodes`) by iteration; `origin` names it in
/// errors.
pub fn eval_metrics_of(text: &str, origin: &Path) -> Result<EvalMetrics> {
    let mut out = EvalMetrics::new();
    for (iteration, name, mean, _episodes) in parse_eval_metrics(text.as_bytes(), origin)? {
        out.entry(iteration).or_default().insert(name, mean);
    }
    Ok(out)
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
    /// The best evaluation that `checkpoints/best` keeps, (value of `best_by`, iteration): the
    /// newest stage's, from its ramp's end on.
    pub best: Option<(f64, usize)>,
    /// What `best` is the best by ([`BestRule::label`]).
    pub best_by: String,
    /// The newest evaluation's mean.
    pub last: f64,
    /// The sum of the iterations' rollout, advantage, update and evaluation times, in minutes
    /// (checkpoint writes and start-up excluded).
    pub compute_minutes: f64,
}

impl Summary {
    /// The summary of the run in `run_dir` (its `metrics.csv`, `eval_metrics.csv` and scenario).
    pub fn of_run(run_dir: &Path) -> Result<Self> {
        let path = run_dir.join(super::METRICS_FILE);
        let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
        let rows = parse_metrics(text.as_bytes(), &path)?;
        let eval_path = run_dir.join(super::EVAL_METRICS_FILE);
        let mut eval = EvalMetrics::new();
        for (iteration, name, mean, _episodes) in read_eval_metrics(&eval_path)? {
            eval.entry(iteration).or_default().insert(name, mean);
        }
        let rule = if run_dir.join("scenario.toml").is_file() {
            BestRule::of(&super::RunDir::open(run_dir)?.scenario()?.0.output)
        } else {
            BestRule::default()
        };
        let mut best = BestEvaluations { tracker: StageTracker::of_run(run_dir)?, rule, ..BestEvaluations::default() };
        let mut means = Vec::new();
        let mut compute_s = 0.0;
        for row in &rows {
            let iteration = row.get("iteration").copied().unwrap_or(f64::NAN) as usize;
            best.add(row, eval.get(&iteration))?;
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
            best_by: best.rule().label(),
            last,
            compute_minutes: compute_s / 60.0,
        })
    }
}
#[cfg(test)]
mod tests {
    use super::*;

    fn score() -> BestRule {
        BestRule::default()
    }

    #[test]
    fn best_evaluations_follow_the_newest_stage_row_by_row() {
        // Hand-made rows: iteration, eval_episodes, eval_mean, stage.
        let text = "iteration,eval_episodes,eval_mean,stage\n\
                    1,4,-10,0\n2,0,,0\n3,4,-5,0\n4,4,-5,0\n5,4,-20,1\n6,4,NaN,1\n7,0,,1\n";
        let none = EvalMetrics::new();
        let best = BestEvaluations::of(
            text,
            Path::new("metrics.csv"),
            &EvalMetrics::new(),
            StageTracker::default(),
            BestRule::default(),
        )
        .unwrap();
        // Stage 1 is the newest evaluated one: its best is iteration 5, not stage 0's -5.
        assert_eq!(best.current(), Some((-20.0, 5)));
        let mut best = BestEvaluations::of(
            &text[..text.find("5,4").unwrap()],
            Path::new("m"),
            &none,
            StageTracker::default(),
            score(),
        )
        .unwrap();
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
        best.add(&row(5.0, 0.0, f64::NAN, 0.0), None).unwrap();
        assert_eq!(best.current(), Some((-5.0, 3)), "a row without evaluation changes nothing");
        best.add(&row(6.0, 4.0, -4.0, 0.0), None).unwrap();
        assert_eq!(best.current(), Some((-4.0, 6)));
        assert_eq!(
            BestEvaluations::of(
                "iteration,eval_episodes\n1,0\n",
                Path::new("m"),
                &none,
                StageTracker::default(),
                score()
            )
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
        let best = BestEvaluations::of(text, Path::new("m"), &EvalMetrics::new(), StageTracker::new(&[0, 3]), score())
            .unwrap();
        assert_eq!(best.current(), None, "the newest stage has no evaluation at its own settings yet");
        let text = format!("{text}5,4,-6,1\n6,4,-7,1\n7,0,,1\n8,4,-5,1\n");
        assert_eq!(
            BestEvaluations::of(&text, Path::new("m"), &EvalMetrics::new(), StageTracker::new(&[0, 3]), score())
                .unwrap()
                .current(),
            Some((-5.0, 8))
        );
        // Without the ramp the ramp's -1 would be the stage's best.
        assert_eq!(
            BestEvaluations::of(&text, Path::new("m"), &EvalMetrics::new(), StageTracker::new(&[0, 0]), score())
                .unwrap()
                .current(),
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

    /// Best by an env metric, lower better, from hand-made `eval_metrics.csv` rows: the lowest
    /// delay wins whatever the scores say, an evaluation with a gridlock never does however
    /// low its delay, and a metric the env does not report is an error naming the field and
    /// the metrics there are.
    #[test]
    fn best_by_a_metric_lower_is_better_and_a_gridlock_never_counts() {
        let rows = "iteration,eval_episodes,eval_mean,stage\n1,2,-50,0\n2,2,-10,0\n3,2,-30,0\n4,2,-5,0\n5,2,-40,0\n";
        let eval_text = "iteration,name,mean,episodes\n\
                         1,mean_delay_s,60,2\n1,gridlock,0,2\n\
                         2,mean_delay_s,40,2\n2,gridlock,0,2\n\
                         3,mean_delay_s,25,2\n3,gridlock,0,2\n\
                         4,mean_delay_s,5,2\n4,gridlock,0.5,2\n\
                         5,mean_delay_s,30,2\n5,gridlock,0,2\n";
        let eval = eval_metrics_of(eval_text, Path::new("eval_metrics.csv")).unwrap();
        assert_eq!(eval[&3]["mean_delay_s"], 25.0);
        let delay = BestRule { metric: Some("mean_delay_s".into()), lower: true };
        let best = BestEvaluations::of(rows, Path::new("m"), &eval, StageTracker::default(), delay.clone()).unwrap();
        assert_eq!(best.current(), Some((25.0, 3)), "iteration 4's 5 s ended in a gridlock");
        assert_eq!(best.rule().label(), "mean_delay_s (lower is better)");
        // By the score iteration 4 (-5) would be best, were it not for its gridlock: 2 (-10).
        let best = BestEvaluations::of(rows, Path::new("m"), &eval, StageTracker::default(), score()).unwrap();
        assert_eq!(best.current(), Some((-10.0, 2)));
        let higher = BestRule { metric: Some("mean_delay_s".into()), lower: false };
        let best = BestEvaluations::of(rows, Path::new("m"), &eval, StageTracker::default(), higher).unwrap();
        assert_eq!(best.current(), Some((60.0, 1)));
        let missing = BestRule { metric: Some("delay".into()), lower: true };
        let err = BestEvaluations::of(rows, Path::new("m"), &eval, StageTracker::default(), missing).unwrap_err();
        assert_eq!(
            err.to_string(),
            "`output.best_metric`: the evaluation of iteration 1 has no metric `delay`; its metrics are: gridlock, mean_delay_s"
        );
    }

    #[test]
    fn the_rule_of_an_output_section() {
        let mut out = OutputConfig::default();
        assert_eq!(BestRule::of(&out), BestRule::default());
        assert_eq!(BestRule::of(&out).label(), "score");
        out.best_metric = "mean_delay_s".into();
        assert!(out.validate().unwrap_err().to_string().contains("best_direction"));
        out.best_direction = Some(BestDirection::Lower);
        out.validate().unwrap();
        assert_eq!(BestRule::of(&out), BestRule { metric: Some("mean_delay_s".into()), lower: true });
        out.best_metric = SCORE.into();
        assert!(out.validate().is_err(), "a lower score is never better");
    }
}
