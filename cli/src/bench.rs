//! `macrpo bench`: timings of the native env, rollout inference, one PPO minibatch and a full
//! iteration, at the sizes of a scenario. Numbers go to BENCHMARKS.md; nothing here asserts.

use crate::scenario::Scenario;
use anyhow::{Context, Result};
use macrpo_core::bench::TORCH_CASES;
use macrpo_core::config::Kernels;
use macrpo_core::ppo::UpdateStats;
use macrpo_core::rollout::{self, ActorRef};
use macrpo_env::{MultiAgentEnv, Transition, VecEnv};
use std::sync::atomic::AtomicBool;
use std::time::Instant;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// Agent-steps per second of one env on the calling thread (fixed actions, resets included).
pub fn env_agent_steps_per_s(s: &Scenario, steps: usize) -> Result<f64> {
    let (joint, agents) =
        env_steps_per_s(s, steps, |_, actions| actions.iter_mut().enumerate().for_each(|(i, a)| *a = (i % 5) as f32))?;
    Ok(joint * agents as f64)
}

/// Joint steps per second of one env stepped from the calling thread with the actions `fill`
/// writes before every step (resets included), and its number of agents.
fn env_steps_per_s(
    s: &Scenario,
    steps: usize,
    mut fill: impl FnMut(&macrpo_env::EnvSpec, &mut [f32]),
) -> Result<(f64, usize)> {
    let mut env = s.env_factory()?(0)?;
    let spec = env.spec().clone();
    let width = spec.action_spaces.iter().map(|a| a.width()).max().unwrap_or(1);
    let mut actions = vec![0.0f32; spec.num_agents() * width];
    let mut out = Transition::default();
    env.reset(Some(1), &mut out)?;
    let t = Instant::now();
    for _ in 0..steps {
        fill(&spec, &mut actions);
        env.step(&actions, &mut out)?;
        if spec.episode_over(&out) {
            env.reset(None, &mut out)?;
        }
    }
    Ok((steps as f64 / t.elapsed().as_secs_f64(), spec.num_agents()))
}

/// Runs every benchmark at the scenario's sizes with the networks of the trainers `make`
/// builds, and prints one line each: fresh networks, or a checkpoint's (`from`: its file and
/// iteration) for trained weights. The full iteration runs on a trainer of its own, so it
/// starts where `make` leaves it, not after the timed minibatches. With `subnormals`, a
/// census of the learner's subnormal numbers after the minibatches.
pub fn run_all(
    s: &Scenario,
    make_trainer: &dyn Fn() -> Result<macrpo_core::Trainer>,
    from: Option<(&std::path::Path, usize)>,
    full_iteration: bool,
    subnormals: bool,
) -> Result<()> {
    let threads = std::env::var("RAYON_NUM_THREADS").unwrap_or_default();
    let weights = match from {
        Some((file, iteration)) => format!("trained weights of {} (iteration {iteration})", file.display()),
        None => "fresh weights".to_string(),
    };
    let flushing = if macrpo_core::float_mode::flushing_subnormals() { "flushed" } else { "kept" };
    crate::outln!(
        "macrpo bench: scenario {} (tensor threads {threads}), {weights}, subnormals {flushing}, vector passes {}",
        s.name,
        macrpo_core::fused::vector_isa()?
    );
    let rate = median((0..3).map(|_| env_agent_steps_per_s(s, 200_000)).collect::<Result<Vec<_>>>()?);
    crate::outln!("env: {:.0} agent-steps/s on one core", rate);

    let mut trainer = make_trainer()?;
    let make = s.env_factory()?;
    let envs: Vec<Box<dyn MultiAgentEnv>> = (0..s.run.envs).map(&*make).collect::<macrpo_env::Result<_>>()?;
    let mut vec = VecEnv::new(envs)?;
    let seeds: Vec<u64> = (0..s.run.envs as u64).collect();
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(3);
    let l = &trainer.learner;
    let actor = ActorRef::of(l)?;
    let steps = s.run.steps_per_iteration.min(500);
    let mut times = Vec::new();
    let mut r = None;
    for _ in 0..3 {
        vec.reset_all(&seeds)?;
        let t = Instant::now();
        r = Some(rollout::collect(&mut vec, &actor, steps, s.algorithm.sequence_length, &mut rng)?);
        times.push(t.elapsed().as_secs_f64());
    }
    let n = vec.spec().num_agents();
    crate::outln!(
        "rollout with actor inference: {:.0} env-steps/s ({} envs x {n} agents, {steps} steps)",
        (steps * s.run.envs) as f64 / median(times),
        s.run.envs
    );
    // One PPO minibatch at the scenario's batch size, on a full-length rollout.
    vec.reset_all(&seeds)?;
    let mut r = r.map_or_else(
        || rollout::collect(&mut vec, &actor, s.run.steps_per_iteration, s.algorithm.sequence_length, &mut rng),
        Ok,
    )?;
    if r.actor_window_count() < s.algorithm.batch_windows {
        vec.reset_all(&seeds)?;
        r = rollout::collect(&mut vec, &actor, s.run.steps_per_iteration, s.algorithm.sequence_length, &mut rng)?;
    }
    r.agent_order = rollout::agent_orders(r.envs, n, s.algorithm.randomize_agent_order, &mut rng);
    let t = Instant::now();
    rollout::evaluate_critic_and_advantages(&mut r, &l.critic, &l.layout, &s.algorithm)?;
    crate::outln!(
        "critic pass + eq. 3-6 over {} agent-steps: {:.3} s",
        r.envs * r.steps * n,
        t.elapsed().as_secs_f64()
    );
    // The first batch_windows actor windows of all groups, group by group.
    let b = s.algorithm.batch_windows.min(r.actor_window_count());
    let mut left = b;
    let a_ids: Vec<Vec<usize>> = r
        .actor
        .iter()
        .map(|g| {
            let take = left.min(g.windows.len());
            left -= take;
            (0..take).collect()
        })
        .collect();
    let a_ids: Vec<&[usize]> = a_ids.iter().map(Vec::as_slice).collect();
    let c_ids: Vec<usize> = (0..b.min(r.critic_windows.len())).collect();
    let mut stats = UpdateStats::default();
    let mut times = Vec::new();
    let mut session = trainer.learner.session();
    for _ in 0..7 {
        let t = Instant::now();
        session.minibatch(&r, &a_ids, &c_ids, &s.algorithm, &mut stats)?;
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    crate::outln!(
        "PPO minibatch update ({b} windows x {} steps, actor {} / critic {} hidden): {:.1} ms (median of 7)",
        s.algorithm.sequence_length,
        s.algorithm.actor_hidden,
        s.algorithm.critic_hidden,
        median(times)
    );
    drop(session);
    if subnormals {
        print_census(&trainer.learner)?;
    }
    if full_iteration {
        drop((trainer, vec, r));
        let mut trainer = make_trainer()?;
        let stop = AtomicBool::new(false);
        let t = Instant::now();
        if let Some(rep) = trainer.iterate(&stop)? {
            crate::outln!(
                "full iteration ({} envs x {} steps, {} epochs, {} minibatches): {:.1} s = rollout {:.1} + advantage {:.1} + update {:.1} + eval {:.1}",
                s.run.envs,
                s.run.steps_per_iteration,
                s.algorithm.epochs,
                rep.update.minibatches,
                t.elapsed().as_secs_f64(),
                rep.rollout_s,
                rep.advantage_s,
                rep.update_s,
                rep.eval_s
            );
        }
    }
    Ok(())
}

/// Prints where the learner's numbers are subnormal, most first, and the total.
fn print_census(l: &macrpo_core::ppo::Learner) -> Result<()> {
    let mut rows = l.subnormal_census()?;
    let (sub, all) = rows.iter().fold((0, 0), |(s, a), r| (s + r.subnormal, a + r.total));
    crate::outln!(
        "subnormal census (threads {}): {sub} of {all} numbers",
        if macrpo_core::float_mode::flushing_subnormals() {
            "flush them: run with MACRPO_KEEP_SUBNORMALS=1 to count"
        } else {
            "keep them"
        }
    );
    rows.retain(|r| r.subnormal > 0);
    rows.sort_by_key(|r| std::cmp::Reverse(r.subnormal));
    for r in rows {
        crate::outln!(
            "  {:>9} of {:>9} ({:6.3} %)  {}: {}",
            r.subnormal,
            r.total,
            100.0 * r.subnormal as f64 / r.total.max(1) as f64,
            r.net,
            r.buffer
        );
    }
    Ok(())
}

/// Times the reference script's three cases at each thread count and prints one line each, in
/// the script's format (`scripts/bench-vs-torch.sh` puts the two side by side).
///
/// With `from` (a run directory or checkpoint) each case whose nets have the checkpoint's
/// shapes runs on its weights and Adam state instead of fresh ones, and the others are skipped.
pub fn torch_cases(threads: &[usize], kernels: &str, only: &str, from: Option<&std::path::Path>) -> Result<()> {
    let kernels: Kernels = match kernels {
        "fused" => Kernels::Fused,
        "stock" => Kernels::Stock,
        other => anyhow::bail!("--kernels must be `fused` or `stock`, not `{other}`"),
    };
    let ceiling = macrpo_core::bench::gemm_ceiling_gflops()?;
    crate::outln!(
        "macrpo gemm ceiling: {ceiling:.1} GFLOP/s on one core (512^3 f32 product, best of 20; vector passes {})",
        macrpo_core::fused::vector_isa()?
    );
    let peak = macrpo_core::bench::fma_peak_gflops();
    crate::outln!("macrpo FMA peak: {peak:.1} GFLOP/s on one core (fused multiply-adds in registers, no loads)");
    let loaded = match from {
        Some(target) => {
            let ckpt = crate::run::checkpoint_of(target)?;
            Some(macrpo_core::checkpoint::load(&ckpt)?)
        }
        None => None,
    };
    let mut cases: Vec<&macrpo_core::bench::TorchCase> = TORCH_CASES.iter().filter(|c| c.name.contains(only)).collect();
    if let Some(loaded) = &loaded {
        let mut fitting = Vec::with_capacity(cases.len());
        for c in cases {
            match c.setup(kernels, 1, 0).and_then(|(_, mut l, _)| c.load_weights(&mut l, loaded)) {
                Ok(()) => fitting.push(c),
                Err(e) => crate::outln!("macrpo {}: skipped, {e}", c.name),
            }
        }
        cases = fitting;
        anyhow::ensure!(
            !cases.is_empty(),
            "{}: no reference case has this checkpoint's network shapes",
            loaded.path().display()
        );
    }
    let from = loaded
        .as_ref()
        .map_or(String::new(), |l| format!(" from={} iteration={}", l.path().display(), l.meta.iteration));
    for &th in threads {
        for case in &cases {
            let ms = match &loaded {
                Some(l) => case.time_ms_from(kernels, th, 10, 50, l)?,
                None => case.time_ms(kernels, th, 10, 50)?,
            };
            let gflops = case.flops() / ms / 1e6;
            crate::outln!(
                "macrpo {} {} threads={th} median_ms={ms:.2} gflops={gflops:.1} of_ceiling={:.0}% of_peak={:.0}% \
                 products_at_peak_ms={:.2}{from}",
                kernels_name(kernels),
                case.name,
                100.0 * gflops / (ceiling * th as f64),
                100.0 * gflops / (peak * th as f64),
                case.min_flops() / (peak * th as f64) / 1e6
            );
        }
    }
    Ok(())
}

/// Each reference case's minibatch with its windows in `groups` agent groups (an actor each,
/// the same total size) against one group, in alternating rounds: the medians and their ratio.
pub fn groups_against_one(threads: &[usize], kernels: &str, only: &str, groups: usize) -> Result<()> {
    let kernels: Kernels = match kernels {
        "fused" => Kernels::Fused,
        "stock" => Kernels::Stock,
        other => anyhow::bail!("--kernels must be `fused` or `stock`, not `{other}`"),
    };
    for &th in threads {
        for case in TORCH_CASES.iter().filter(|c| c.name.contains(only)) {
            let (mut one, mut many) = (Vec::new(), Vec::new());
            for _ in 0..5 {
                one.push(case.time_ms_groups(kernels, th, 5, 21, 1)?);
                many.push(case.time_ms_groups(kernels, th, 5, 21, groups)?);
            }
            let (a, b) = (median(one.clone()), median(many.clone()));
            crate::outln!(
                "macrpo {} {} threads={th} one_group_ms={a:.2} groups={groups} groups_ms={b:.2} ratio={:.3} (median of 5 alternating rounds, each a median of 21)",
                kernels_name(kernels),
                case.name,
                b / a
            );
        }
    }
    Ok(())
}

fn kernels_name(k: Kernels) -> &'static str {
    match k {
        Kernels::Fused => "fused",
        Kernels::Stock => "stock",
    }
}

/// `macrpo bench SCENARIO --bridge`, for any kind whose envs run in env workers (SUMO,
/// PettingZoo, highway-env): steps per second of one env stepped inside its worker with no
/// round trip ([`MultiAgentEnv::time_steps_inside`]) against stepped from here through the
/// protocol, random allowed actions both, alternating `rounds` each; how long a start and a
/// reset take; then 1 against 2 envs stepped together (the scenario's worker settings).
pub fn bridge(s: &Scenario, steps: usize, rounds: usize) -> Result<()> {
    let kind = s.env.kind();
    anyhow::ensure!(
        kind.env_workers,
        "--bridge times the env workers' protocol; kind `{}` runs its envs inside the trainer (use `macrpo bench` alone)",
        kind.kind
    );
    let mut env = s.env_factory()?(0)?;
    crate::outln!(
        "macrpo bench --bridge: {} {} ({steps} steps a round, random allowed actions)",
        kind.kind,
        env.spec().name
    );
    if let Some(start) = s.env.thread_start() {
        // As in training: the thread stepping env 0 runs where the kind puts it (pinned to its
        // worker's CPU by default).
        start(0);
    }
    let (mut inside, mut through) = (Vec::new(), Vec::new());
    for round in 0..rounds {
        let i = env.time_steps_inside(steps, 1).context("the env cannot time itself inside its worker")??;
        let t = through_steps_per_s(env.as_mut(), steps)?;
        crate::outln!(
            "round {round}: inside the worker {i:.0} steps/s, from the trainer through the protocol {t:.0} ({:+.1} %)",
            100.0 * (t / i - 1.0)
        );
        inside.push(i);
        through.push(t);
    }
    drop(env);
    let (i, t) = (median(inside), median(through));
    crate::outln!(
        "median: inside the worker {i:.0}, through the protocol {t:.0} steps/s: the round trips cost {:.1} % \
         ({:.0} us a step)",
        100.0 * (1.0 - t / i),
        1e6 * (1.0 / t - 1.0 / i)
    );
    let (start, reset) = start_and_reset_ms(s, 5)?;
    crate::outln!("start (a worker, its simulator, the env) {start:.0} ms; a reset {reset:.1} ms (median of 5)");
    let one = median((0..rounds).map(|_| vec_steps_per_s(s, 1, steps)).collect::<Result<Vec<_>>>()?);
    let two = median((0..rounds).map(|_| vec_steps_per_s(s, 2, steps / 2)).collect::<Result<Vec<_>>>()?);
    crate::outln!(
        "1 env: {one:.0} steps/s; 2 envs stepped together: {two:.0} steps/s, {:.2}x one (the scenario's worker settings)",
        two / one
    );
    Ok(())
}

/// Steps per second of `env` stepped from this thread, random allowed actions, resets included.
fn through_steps_per_s(env: &mut dyn MultiAgentEnv, steps: usize) -> Result<f64> {
    let spec = env.spec().clone();
    let stride = spec.action_stride();
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(1);
    let mut actions = vec![0.0f32; spec.num_agents() * stride];
    let mut out = Transition::default();
    env.reset(Some(1), &mut out)?;
    let t = Instant::now();
    for _ in 0..steps {
        for (k, a) in out.agents.iter().enumerate() {
            masked_random(&spec.action_spaces[k], &a.action_mask, &mut rng, &mut actions[k * stride..(k + 1) * stride]);
        }
        env.step(&actions, &mut out)?;
        if spec.episode_over(&out) {
            env.reset(None, &mut out)?;
        }
    }
    Ok(steps as f64 / t.elapsed().as_secs_f64())
}

/// A random action among those `mask` allows (all of the space's when it is empty).
fn masked_random(space: &macrpo_env::Space, mask: &[bool], rng: &mut rand_chacha::ChaCha8Rng, out: &mut [f32]) {
    use rand::Rng;
    match space {
        macrpo_env::Space::Discrete { n } => {
            let allowed: Vec<usize> = (0..*n).filter(|&a| mask.get(a).copied().unwrap_or(true)).collect();
            out[0] = allowed[rng.random_range(0..allowed.len())] as f32;
        }
        macrpo_env::Space::Box { .. } => out.iter_mut().for_each(|v| *v = rng.random_range(-1.0..=1.0)),
    }
}

/// Milliseconds to make one env (a new worker, its simulator, the env) and the median of
/// `resets` resets after it.
fn start_and_reset_ms(s: &Scenario, resets: usize) -> Result<(f64, f64)> {
    let t = Instant::now();
    let mut env = s.env_factory()?(0)?;
    let start = t.elapsed().as_secs_f64() * 1e3;
    let mut out = Transition::default();
    let times = (0..resets)
        .map(|k| {
            let t = Instant::now();
            env.reset(Some(k as u64), &mut out)?;
            Ok(t.elapsed().as_secs_f64() * 1e3)
        })
        .collect::<Result<Vec<f64>>>()?;
    Ok((start, median(times)))
}

/// Steps per second of `envs` envs of the scenario stepped together through a [`VecEnv`]
/// (each of a SUMO run on a worker of its own; a PettingZoo or highway-env run's on its
/// `workers`), random allowed actions, `steps` each.
fn vec_steps_per_s(s: &Scenario, envs: usize, steps: usize) -> Result<f64> {
    let mut s = s.clone();
    s.run.envs = envs;
    let make = s.env_factory()?;
    let list: Vec<Box<dyn MultiAgentEnv>> = (0..envs).map(&*make).collect::<macrpo_env::Result<_>>()?;
    let mut vec = VecEnv::new(list)?;
    let spec = vec.spec().clone();
    let stride = vec.action_stride();
    let n = spec.num_agents();
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(1);
    let mut actions = vec![0.0f32; n * stride * envs];
    vec.reset_all(&(0..envs as u64).collect::<Vec<_>>())?;
    let t = Instant::now();
    for _ in 0..steps {
        for e in 0..envs {
            for k in 0..n {
                let at = (e * n + k) * stride;
                let mask = vec.slots()[e].current().agents[k].action_mask.clone();
                masked_random(&spec.action_spaces[k], &mask, &mut rng, &mut actions[at..at + stride]);
            }
        }
        vec.step(&actions)?;
    }
    Ok((steps * envs) as f64 / t.elapsed().as_secs_f64())
}
