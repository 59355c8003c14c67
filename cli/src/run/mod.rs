//! Run directories: the resolved scenario, the records, and checkpoints; the training loop
//! that ties them together and resumes; policies loaded back from them.
//!
//! ```text
//! runs/NAME/
//!   scenario.toml                    resolved scenario (every default written out)
//!   metrics.csv                      one row per iteration
//!   checkpoints/iter-000012.safetensors   the newest `output.keep_checkpoints` checkpoints
//!   checkpoints/best.safetensors     the best evaluation's (`output.best_metric`)
//!   hooks/...                        copies of the files the scenario names
//!   logs/                            the simulators' own logs (SUMO's warnings)
//!   run.lock                         held by the one process writing the run (its PID inside)
//! ```

mod best;
mod curriculum;
mod dir;
mod loaded;
mod lock;
mod records;
mod training;

pub use best::{BestEvaluations, BestRule, EvalMetrics, Summary, eval_metrics_of};
pub use curriculum::{Curriculum, RowStage, StageTracker};
pub use dir::{RunDir, damaged_files, write_atomic};
pub use loaded::{
    LoadedRun, checkpoint_of, checkpoint_scenario, evaluate_baseline, evaluate_untrained, load_run, restored_trainer,
};
pub use lock::{LOCK_FILE, RunLock};
pub use records::{
    BEST_CHECKPOINT, EVAL_METRIC_COLUMNS, EVAL_METRICS_FILE, METRIC_COLUMNS, METRICS_FILE, METRICS_MCAP_REFRESH,
    TRAIN_METRICS_FILE, metric_rows, read_eval_metrics, read_metrics,
};
pub use training::{TrainOutcome, train, trainer_for};
