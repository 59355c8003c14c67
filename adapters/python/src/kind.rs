//! `kind = "pettingzoo"`: any PettingZoo Parallel env, hosted by env worker processes.

use crate::{Hosted, PettingZooConfig, PythonEnv, WorkerPool, client, locate};
use macrpo_env::{EnvError, EnvFactory, EnvKind, EnvPlan, FieldError, MultiAgentEnv, PathUse, ThreadStart};
use std::path::PathBuf;
use std::sync::Mutex;

/// The PettingZoo env kind, settings in `[env.pettingzoo]`.
#[derive(Debug, Clone, Copy, Default)]
pub struct PettingZooKind;

/// The worker that hosts env `index` of `plan` among `workers`: the training envs in even
/// contiguous blocks, and the evaluation envs likewise, so that the threads stepping
/// neighbouring envs mostly talk to different workers (and, pinned, stay on one core).
pub fn worker_of(plan: EnvPlan, workers: usize, index: usize) -> usize {
    match plan.role(index) {
        (false, i) => i * workers / plan.train.max(1),
        (true, j) => (j * workers / plan.eval.max(1)).min(workers - 1),
    }
}

impl EnvKind for PettingZooKind {
    const KIND: &'static str = "pettingzoo";
    const TABLE: &'static str = "pettingzoo";
    const ENV_WORKERS: bool = true;
    type Config = PettingZooConfig;

    fn validate(config: &PettingZooConfig) -> Result<(), FieldError> {
        config.validate()
    }

    fn visit_paths(
        config: &mut PettingZooConfig,
        visit: &mut dyn FnMut(&str, PathUse, &mut PathBuf) -> Result<(), FieldError>,
    ) -> Result<(), FieldError> {
        config.visit_paths(visit)
    }

    /// A pool of [`PettingZooConfig::worker_count`] workers, envs placed by [`worker_of`].
    fn factory(config: &PettingZooConfig, plan: EnvPlan) -> macrpo_env::Result<EnvFactory> {
        let workers = config.worker_count(plan.train);
        let hosted = Hosted::pettingzoo(config).map_err(|e| e.into_env_error(&config.kind_label(), &PathBuf::new()))?;
        Ok(pool_factory(hosted, workers, move |pool, index| pool.make(worker_of(plan, workers, index))))
    }

    /// With `pin_cpus`, env thread k runs on the CPU of worker k (see
    /// [`PettingZooConfig::pin_cpus`]).
    fn thread_start(config: &PettingZooConfig) -> Option<ThreadStart> {
        pinned_env_threads(config.pin_cpus)
    }
}

/// The factory of a kind hosted by env workers: a pool of `workers` processes for `hosted`,
/// made with the first env (so that a run that fails earlier starts no process; each worker
/// starts with its first env), and `make(pool, index)` for env `index`.
pub fn pool_factory(
    hosted: Hosted,
    workers: usize,
    make: impl Fn(&WorkerPool, usize) -> std::result::Result<PythonEnv, EnvError> + Send + Sync + 'static,
) -> EnvFactory {
    let pool: Mutex<Option<WorkerPool>> = Mutex::new(None);
    Box::new(move |index| {
        let mut guard = pool.lock().unwrap_or_else(|e| e.into_inner());
        let pool = match guard.take() {
            Some(p) => guard.insert(p),
            None => guard.insert(WorkerPool::new(hosted.clone(), workers).map_err(|e| {
                let venv = locate::find_venv().unwrap_or_default();
                e.into_env_error(&hosted.label, &venv)
            })?),
        };
        Ok(Box::new(make(pool, index)?) as Box<dyn MultiAgentEnv>)
    })
}

/// With `pin`, env thread k runs on CPU k of those this process may use: the CPU of the
/// workers whose envs that thread mostly steps ([`worker_of`]).
pub fn pinned_env_threads(pin: bool) -> Option<ThreadStart> {
    if !pin {
        return None;
    }
    // Read the allowed CPUs now, while no thread is pinned yet.
    client::allowed_cpus();
    Some(Box::new(|k| {
        client::pin_current_thread(k);
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn envs_go_to_workers_in_blocks() {
        let plan = EnvPlan { train: 20, eval: 4 };
        let train: Vec<usize> = (0..20).map(|i| worker_of(plan, 2, i)).collect();
        assert_eq!(train, [vec![0; 10], vec![1; 10]].concat());
        let eval: Vec<usize> = (20..24).map(|i| worker_of(plan, 2, i)).collect();
        assert_eq!(eval, vec![0, 0, 1, 1]);
    }

    #[test]
    fn hook_paths_are_visited_and_keep_their_function() {
        let mut c = PettingZooConfig {
            module: "m".into(),
            episode_metrics: "hooks/a.py:metrics".into(),
            python_path: vec!["lib".into()],
            ..Default::default()
        };
        let mut seen = Vec::new();
        c.visit_paths(&mut |field, use_, p| {
            seen.push((field.to_string(), use_, p.clone()));
            *p = PathBuf::from("/x").join(&*p);
            Ok(())
        })
        .unwrap();
        assert_eq!(seen.len(), 2);
        assert_eq!(seen[1], ("episode_metrics".to_string(), PathUse::File, PathBuf::from("hooks/a.py")));
        assert_eq!(c.episode_metrics, "/x/hooks/a.py:metrics");
        assert_eq!(c.python_path, vec![PathBuf::from("/x/lib")]);
    }
}
