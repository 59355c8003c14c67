//! The learner's side of the PyTorch comparison: the three cases of
//! `scripts/torch_reference.py` (the project's PyTorch reference) with the same shapes, losses, clipping and optimizers, as
//! one PPO minibatch update on a synthetic rollout. Used by `macrpo bench --torch-cases` and the
//! criterion benches; nothing here asserts a time.

use crate::Result;
use crate::checkpoint::Loaded;
use crate::config::{AlgorithmConfig, CriticInput, Kernels};
use crate::groups::GroupPlan;
use crate::policy::ActionHead;
use crate::ppo::{Learner, UpdateStats};
use crate::rollout::{ActorWindows, Rollout, Window};
use candle_core::DType;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use std::time::Instant;

/// One case of the reference script.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TorchCase {
    /// The script's name for it.
    pub name: &'static str,
    /// Sequences per minibatch.
    pub batch: usize,
    /// Steps per sequence.
    pub len: usize,
    /// Observation width.
    pub obs: usize,
    /// Action head.
    pub head: ActionHead,
    /// Actor hidden width.
    pub actor_hidden: usize,
    /// Critic hidden width.
    pub critic_hidden: usize,
    /// Adam learning rate of both nets.
    pub lr: f64,
}

/// The reference script's three cases, in its order.
pub const TORCH_CASES: [TorchCase; 3] = [
    TorchCase {
        name: "continuous_32x20_h64_128",
        batch: 32,
        len: 20,
        obs: 32,
        head: ActionHead::Gaussian { dim: 4 },
        actor_hidden: 64,
        critic_hidden: 128,
        lr: 3e-4,
    },
    TorchCase {
        name: "continuous_64x40_h64_128",
        batch: 64,
        len: 40,
        obs: 32,
        head: ActionHead::Gaussian { dim: 4 },
        actor_hidden: 64,
        critic_hidden: 128,
        lr: 3e-4,
    },
    TorchCase {
        name: "navigation_1500x3_h128",
        batch: 1500,
        len: 3,
        obs: 18,
        head: ActionHead::Categorical { n: 5 },
        actor_hidden: 128,
        critic_hidden: 128,
        lr: 5e-3,
    },
];

impl TorchCase {
    /// Multiply-adds times two of one update: forward and backward (twice the forward) of
    /// both nets' matrix products over every step. Elementwise work is not counted.
    pub fn flops(&self) -> f64 {
        let rows = (self.batch * self.len) as f64;
        let net = |n_in: usize, h: usize, n_out: usize| {
            let (n_in, h, n_out) = (n_in as f64, h as f64, n_out as f64);
            2.0 * (n_in * h + 4.0 * h * h + 4.0 * h * h + h * n_out)
        };
        let critic_in = self.obs + if self.continuous() { self.head.outputs() } else { 0 };
        3.0 * rows * (net(self.obs, self.actor_hidden, self.head.outputs()) + net(critic_in, self.critic_hidden, 1))
    }

    /// The products an update cannot do without, multiply-adds times two: the forward of both
    /// nets as in [`TorchCase::flops`], and of the backward only what a gradient needs: no
    /// gradient for the observations (nothing is below them) and none for the state entering a
    /// window's first step (rollout states are not trained). The floor a case's products set:
    /// `min_flops / (FMA peak * cores)`.
    pub fn min_flops(&self) -> f64 {
        let rows = (self.batch * self.len) as f64;
        let first_steps = self.batch as f64;
        let net = |n_in: usize, h: usize, n_out: usize| {
            let (n_in, h, n_out) = (n_in as f64, h as f64, n_out as f64);
            let forward = 2.0 * (n_in * h + 8.0 * h * h + h * n_out) * rows;
            // Output layer: its weights and d_y; the LSTM's two weights and the input layer's
            // d_z (d_gates W_ih); the recurrent d_h after every step but the first; the input
            // layer's weights.
            let backward = 2.0 * (2.0 * h * n_out + 8.0 * h * h + 4.0 * h * h + n_in * h) * rows
                + 2.0 * 4.0 * h * h * (rows - first_steps);
            forward + backward
        };
        let critic_in = self.obs + if self.continuous() { self.head.outputs() } else { 0 };
        net(self.obs, self.actor_hidden, self.head.outputs()) + net(critic_in, self.critic_hidden, 1)
    }

    fn continuous(&self) -> bool {
        matches!(self.head, ActionHead::Gaussian { .. })
    }

    /// The configuration, learner and synthetic rollout of this case: `batch` envs of one agent
    /// and `len` steps, one actor and one critic window per env; random observations, actions,
    /// old log-probs, advantages and returns drawn as the script draws them.
    pub fn setup(&self, kernels: Kernels, threads: usize, seed: u64) -> Result<(AlgorithmConfig, Learner, Rollout)> {
        self.setup_groups(kernels, threads, seed, 1)
    }

    /// [`TorchCase::setup`] with the same windows shared among `groups` agent groups of the
    /// same sizes: `batch / groups` envs of `groups` agents, agent k in group k with an actor
    /// of its own. The same numbers are drawn; one group is exactly [`TorchCase::setup`].
    pub fn setup_groups(
        &self,
        kernels: Kernels,
        threads: usize,
        seed: u64,
        groups: usize,
    ) -> Result<(AlgorithmConfig, Learner, Rollout)> {
        if groups == 0 || !self.batch.is_multiple_of(groups) {
            return Err(crate::CoreError::Config(macrpo_env::FieldError::new(
                "groups",
                format!("{groups} groups do not divide the case's {} windows", self.batch),
            )));
        }
        let cfg = AlgorithmConfig {
            actor_hidden: self.actor_hidden,
            critic_hidden: self.critic_hidden,
            batch_windows: self.batch,
            sequence_length: self.len,
            actor_lr: self.lr,
            critic_lr: self.lr,
            epochs: 1,
            // The continuous critic reads observation and action (the script's cat(x, a)).
            critic_input: if self.continuous() {
                CriticInput::ObservationAndPreviousAction
            } else {
                CriticInput::Observation
            },
            kernels,
            ..AlgorithmConfig::default()
        };
        let plan = if groups == 1 {
            GroupPlan::single(1, self.obs, self.head, cfg.actor_hidden, cfg.actor_lr)
        } else {
            let spec = macrpo_env::EnvSpec {
                name: self.name.into(),
                agents: (0..groups).map(|k| format!("agent_{k}")).collect(),
                idle_steps: false,
                observation_spaces: vec![macrpo_env::Space::uniform_box(self.obs, -1.0, 1.0); groups],
                action_spaces: vec![
                    match self.head {
                        ActionHead::Categorical { n } => macrpo_env::Space::Discrete { n },
                        ActionHead::Gaussian { dim } => macrpo_env::Space::uniform_box(dim, -1.0, 1.0),
                    };
                    groups
                ],
                groups: Vec::new(),
            };
            let cfg = AlgorithmConfig {
                groups: crate::groups::GroupsConfig { by: crate::groups::Grouping::PerAgent, ..Default::default() },
                ..cfg.clone()
            };
            GroupPlan::resolve(&spec, &cfg)?
        };
        let mut learner = Learner::new(&cfg, &plan, seed, DType::F32)?;
        learner.set_threads(threads)?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (b, t) = (self.batch, self.len);
        let total = b * t;
        let aw = self.head.action_width();
        let mut normal = |n: usize, shift: f32| -> Vec<f32> {
            (0..n).map(|_| rng.sample::<f32, _>(StandardNormal) + shift).collect()
        };
        let obs = normal(total * self.obs, 0.0);
        let actions = match self.head {
            ActionHead::Gaussian { .. } => normal(total * aw, 0.0),
            ActionHead::Categorical { n } => (0..total).map(|i| (i * 7 % n) as f32).collect(),
        };
        let log_probs = if self.continuous() { normal(total, -4.0) } else { vec![-1.6; total] };
        let advantages = normal(total, 0.0);
        let returns = normal(total, 0.0);
        // Window (env e, agent k): steps (e * T + s) * G + k; group k holds agent k's windows.
        let envs = b / groups;
        let window = |e: usize, k: usize| Window { steps: (0..t).map(|s| (e * t + s) * groups + k).collect() };
        let per_group: Vec<Vec<Window>> = (0..groups).map(|k| (0..envs).map(|e| window(e, k)).collect()).collect();
        let windows: Vec<Window> =
            (0..envs).flat_map(|e| (0..groups).map(move |k| (e, k))).map(|(e, k)| window(e, k)).collect();
        let r = Rollout {
            envs,
            steps: t,
            agents: groups,
            obs_stride: self.obs,
            action_stride: aw,
            mask_stride: self.head.mask_width(),
            plan,
            obs,
            actions,
            log_probs,
            rewards: vec![0.0; total],
            active: vec![true; total],
            terminated: vec![false; total],
            truncated: vec![false; total],
            continues: vec![true; total],
            episode_start: (0..envs * t).map(|j| j.is_multiple_of(t)).collect(),
            life_start: (0..total).map(|i| (i / groups).is_multiple_of(t)).collect(),
            actor: per_group
                .into_iter()
                .map(|windows| ActorWindows {
                    states: vec![0.0; windows.len() * 2 * self.actor_hidden],
                    windows,
                    hidden: self.actor_hidden,
                })
                .collect(),
            critic_windows: windows,
            critic_states: vec![0.0; b * 2 * self.critic_hidden],
            values: vec![0.0; total],
            next_values: vec![0.0; total],
            advantages,
            returns,
            agent_order: vec![(0..groups).collect(); envs],
            ..Default::default()
        };
        Ok((cfg, learner, r))
    }

    /// Median milliseconds of one minibatch update over `runs` runs after `warmup` (the script
    /// uses 10 and 50).
    pub fn time_ms(&self, kernels: Kernels, threads: usize, warmup: usize, runs: usize) -> Result<f64> {
        self.time_ms_groups(kernels, threads, warmup, runs, 1)
    }

    /// [`TorchCase::time_ms`] with the windows shared among `groups` groups
    /// ([`TorchCase::setup_groups`]); an error if any net would leave the fused kernels.
    pub fn time_ms_groups(
        &self,
        kernels: Kernels,
        threads: usize,
        warmup: usize,
        runs: usize,
        groups: usize,
    ) -> Result<f64> {
        let (cfg, learner, r) = self.setup_groups(kernels, threads, 0, groups)?;
        self.time_learner(&cfg, learner, &r, kernels, warmup, runs)
    }

    /// [`TorchCase::time_ms`] on the weights and Adam state of a checkpoint (trained weights)
    /// instead of fresh ones: see [`TorchCase::load_weights`]. The inputs stay the synthetic
    /// ones, as in the reference script.
    pub fn time_ms_from(
        &self,
        kernels: Kernels,
        threads: usize,
        warmup: usize,
        runs: usize,
        loaded: &Loaded,
    ) -> Result<f64> {
        let (cfg, mut learner, r) = self.setup(kernels, threads, 0)?;
        self.load_weights(&mut learner, loaded)?;
        self.time_learner(&cfg, learner, &r, kernels, warmup, runs)
    }

    /// Sets the case's actor and critic (made by [`TorchCase::setup`]) from a checkpoint of one
    /// agent group whose nets have the case's shapes: the weights, both Adam moments and step
    /// counts. An error naming the tensor when a shape differs (only
    /// `navigation_1500x3_h128` matches a checkpoint of `scenarios/navigation.toml`).
    pub fn load_weights(&self, learner: &mut Learner, loaded: &Loaded) -> Result<()> {
        let file = loaded.path().display().to_string();
        let fail = |m: String| crate::CoreError::Checkpoint(format!("{file}: {m}"));
        // Format 3 names the actor by its group; formats 1 and 2 hold one actor, `actor.*`, and
        // its Adam step beside the critic's (as `checkpoint::restore_learner` reads them).
        let (group, actor_step) = match loaded.meta.groups.as_slice() {
            _ if loaded.meta.format < 3 => ("actor".to_string(), loaded.meta.actor_adam_step),
            [] => ("actor".to_string(), loaded.meta.actor_adam_step),
            [g] => (format!("actors.{}", g.name), g.adam_step),
            more => {
                return Err(fail(format!(
                    "it holds {} actors (groups {}); a reference case has one",
                    more.len(),
                    more.iter().map(|g| g.name.as_str()).collect::<Vec<_>>().join(", ")
                )));
            }
        };
        let critic_step = loaded.meta.critic_adam_step;
        let nets: Vec<(&mut crate::ppo::Adam, String, u64)> = {
            let (actors, critic) = (&mut learner.actors, &mut learner.critic_opt);
            let actor = actors.first_mut().ok_or_else(|| fail("the case's learner has no actor".into()))?;
            vec![(&mut actor.opt, group, actor_step), (critic, "critic".to_string(), critic_step)]
        };
        for (opt, prefix, step) in nets {
            crate::checkpoint::load_params(loaded, &prefix, opt.params())?;
            let prefix = format!("adam.{prefix}");
            opt.load_state(&prefix, &|n: &str| loaded.get(n))?;
            opt.step = step;
        }
        Ok(())
    }

    fn time_learner(
        &self,
        cfg: &AlgorithmConfig,
        mut learner: Learner,
        r: &Rollout,
        kernels: Kernels,
        warmup: usize,
        runs: usize,
    ) -> Result<f64> {
        if kernels == Kernels::Fused && !learner.runs_fused() {
            return Err(crate::CoreError::Kernel(format!("{}: a net fell back to the stock ops", self.name)));
        }
        let ids: Vec<Vec<usize>> = r.actor.iter().map(|g| (0..g.windows.len()).collect()).collect();
        let a_ids: Vec<&[usize]> = ids.iter().map(Vec::as_slice).collect();
        let c_ids: Vec<usize> = (0..r.critic_windows.len()).collect();
        let mut stats = UpdateStats::default();
        let mut times = Vec::with_capacity(runs);
        // In one session, as `Learner::update` runs its minibatches.
        let mut session = learner.session();
        for j in 0..warmup + runs {
            let t = Instant::now();
            session.minibatch(r, &a_ids, &c_ids, cfg, &mut stats)?;
            if j >= warmup {
                times.push(t.elapsed().as_secs_f64() * 1e3);
            }
        }
        times.sort_by(|a, b| a.total_cmp(b));
        Ok(times[times.len() / 2])
    }
}

/// GFLOP/s of a single-threaded, cache-resident `gemm` product (512 x 512 x 512, f32, best of
/// 20): what one core reaches on dense matrix products, the ceiling the learner's kernels are
/// measured against (larger products fall out of the L2 cache and run slower).
pub fn gemm_ceiling_gflops() -> Result<f64> {
    use crate::fused::gemm::{MatMut, MatRef, matmul};
    let n = 512;
    let a: Vec<f32> = (0..n * n).map(|i| (i % 13) as f32 * 0.01).collect();
    let b: Vec<f32> = (0..n * n).map(|i| (i % 7) as f32 * 0.01).collect();
    let mut d = vec![0.0f32; n * n];
    let mut best = f64::INFINITY;
    for _ in 0..20 {
        let t = Instant::now();
        matmul(MatMut::new(&mut d, n, n), MatRef::new(&a, n, n), MatRef::new(&b, n, n), false)?;
        best = best.min(t.elapsed().as_secs_f64());
    }
    Ok(2.0 * (n * n * n) as f64 / best / 1e9)
}

/// GFLOP/s of one core's fused multiply-adds with nothing to load or store: 12 independent
/// accumulators of the widest vectors this CPU has (`pulp`'s dispatch: AVX-512, AVX2+FMA or
/// scalar), best of 5 runs of 10 million steps (1.9 GFLOP on AVX2). The hardware's peak for
/// f32 products, above [`gemm_ceiling_gflops`] by what even a large product spends on loads and
/// packing: a case whose products count `flops` cannot take less than `flops / (peak * cores)`,
/// whatever the kernels (BENCHMARKS.md, "How far 2x is").
pub fn fma_peak_gflops() -> f64 {
    const ACCUMULATORS: usize = 12;
    struct Peak {
        iterations: usize,
    }
    impl pulp::WithSimd for Peak {
        /// (the accumulators' sum, so the loop cannot be dropped; flops done)
        type Output = (f32, f64);
        #[inline(always)]
        fn with_simd<S: pulp::Simd>(self, simd: S) -> Self::Output {
            let (a, b) = (simd.splat_f32s(0.999_999), simd.splat_f32s(1e-7));
            let mut acc = [simd.splat_f32s(1.0); ACCUMULATORS];
            for _ in 0..self.iterations {
                for r in acc.iter_mut() {
                    *r = simd.mul_add_e_f32s(*r, a, b);
                }
            }
            let sum = acc.iter().fold(simd.splat_f32s(0.0), |s, &r| simd.add_f32s(s, r));
            let lanes = std::mem::size_of::<S::f32s>() / std::mem::size_of::<f32>();
            (simd.reduce_sum_f32s(sum), (2 * ACCUMULATORS * lanes * self.iterations) as f64)
        }
    }
    let arch = pulp::Arch::new();
    let mut best = 0.0f64;
    for _ in 0..5 {
        let t = Instant::now();
        let (sum, flops) = arch.dispatch(Peak { iterations: 10_000_000 });
        let secs = t.elapsed().as_secs_f64();
        std::hint::black_box(sum);
        best = best.max(flops / secs / 1e9);
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A case of 2 sequences x 3 steps, observation 1, hidden 1, one output, counted by hand.
    /// Per row and net, forward: input layer 1 x 1, the LSTM's W_ih and W_hh 4 x 1 each,
    /// output 1 x 1: 10 multiply-adds. Backward: output weights and d_y 2, the LSTM's weights 8,
    /// d_z 4, input weights 1: 15; and the recurrent d_h, 4, on the 4 rows after a first step.
    /// Both nets: 2 x 2 x (6 x (10 + 15) + 4 x 4) = 664 flops.
    #[test]
    fn min_flops_counts_what_a_gradient_needs() {
        let case = TorchCase {
            name: "tiny",
            batch: 2,
            len: 3,
            obs: 1,
            head: ActionHead::Categorical { n: 1 },
            actor_hidden: 1,
            critic_hidden: 1,
            lr: 1e-3,
        };
        assert_eq!(case.min_flops(), 664.0);
        // `flops` counts the backward as twice the forward: 2 x 2 x 6 x 30 = 720.
        assert_eq!(case.flops(), 720.0);
    }
    use crate::checkpoint::{self, CheckpointMeta, CurriculumState, GroupMeta};

    /// The navigation case trained for a few minibatches, saved as a checkpoint, then loaded
    /// into a fresh case: every weight, moment and step count comes back, and the minibatch
    /// runs on them; a case of other shapes is refused naming the tensor.
    #[test]
    fn a_case_runs_on_a_checkpoints_weights_and_adam_state() {
        let case = TORCH_CASES[2];
        let small = TorchCase { batch: 16, ..case };
        let (cfg, mut trained, r) = small.setup(Kernels::Fused, 1, 7).unwrap();
        let all: Vec<usize> = (0..small.batch).collect();
        let mut stats = UpdateStats::default();
        for _ in 0..3 {
            trained.minibatch(&r, &[&all], &all, &cfg, &mut stats).unwrap();
        }
        let meta = CheckpointMeta {
            format: checkpoint::FORMAT_VERSION,
            iteration: 4,
            env_steps: 0,
            rng: ChaCha8Rng::seed_from_u64(1),
            actor_adam_step: trained.actors[0].opt.step,
            critic_adam_step: trained.critic_opt.step,
            scenario: String::new(),
            groups: GroupMeta::of_learner(&trained, &["agent_0".to_string()]),
            curriculum: CurriculumState::default(),
            records: Default::default(),
            reward_moments: None,
        };
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("iter-000004.safetensors");
        checkpoint::save(&path, &checkpoint::learner_tensors(&trained).unwrap(), &meta).unwrap();
        let loaded = checkpoint::load(&path).unwrap();

        let (_, mut fresh, _) = small.setup(Kernels::Fused, 1, 0).unwrap();
        small.load_weights(&mut fresh, &loaded).unwrap();
        let want = checkpoint::learner_tensors(&trained).unwrap();
        let got = checkpoint::learner_tensors(&fresh).unwrap();
        assert_eq!(want.len(), got.len());
        for ((n, a), (m, b)) in want.iter().zip(&got) {
            assert_eq!(n, m);
            let (a, b) = (
                a.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
                b.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
            );
            assert_eq!(a, b, "{n}");
        }
        assert_eq!((fresh.actors[0].opt.step, fresh.critic_opt.step), (3, 3));
        assert!(small.time_ms_from(Kernels::Fused, 1, 0, 1, &loaded).unwrap() > 0.0);

        let (_, mut other, _) = TORCH_CASES[0].setup(Kernels::Fused, 1, 0).unwrap();
        let e = TORCH_CASES[0].load_weights(&mut other, &loaded).unwrap_err().to_string();
        assert!(e.contains("actors.shared.fc.weight") && e.contains("[128, 18]"), "{e}");
    }
}

#[cfg(test)]
mod census_tests {
    use super::*;
    use candle_core::Tensor;

    #[test]
    fn the_census_finds_subnormal_weights_and_moments_by_name() {
        let (_, l, _) = TORCH_CASES[2].setup(Kernels::Fused, 1, 0).unwrap();
        let p = l.critic_opt.params().iter().find(|p| p.name == "fc.bias").unwrap();
        let mut b = vec![0.5f32; 128];
        b[3] = 1e-40;
        b[9] = -3e-39;
        p.var.set(&Tensor::new(b.as_slice(), &candle_core::Device::Cpu).unwrap()).unwrap();
        let census = l.subnormal_census().unwrap();
        let row = |net: &str, buffer: &str| census.iter().find(|c| c.net == net && c.buffer == buffer).unwrap();
        assert_eq!((row("critic", "weights fc.bias").subnormal, row("critic", "weights fc.bias").total), (2, 128));
        assert_eq!(row("critic", "Adam v fc.bias").subnormal, 0);
        assert_eq!(census.iter().map(|c| c.subnormal).sum::<usize>(), 2, "fresh weights, zero moments, no buffers");
        assert!(census.iter().any(|c| c.net == "actor shared"));
    }
}
