use macrpo_core::{AlgorithmConfig, EvalPolicy, RunConfig, Trainer};
use macrpo_native::{Navigation, NavigationConfig};
use std::sync::atomic::AtomicBool;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let iters: usize = args.get(1).map(|s| s.parse().unwrap()).unwrap_or(5);
    let steps: usize = args.get(2).map(|s| s.parse().unwrap()).unwrap_or(250);
    let batch: usize = args.get(3).map(|s| s.parse().unwrap()).unwrap_or(150);
    let algo = AlgorithmConfig { batch_windows: batch, lr_schedule: macrpo_core::config::LrSchedule::Constant, ..Default::default() };
    let run = RunConfig { envs: 20, steps_per_iteration: steps, iterations: iters, ..Default::default() };
    let make = |_i: usize| -> macrpo_core::Result<Box<dyn macrpo_env::MultiAgentEnv>> {
        Ok(Box::new(Navigation::new(NavigationConfig::default()).unwrap()))
    };
    let mut tr = Trainer::new(algo, run, &make).unwrap();
    let r = tr.evaluate(100, EvalPolicy::Random).unwrap();
    println!("random {:.1} ± {:.1}", r.mean, r.std);
    let r = tr.evaluate(100, EvalPolicy::Deterministic).unwrap();
    println!("init {:.1} ± {:.1}", r.mean, r.std);
    let stop = AtomicBool::new(false);
    for _ in 0..iters {
        let rep = tr.iterate(&stop).unwrap().unwrap();
        let e = rep.eval.unwrap();
        println!("it {} eval {:.1}±{:.1} train {:.1} roll {:.2}s adv {:.2}s upd {:.2}s ({} mb) eval {:.2}s aloss {:.3} closs {:.3} ent {:.3} kl {:.4} clip {:.3} gn {:.2}/{:.2}",
            rep.iteration, e.mean, e.std, rep.train_score, rep.rollout_s, rep.advantage_s, rep.update_s, rep.update.minibatches, rep.eval_s,
            rep.update.actor_loss, rep.update.critic_loss, rep.update.entropy, rep.update.approx_kl, rep.update.clip_fraction, rep.update.actor_grad_norm, rep.update.critic_grad_norm);
    }
}
