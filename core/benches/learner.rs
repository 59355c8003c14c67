//! Criterion benches of the learner: one PPO minibatch update at the sizes of the PyTorch
//! reference's three cases (fused and stock kernels) and one batched actor inference step of a
//! navigation rollout (20 envs x 3 agents). `macrpo bench` prints the same cases in one line each.
#![allow(clippy::unwrap_used)]

use criterion::{Criterion, criterion_group, criterion_main};
use macrpo_core::bench::TORCH_CASES;
use macrpo_core::config::Kernels;
use macrpo_core::nn::Net;
use macrpo_core::ppo::UpdateStats;
use macrpo_core::rollout::{HostState, StepNet};

fn minibatch(c: &mut Criterion) {
    let mut group = c.benchmark_group("ppo_minibatch");
    group.sample_size(20);
    for case in TORCH_CASES {
        for (kernels, name) in [(Kernels::Fused, "fused"), (Kernels::Stock, "stock")] {
            let (cfg, mut learner, r) = case.setup(kernels, 1, 0).unwrap();
            let ids: Vec<usize> = (0..case.batch).collect();
            let mut stats = UpdateStats::default();
            // In one session, as `Learner::update` runs its minibatches.
            let mut session = learner.session();
            group.bench_function(format!("{}/{name}/1-thread", case.name), |b| {
                b.iter(|| session.minibatch(&r, &[&ids], &ids, &cfg, &mut stats).unwrap())
            });
        }
    }
    group.finish();
}

fn inference(c: &mut Criterion) {
    let (rows, obs, hidden) = (60, 18, 128);
    let net = Net::new(0, obs, hidden, 5, true, 1.0, candle_core::DType::F32, &candle_core::Device::Cpu).unwrap();
    let x: Vec<f32> = (0..rows * obs).map(|i| (i % 7) as f32 * 0.1).collect();
    for (kernels, name) in [(Kernels::Fused, "fused"), (Kernels::Stock, "stock")] {
        let mut step = StepNet::new(&net, kernels).unwrap();
        let mut state = HostState::zeros(rows, hidden);
        let mut out = Vec::new();
        c.bench_function(&format!("actor_step_60_rows_h128/{name}"), |b| {
            b.iter(|| step.step(&x, rows, &mut state, &mut out).unwrap())
        });
    }
}

criterion_group!(benches, minibatch, inference);
criterion_main!(benches);
