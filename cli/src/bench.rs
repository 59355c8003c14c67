//! `macrpo bench`: timings of the native env, rollout inference, one PPO minibatch and a full
//! iteration, at the sizes of a scenario. Numbers go to BENCHMARKS.md; nothing here asserts.

use crate::scenario::{self, Scenario};
use anyhow::Result;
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
    let make = scenario::env_factory(s);
    let mut env = make(0)?;
    let n = env.spec().num_agents();
    let width = env.spec().action_spaces[0].width();
    let mut out = Transition::default();
    env.reset(Some(1), &mut out)?;
    let actions: Vec<f32> = (0..n * width).map(|i| (i % 5) as f32).collect();
    let t = Instant::now();
    for _ in 0..steps {
        env.step(&actions, &mut out)?;
        if out.episode_over() {
            env.reset(None, &mut out)?;
        }
    }
    Ok((steps * n) as f64 / t.elapsed().as_secs_f64())
}

/// Runs every benchmark at the scenario's sizes and prints one line each.
pub fn run_all(s: &Scenario, full_iteration: bool) -> Result<()> {
    let threads = std::env::var("RAYON_NUM_THREADS").unwrap_or_default();
    println!("macrpo bench: scenario {} (tensor threads {threads})", s.name);
    let rate = median((0..3).map(|_| env_agent_steps_per_s(s, 200_000)).collect::<Result<Vec<_>>>()?);
    println!("env: {:.0} agent-steps/s on one core", rate);

    let mut trainer = crate::run::trainer_for(s)?;
    let make = scenario::env_factory(s);
    let envs: Vec<Box<dyn MultiAgentEnv>> = (0..s.run.envs).map(&make).collect::<macrpo_core::Result<_>>()?;
    let mut vec = VecEnv::new(envs)?;
    let seeds: Vec<u64> = (0..s.run.envs as u64).collect();
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(3);
    let l = &trainer.learner;
    let actor = ActorRef { net: &l.actor, kernels: l.kernels, head: l.head, log_std: l.log_std_host()? };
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
    println!(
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
    if r.actor_windows.len() < s.algorithm.batch_windows {
        vec.reset_all(&seeds)?;
        r = rollout::collect(&mut vec, &actor, s.run.steps_per_iteration, s.algorithm.sequence_length, &mut rng)?;
    }
    r.agent_order = rollout::agent_orders(r.envs, n, s.algorithm.randomize_agent_order, &mut rng);
    let t = Instant::now();
    rollout::evaluate_critic_and_advantages(&mut r, &l.critic, l.head, &s.algorithm)?;
    println!("critic pass + eq. 3-6 over {} agent-steps: {:.3} s", r.envs * r.steps * n, t.elapsed().as_secs_f64());
    let b = s.algorithm.batch_windows.min(r.actor_windows.len());
    let a_ids: Vec<usize> = (0..b).collect();
    let c_ids: Vec<usize> = (0..b.min(r.critic_windows.len())).collect();
    let mut stats = UpdateStats::default();
    let mut times = Vec::new();
    for _ in 0..7 {
        let t = Instant::now();
        trainer.learner.minibatch(&r, &a_ids, &c_ids, &s.algorithm, &mut stats)?;
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    println!(
        "PPO minibatch update ({b} windows x {} steps, actor {} / critic {} hidden): {:.1} ms (median of 7)",
        s.algorithm.sequence_length,
        s.algorithm.actor_hidden,
        s.algorithm.critic_hidden,
        median(times)
    );
    if full_iteration {
        let stop = AtomicBool::new(false);
        let t = Instant::now();
        if let Some(rep) = trainer.iterate(&stop)? {
            println!(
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

/// Times the reference script's three cases at each thread count and prints one line each, in
/// the script's format (`scripts/bench-vs-torch.sh` puts the two side by side).
pub fn torch_cases(threads: &[usize], kernels: &str, only: &str) -> Result<()> {
    let kernels: Kernels = match kernels {
        "fused" => Kernels::Fused,
        "stock" => Kernels::Stock,
        other => anyhow::bail!("--kernels must be `fused` or `stock`, not `{other}`"),
    };
    let ceiling = macrpo_core::bench::gemm_ceiling_gflops()?;
    println!("macrpo gemm ceiling: {ceiling:.1} GFLOP/s on one core (512^3 f32 product, best of 20)");
    for &th in threads {
        for case in TORCH_CASES.iter().filter(|c| c.name.contains(only)) {
            let ms = case.time_ms(kernels, th, 10, 50)?;
            let gflops = case.flops() / ms / 1e6;
            println!(
                "macrpo {} {} threads={th} median_ms={ms:.2} gflops={gflops:.1} of_ceiling={:.0}%",
                kernels_name(kernels),
                case.name,
                100.0 * gflops / (ceiling * th as f64)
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
