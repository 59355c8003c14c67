//! The fused CPU kernels against the stock candle path (the reference): outputs and the
//! gradients of every parameter on random shapes, initial states, window resets and chunkings.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use candle_core::{DType, Device, Tensor};
use macrpo_core::fused::{HostNet, StepScratch, WindowBatch, WindowCache};
use macrpo_core::nn::{LstmState, Net};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

mod common;

struct Case {
    batch: usize,
    len: usize,
    n_in: usize,
    hidden: usize,
    n_out: usize,
    recurrent: bool,
    resets: bool,
}

fn random(rng: &mut ChaCha8Rng, n: usize, scale: f64) -> Vec<f64> {
    (0..n).map(|_| rng.random_range(-scale..scale)).collect()
}

/// Relative error of `got` against `want`: largest element error over the largest magnitude.
fn rel_error(got: &[f32], want: &[f64]) -> f64 {
    let scale = want.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-12);
    got.iter().zip(want).fold(0.0f64, |m, (g, w)| m.max((*g as f64 - w).abs())) / scale
}

/// `cache` carries the buffers of earlier cases (other shapes): stale contents must not leak.
fn run(case: &Case, seed: u64, cache: &mut WindowCache) {
    let dev = Device::Cpu;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let Case { batch: b, len: l, n_in, hidden: hd, n_out, .. } = *case;
    // The reference in f64, so the comparison measures the fused kernel's f32 error alone.
    let net = Net::new(seed, n_in, hd, n_out, case.recurrent, 1.0, DType::F64, &dev).unwrap();
    let x = random(&mut rng, b * l * n_in, 2.0);
    let h0 = random(&mut rng, b * hd, 0.9);
    let c0 = random(&mut rng, b * hd, 2.0);
    let reset: Vec<bool> = (0..b * l).map(|_| case.resets && rng.random_bool(0.25)).collect();
    let w_loss = random(&mut rng, b * l * n_out, 1.0);

    // Stock: step by step, zeroing the state where a window resets; loss = sum(out * w_loss).
    let xt = Tensor::from_vec(x.clone(), (b, l, n_in), &dev).unwrap();
    let mut s = LstmState {
        h: Tensor::from_vec(h0.clone(), (b, hd), &dev).unwrap(),
        c: Tensor::from_vec(c0.clone(), (b, hd), &dev).unwrap(),
    };
    let mut outs = Vec::new();
    for t in 0..l {
        let keep: Vec<f64> = (0..b).map(|q| if reset[q * l + t] { 0.0 } else { 1.0 }).collect();
        let keep = Tensor::from_vec(keep, (b, 1), &dev).unwrap();
        s = LstmState { h: s.h.broadcast_mul(&keep).unwrap(), c: s.c.broadcast_mul(&keep).unwrap() };
        let (y, next) = net.step(&xt.narrow(1, t, 1).unwrap().squeeze(1).unwrap(), &s).unwrap();
        outs.push(y);
        s = next;
    }
    let out = Tensor::stack(&outs, 1).unwrap().reshape((b * l, n_out)).unwrap();
    let wt = Tensor::from_vec(w_loss.clone(), (b * l, n_out), &dev).unwrap();
    let grads = (&out * &wt).unwrap().sum_all().unwrap().backward().unwrap();
    let want_out = out.flatten_all().unwrap().to_vec1::<f64>().unwrap();

    // Fused.
    let f32s = |v: &[f64]| v.iter().map(|a| *a as f32).collect::<Vec<f32>>();
    let host = HostNet::from_net(&net).unwrap();
    let (xf, h0f, c0f) = (f32s(&x), f32s(&h0), f32s(&c0));
    let batch = WindowBatch {
        x: &xf,
        h0: &h0f,
        c0: &c0f,
        batch: b,
        len: l,
        reset: if case.resets { Some(&reset) } else { None },
    };
    host.forward(&batch, cache).unwrap();
    let got_out = cache.outputs();
    let e = rel_error(&got_out, &want_out);
    assert!(e < 1e-5, "outputs differ by {e:e}");
    let got = host.backward(&batch, cache, &f32s(&w_loss)).unwrap().clone();
    let params = net.params();
    assert_eq!(got.len(), params.len());
    for (p, g) in params.iter().zip(&got) {
        let want = grads.get(p.var.as_tensor()).unwrap().flatten_all().unwrap().to_vec1::<f64>().unwrap();
        assert_eq!(g.len(), want.len(), "{}", p.name);
        let e = rel_error(g, &want);
        assert!(e < 1e-5, "gradient of {} differs by {e:e}", p.name);
    }
    // The backward used up the forward (its gate activations became their gradients).
    assert!(host.backward(&batch, cache, &f32s(&w_loss)).is_err(), "a second backward on one forward");

    // Without resets, stepping one row block at a time gives the window's outputs.
    if !case.resets {
        let (mut h, mut c) = (h0f.clone(), c0f.clone());
        let mut scratch = StepScratch::default();
        let mut y = vec![0.0f32; b * n_out];
        for t in 0..l {
            let xs: Vec<f32> = (0..b).flat_map(|q| xf[(q * l + t) * n_in..(q * l + t + 1) * n_in].to_vec()).collect();
            host.step(&xs, b, &mut h, &mut c, &mut y, &mut scratch).unwrap();
            for q in 0..b {
                for o in 0..n_out {
                    let w = got_out[(q * l + t) * n_out + o];
                    assert!((y[q * n_out + o] - w).abs() <= 1e-6 * w.abs().max(1.0));
                }
            }
        }
    }
}

fn cases() -> Vec<Case> {
    let c = |batch, len, n_in, hidden, n_out, recurrent, resets| Case {
        batch,
        len,
        n_in,
        hidden,
        n_out,
        recurrent,
        resets,
    };
    vec![
        c(1, 1, 3, 4, 2, true, false),
        c(5, 3, 7, 8, 1, true, false),
        c(37, 4, 18, 16, 5, true, false),
        c(23, 6, 6, 12, 3, true, true),
        c(64, 9, 36, 32, 1, true, true),
        c(17, 5, 9, 16, 4, false, false),
    ]
}

#[test]
fn fused_equals_stock_on_random_shapes() {
    let mut cache = WindowCache::default();
    for (j, case) in cases().iter().enumerate() {
        run(case, 100 + j as u64, &mut cache);
    }
    // Again, largest first, so every buffer shrinks and grows with stale data in it.
    for (j, case) in cases().iter().enumerate().rev() {
        run(case, 300 + j as u64, &mut cache);
    }
}

#[test]
fn fused_equals_stock_when_chunked_over_threads() {
    // Three threads cut the batch into three chunks whose gradients are summed.
    let pool = rayon::ThreadPoolBuilder::new().num_threads(3).build().unwrap();
    pool.install(|| {
        let mut cache = WindowCache::default();
        for (j, case) in cases().iter().enumerate().skip(2) {
            run(case, 200 + j as u64, &mut cache);
        }
    });
}

#[test]
fn learner_gradients_fused_equal_stock_on_the_reference_cases() {
    // The whole minibatch as the learner computes it (batching, heads, eq. 7 and 8 losses):
    // both implementations on f32 nets with the same weights and data.
    use macrpo_core::bench::TORCH_CASES;
    use macrpo_core::config::Kernels;
    for case in TORCH_CASES {
        let (cfg, mut fused, r) = case.setup(Kernels::Fused, 2, 7).unwrap();
        let (cfg_s, mut stock, _) = case.setup(Kernels::Stock, 2, 7).unwrap();
        let ids: Vec<usize> = (0..case.batch).collect();
        let f = fused.minibatch_gradients(&r, &[&ids], &ids, &cfg).unwrap();
        let s = stock.minibatch_gradients(&r, &[&ids], &ids, &cfg_s).unwrap();
        let (fa, fc, fs, fv) = (f.actor[0].clone().unwrap(), f.critic, f.actor_stats, f.critic_loss);
        let (sa, sc, ss, sv) = (s.actor[0].clone().unwrap(), s.critic, s.actor_stats, s.critic_loss);
        assert!(
            (fs.loss - ss.loss).abs() <= 1e-5 * ss.loss.abs().max(1.0),
            "{}: actor loss {fs:?} vs {ss:?}",
            case.name
        );
        assert!((fv - sv).abs() <= 1e-5 * sv.abs().max(1.0), "{}: critic loss {fv} vs {sv}", case.name);
        let names: Vec<String> =
            fused.actors[0].opt.params().iter().chain(fused.critic_opt.params()).map(|p| p.name.clone()).collect();
        for ((f, s), name) in fa.iter().chain(&fc).zip(sa.iter().chain(&sc)).zip(names) {
            let f = f.flatten_all().unwrap().to_vec1::<f32>().unwrap();
            let s: Vec<f64> = s.flatten_all().unwrap().to_vec1::<f32>().unwrap().iter().map(|v| *v as f64).collect();
            let e = rel_error(&f, &s);
            assert!(e < 1e-5, "{}: gradient of {name} differs by {e:e}", case.name);
        }
    }
}

#[test]
fn a_session_of_minibatches_equals_minibatches_one_by_one() {
    // A session keeps host copies of the weights between minibatches; each minibatch on its
    // own copies them out of the nets afresh. Both must train the same nets, bit for bit.
    use macrpo_core::bench::TORCH_CASES;
    use macrpo_core::config::Kernels;
    use macrpo_core::ppo::UpdateStats;
    for case in &TORCH_CASES[..2] {
        let (cfg, mut one_by_one, r) = case.setup(Kernels::Fused, 2, 11).unwrap();
        let (_, mut in_session, _) = case.setup(Kernels::Fused, 2, 11).unwrap();
        let ids: Vec<usize> = (0..case.batch).collect();
        let (mut s1, mut s2) = (UpdateStats::default(), UpdateStats::default());
        let mut session = in_session.session();
        for _ in 0..3 {
            one_by_one.minibatch(&r, &[&ids], &ids, &cfg, &mut s1).unwrap();
            session.minibatch(&r, &[&ids], &ids, &cfg, &mut s2).unwrap();
        }
        drop(session);
        assert_eq!(s1, s2, "{}", case.name);
        let params = |l: &macrpo_core::ppo::Learner| -> Vec<Vec<f32>> {
            l.actors[0]
                .opt
                .params()
                .iter()
                .chain(l.critic_opt.params())
                .map(|p| p.var.as_tensor().flatten_all().unwrap().to_vec1::<f32>().unwrap())
                .collect()
        };
        let (a, b) = (params(&one_by_one), params(&in_session));
        assert!(a.iter().all(|x| x.iter().all(|v| v.is_finite())));
        assert_eq!(a, b, "{}: the weights differ", case.name);
        // And training moved them.
        let (_, fresh, _) = case.setup(Kernels::Fused, 2, 11).unwrap();
        assert_ne!(params(&fresh), a, "{}", case.name);
    }
}

#[test]
fn a_failed_paired_forward_leaves_no_cache_to_run_backward() {
    // The second net's batch is malformed: the paired forward fails after preparing the first
    // cache, which must then refuse a backward rather than run on stale activations.
    use macrpo_core::fused::Pass;
    let dev = Device::Cpu;
    let a = Net::new(1, 3, 16, 2, true, 1.0, DType::F32, &dev).unwrap();
    let b = Net::new(2, 3, 16, 1, true, 1.0, DType::F32, &dev).unwrap();
    let (ha, hb) = (HostNet::from_net(&a).unwrap(), HostNet::from_net(&b).unwrap());
    let (x, h0, c0) = (vec![0.1f32; 4 * 2 * 3], vec![0.0f32; 4 * 16], vec![0.0f32; 4 * 16]);
    let good = WindowBatch { x: &x, h0: &h0, c0: &c0, batch: 4, len: 2, reset: None };
    let bad = WindowBatch { x: &x[..5], ..good };
    let mut ca = WindowCache::default();
    ha.forward(&good, &mut ca).unwrap();
    let mut cb = WindowCache::default();
    let paired = HostNet::forward_pair(
        Pass { net: &ha, batch: &good, cache: &mut ca },
        Pass { net: &hb, batch: &bad, cache: &mut cb },
    );
    assert!(paired.is_err());
    assert!(ha.backward(&good, &mut ca, &[0.0; 4 * 2 * 2]).is_err());
}

/// Two groups (masked categorical and Gaussian) with lives that join and leave: the fused
/// minibatch gives the stock one's gradients, losses included (the fused path runs every group).
#[test]
fn two_groups_with_masks_fused_equal_stock() {
    use common::relay::Relay;
    use macrpo_core::config::{AlgorithmConfig, Kernels};
    use macrpo_core::groups::GroupPlan;
    use macrpo_core::ppo::Learner;
    use macrpo_core::rollout::{self, ActorRef};
    use macrpo_env::{MultiAgentEnv, VecEnv};
    let envs: Vec<Box<dyn MultiAgentEnv>> =
        (0..4).map(|_| Box::new(Relay::default()) as Box<dyn MultiAgentEnv>).collect();
    let mut vec = VecEnv::new(envs).unwrap();
    vec.reset_all(&[1, 2, 3, 4]).unwrap();
    let cfg = AlgorithmConfig { actor_hidden: 16, critic_hidden: 16, sequence_length: 4, ..Default::default() };
    let cfg_s = AlgorithmConfig { kernels: Kernels::Stock, ..cfg.clone() };
    let plan = GroupPlan::resolve(vec.spec(), &cfg).unwrap();
    let mut fused = Learner::new(&cfg, &plan, 7, DType::F32).unwrap();
    let mut stock = Learner::new(&cfg_s, &plan, 7, DType::F32).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let mut r = rollout::collect(&mut vec, &ActorRef::of(&fused).unwrap(), 30, 4, &mut rng).unwrap();
    r.agent_order = rollout::agent_orders(4, 3, true, &mut rng);
    rollout::evaluate_critic_and_advantages(&mut r, &fused.critic, &fused.layout, &cfg).unwrap();
    for (i, lp) in r.log_probs.iter_mut().enumerate() {
        *lp += [0.05, -0.08, 0.5, -0.03][i % 4];
    }
    let ids: Vec<Vec<usize>> = r.actor.iter().map(|g| (0..g.windows.len()).collect()).collect();
    let a_ids: Vec<&[usize]> = ids.iter().map(Vec::as_slice).collect();
    let c_ids: Vec<usize> = (0..r.critic_windows.len()).collect();
    let f = fused.minibatch_gradients(&r, &a_ids, &c_ids, &cfg).unwrap();
    let s = stock.minibatch_gradients(&r, &a_ids, &c_ids, &cfg_s).unwrap();
    let named = |st: &macrpo_core::ppo::ActorStats| {
        [("loss", st.loss), ("entropy", st.entropy), ("approx_kl", st.approx_kl), ("clip_fraction", st.clip_fraction)]
    };
    for ((k, x), (_, y)) in named(&f.actor_stats).into_iter().zip(named(&s.actor_stats)) {
        assert!((x - y).abs() <= 1e-5 * y.abs().max(1.0), "actor {k}: {x} vs {y}");
    }
    assert!((f.critic_loss - s.critic_loss).abs() <= 1e-5 * s.critic_loss.abs().max(1.0));
    let mut compared = 0;
    for (g, (fa, sa)) in f.actor.iter().zip(&s.actor).enumerate() {
        let (fa, sa) = (fa.as_ref().unwrap(), sa.as_ref().unwrap());
        let names = fused.actors[g].opt.params().iter().map(|p| p.name.clone());
        for ((x, y), name) in fa.iter().zip(sa).zip(names) {
            let x = x.flatten_all().unwrap().to_vec1::<f32>().unwrap();
            let y: Vec<f64> = y.flatten_all().unwrap().to_vec1::<f32>().unwrap().iter().map(|v| *v as f64).collect();
            let e = rel_error(&x, &y);
            assert!(e < 1e-5, "group {g}: gradient of {name} differs by {e:e}");
            compared += 1;
        }
    }
    for (x, y) in f.critic.iter().zip(&s.critic) {
        let x = x.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        let y: Vec<f64> = y.flatten_all().unwrap().to_vec1::<f32>().unwrap().iter().map(|v| *v as f64).collect();
        assert!(rel_error(&x, &y) < 1e-5);
    }
    assert!(compared >= 10, "both groups' actors compared");
}
