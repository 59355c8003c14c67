//! The actor and critic losses (eq. 7 and 8) with their gradients, on the host: the fused
//! path's twin of [`crate::ppo::eq7_actor_loss`] and [`crate::ppo::eq8_critic_loss`] (which stay
//! the reference, on candle's tape, for the stock path and in the tests here).
//!
//! Why by hand: on candle, a minibatch's two losses and their backward are some 80 small tensor
//! ops, each allocating, on one thread while the other waits (their share of a minibatch:
//! BENCHMARKS.md). Here each is one pass over the steps.
//!
//! The per-step arithmetic is f32, as candle's on f32 nets, so that ties between the clipped and
//! unclipped terms fall where they fall there; at a tie the gradient is split in half between
//! the two, as candle's `minimum`/`maximum` split it. Sums over steps are f64.

use crate::policy::ActionHead;

const LOG_2PI: f32 = 1.837_877_1;

/// Eq. 7 on the host for one minibatch of `N` steps.
#[derive(Debug, Clone, Default)]
pub struct ActorObjective {
    /// The loss: minus the clipped surrogate minus `entropy_coef` times the entropy, both
    /// averaged over the unmasked steps.
    pub loss: f64,
    /// The mean entropy over the unmasked steps.
    pub entropy: f64,
    /// `[N]` log-probabilities of the taken actions under the current policy.
    pub log_probs: Vec<f32>,
    /// `[N, outputs]` gradient of the loss for the actor's outputs.
    pub d_out: Vec<f32>,
    /// `[dim]` gradient for the Gaussian log-std (empty for categorical heads).
    pub d_log_std: Vec<f32>,
}

/// The inputs of eq. 7 on the host: `N = old.len()` steps.
#[derive(Debug, Clone, Copy)]
pub struct ActorTerms<'a> {
    /// The action head.
    pub head: ActionHead,
    /// `[N, head.outputs()]` actor outputs (means, or logits).
    pub out: &'a [f32],
    /// `[N, head.action_width()]` actions taken (indices as floats for categorical heads).
    pub actions: &'a [f32],
    /// `[dim]` Gaussian log-std (ignored for categorical heads).
    pub log_std: &'a [f32],
    /// `[N]` log-probabilities when the actions were taken.
    pub old: &'a [f32],
    /// `[N]` advantages.
    pub adv: &'a [f32],
    /// `[N]` 1 for real steps, 0 for padding.
    pub mask: &'a [f32],
    /// PPO clip range epsilon.
    pub clip: f64,
    /// Entropy bonus coefficient.
    pub entropy_coef: f64,
}

/// `d min(a, b) / da` as candle's backward gives it: 1 where `a` is smaller, half at a tie.
#[inline]
fn min_weight(a: f32, b: f32) -> f32 {
    if a < b {
        1.0
    } else if a == b {
        0.5
    } else {
        0.0
    }
}

/// `clamp(x, lo, hi)` and its derivative as candle computes it (`maximum(lo)` then
/// `minimum(hi)`, each splitting the gradient at a tie).
#[inline]
fn clamp_with_derivative(x: f32, lo: f32, hi: f32) -> (f32, f32) {
    let above = x.max(lo);
    let d_lo = if x > lo {
        1.0
    } else if x == lo {
        0.5
    } else {
        0.0
    };
    let d_hi = min_weight(above, hi);
    (above.min(hi), d_lo * d_hi)
}

/// Steps per parallel block of [`eq7_actor_objective`]: the blocks' sums are added in block
/// order, so the result does not depend on the thread count.
const BLOCK: usize = 256;

/// One block's sums: clipped surrogate, entropy, log-std gradient.
#[derive(Debug, Default)]
struct BlockSums {
    surrogate: f64,
    entropy: f64,
    d_log_std: Vec<f64>,
}

/// Eq. 7 (PPO's clipped surrogate with the entropy bonus) and its gradients, on the host, in
/// parallel over blocks of steps on the caller's rayon threads.
pub fn eq7_actor_objective(t: &ActorTerms<'_>) -> ActorObjective {
    use rayon::prelude::*;
    let n = t.old.len();
    let outs = t.head.outputs();
    let count = t.mask.iter().map(|m| f64::from(*m)).sum::<f64>().max(1.0);
    let dims = match t.head {
        ActionHead::Gaussian { dim } => dim,
        ActionHead::Categorical { .. } => 0,
    };
    let mut log_probs = vec![0.0f32; n];
    let mut d_out = vec![0.0f32; n * outs];
    let sums: Vec<BlockSums> = log_probs
        .par_chunks_mut(BLOCK)
        .zip(d_out.par_chunks_mut(BLOCK * outs))
        .enumerate()
        .map(|(b, (lp, d))| block(t, b * BLOCK, lp, d, count, dims))
        .collect();
    let (mut surrogate, mut entropy, mut d_log_std) = (0.0f64, 0.0f64, vec![0.0f64; dims]);
    for b in sums {
        surrogate += b.surrogate;
        entropy += b.entropy;
        for (d, s) in d_log_std.iter_mut().zip(b.d_log_std) {
            *d += s;
        }
    }
    let entropy = entropy / count;
    ActorObjective {
        loss: -(surrogate / count + t.entropy_coef * entropy),
        entropy,
        log_probs,
        d_out,
        d_log_std: d_log_std.into_iter().map(|d| d as f32).collect(),
    }
}

/// Steps `first..first + log_probs.len()` of eq. 7: their log-probabilities and output
/// gradients into the slices, their sums returned.
fn block(
    t: &ActorTerms<'_>,
    first: usize,
    log_probs: &mut [f32],
    d_out: &mut [f32],
    count: f64,
    dims: usize,
) -> BlockSums {
    let outs = t.head.outputs();
    let (lo, hi) = ((1.0 - t.clip) as f32, (1.0 + t.clip) as f32);
    // The entropy term's gradient per unmasked step: d(-c * mean entropy) / d(entropy_i).
    let d_ent = (-t.entropy_coef / count) as f32;
    let sigma: Vec<f32> = t.log_std.iter().take(dims).map(|l| l.exp()).collect();
    let gaussian_entropy: f32 = t.log_std.iter().take(dims).map(|l| l + (0.5 + 0.5 * LOG_2PI)).sum();
    let mut sums = BlockSums { d_log_std: vec![0.0; dims], ..BlockSums::default() };
    // A categorical row's log-softmax, computed once.
    let mut log_softmax = vec![0.0f32; outs];
    for (j, (lp, d_row)) in log_probs.iter_mut().zip(d_out.chunks_exact_mut(outs)).enumerate() {
        let i = first + j;
        let row = &t.out[i * outs..(i + 1) * outs];
        let (logp, ent) = match t.head {
            ActionHead::Gaussian { dim } => {
                let a = &t.actions[i * dim..(i + 1) * dim];
                let mut logp = 0.0f32;
                for k in 0..dim {
                    let z = (a[k] - row[k]) / sigma[k];
                    logp += -0.5 * z * z - t.log_std[k] - 0.5 * LOG_2PI;
                }
                (logp, gaussian_entropy)
            }
            ActionHead::Categorical { .. } => {
                let max = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
                let log_z = max + row.iter().map(|v| (v - max).exp()).sum::<f32>().ln();
                let mut ent = 0.0f32;
                for (l, v) in log_softmax.iter_mut().zip(row) {
                    *l = v - log_z;
                    ent -= l.exp() * *l;
                }
                let chosen = (t.actions[i] as usize).min(outs.saturating_sub(1));
                (log_softmax[chosen], ent)
            }
        };
        *lp = logp;
        let m = t.mask[i];
        let ratio = (logp - t.old[i]).exp();
        let unclipped = ratio * t.adv[i];
        let (clamped, d_clamp) = clamp_with_derivative(ratio, lo, hi);
        let clipped = clamped * t.adv[i];
        sums.surrogate += f64::from(m * unclipped.min(clipped));
        sums.entropy += f64::from(m * ent);
        if m == 0.0 {
            d_row.fill(0.0);
            continue;
        }
        // d loss / d logp_i: minus the surrogate's derivative for the ratio, times the ratio.
        let w = min_weight(unclipped, clipped);
        let d_ratio = w * t.adv[i] + (1.0 - w) * t.adv[i] * d_clamp;
        let g = -(m / count as f32) * d_ratio * ratio;
        let e = d_ent * m;
        match t.head {
            ActionHead::Gaussian { dim } => {
                let a = &t.actions[i * dim..(i + 1) * dim];
                for k in 0..dim {
                    let z = (a[k] - row[k]) / sigma[k];
                    d_row[k] = g * z / sigma[k];
                    sums.d_log_std[k] += f64::from(g * (z * z - 1.0)) + f64::from(e);
                }
            }
            ActionHead::Categorical { .. } => {
                let chosen = (t.actions[i] as usize).min(outs.saturating_sub(1));
                for (j, (d, l)) in d_row.iter_mut().zip(&log_softmax).enumerate() {
                    let p = l.exp();
                    let pick = if j == chosen { 1.0 } else { 0.0 };
                    // d logp / d o_j = [j = a] - p_j; d H / d o_j = -p_j (log p_j + H).
                    *d = g * (pick - p) + e * (-p * (l + ent));
                }
            }
        }
    }
    sums
}

/// Eq. 8 (the critic's squared error, PPO2's clipped form for `value_clip > 0`) on the host:
/// the loss and its gradient for the values `[N]`.
pub fn eq8_critic_objective(
    values: &[f32],
    targets: &[f32],
    old_values: &[f32],
    mask: &[f32],
    value_clip: f64,
) -> (f64, Vec<f32>) {
    let count = mask.iter().map(|m| f64::from(*m)).sum::<f64>().max(1.0);
    let c = value_clip as f32;
    let mut loss = 0.0f64;
    let mut d = vec![0.0f32; values.len()];
    for i in 0..values.len() {
        let (v, r, m) = (values[i], targets[i], mask[i]);
        let diff = v - r;
        let err = diff * diff;
        let scale = m / count as f32;
        if value_clip > 0.0 {
            let (step, d_step) = clamp_with_derivative(v - old_values[i], -c, c);
            let clipped = old_values[i] + step - r;
            let err_clipped = clipped * clipped;
            loss += f64::from(m * err.max(err_clipped));
            // max(a, b) = -min(-a, -b): the same tie split.
            let w = min_weight(-err, -err_clipped);
            d[i] = scale * (w * 2.0 * diff + (1.0 - w) * 2.0 * clipped * d_step);
        } else {
            loss += f64::from(m * err);
            d[i] = scale * 2.0 * diff;
        }
    }
    (loss / count, d)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ppo::{eq7_actor_loss, eq8_critic_loss};
    use candle_core::{Device, Tensor, Var};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn close(got: &[f32], want: &[f32], what: &str) {
        let scale = want.iter().fold(1e-6f32, |m, v| m.max(v.abs()));
        for (g, w) in got.iter().zip(want) {
            assert!((g - w).abs() <= 1e-5 * scale, "{what}: {g} vs {w} (scale {scale})");
        }
    }

    /// The candle reference (eq. 7 through `ActionHead::log_prob_entropy`) and its gradients.
    fn reference(t: &ActorTerms<'_>) -> (f64, f64, Vec<f32>, Vec<f32>, Vec<f32>) {
        let dev = Device::Cpu;
        let n = t.old.len();
        let out = Var::from_tensor(&Tensor::from_slice(t.out, (n, t.head.outputs()), &dev).unwrap()).unwrap();
        let log_std = Var::from_tensor(&Tensor::from_slice(t.log_std, t.log_std.len(), &dev).unwrap()).unwrap();
        let act = Tensor::from_slice(t.actions, (n, t.head.action_width()), &dev).unwrap();
        let ls = matches!(t.head, ActionHead::Gaussian { .. }).then(|| log_std.as_tensor());
        let (logp, ent) = t.head.log_prob_entropy(out.as_tensor(), &act, ls).unwrap();
        let v = |x: &[f32]| Tensor::from_slice(x, n, &dev).unwrap();
        let (loss, _, entropy) =
            eq7_actor_loss(&logp, &v(t.old), &v(t.adv), &ent, &v(t.mask), t.clip, t.entropy_coef).unwrap();
        let g = loss.backward().unwrap();
        let flat = |x: Option<&Tensor>, len: usize| match x {
            Some(x) => x.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
            None => vec![0.0; len],
        };
        (
            f64::from(loss.to_scalar::<f32>().unwrap()),
            f64::from(entropy.to_scalar::<f32>().unwrap()),
            logp.to_vec1::<f32>().unwrap(),
            flat(g.get(out.as_tensor()), n * t.head.outputs()),
            flat(g.get(log_std.as_tensor()), t.log_std.len()),
        )
    }

    #[test]
    fn eq7_on_the_host_equals_candle() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        // More steps than one parallel block.
        let n = 700;
        for head in [ActionHead::Gaussian { dim: 3 }, ActionHead::Categorical { n: 5 }] {
            let out: Vec<f32> = (0..n * head.outputs()).map(|_| rng.random_range(-2.0..2.0)).collect();
            let actions: Vec<f32> = match head {
                ActionHead::Gaussian { dim } => (0..n * dim).map(|_| rng.random_range(-2.0..2.0)).collect(),
                ActionHead::Categorical { n: k } => (0..n).map(|_| rng.random_range(0..k) as f32).collect(),
            };
            let log_std = vec![-0.3f32, 0.1, 0.4];
            // Old log-probs near the new ones, so ratios fall inside, outside and on the clip range;
            // exactly the current log-prob for the first steps (ratio 1: a tie of the two terms).
            let mut t = ActorTerms {
                head,
                out: &out,
                actions: &actions,
                log_std: &log_std,
                old: &[],
                adv: &[],
                mask: &[],
                clip: 0.2,
                entropy_coef: 0.01,
            };
            let current =
                eq7_actor_objective(&ActorTerms { old: &vec![0.0; n], adv: &vec![0.0; n], mask: &vec![1.0; n], ..t })
                    .log_probs;
            let old: Vec<f32> = current
                .iter()
                .enumerate()
                .map(|(i, l)| if i < 10 { *l } else { l + rng.random_range(-0.5..0.5) })
                .collect();
            let adv: Vec<f32> = (0..n).map(|_| rng.random_range(-2.0..2.0)).collect();
            let mask: Vec<f32> = (0..n).map(|i| if i % 7 == 3 { 0.0 } else { 1.0 }).collect();
            (t.old, t.adv, t.mask) = (&old, &adv, &mask);
            let got = eq7_actor_objective(&t);
            let (loss, entropy, logp, d_out, d_log_std) = reference(&t);
            assert!((got.loss - loss).abs() <= 1e-5 * loss.abs().max(1.0), "{head:?}: loss {} vs {loss}", got.loss);
            assert!((got.entropy - entropy).abs() <= 1e-5 * entropy.abs().max(1.0));
            close(&got.log_probs, &logp, "log-probs");
            close(&got.d_out, &d_out, "output gradient");
            if matches!(head, ActionHead::Gaussian { .. }) {
                close(&got.d_log_std, &d_log_std, "log-std gradient");
            }
        }
    }

    #[test]
    fn eq8_on_the_host_equals_candle() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let n = 300;
        let values: Vec<f32> = (0..n).map(|_| rng.random_range(-3.0..3.0)).collect();
        let targets: Vec<f32> = (0..n).map(|_| rng.random_range(-3.0..3.0)).collect();
        // Some old values equal to the new (no clipping), some far (clipped).
        let old: Vec<f32> = values
            .iter()
            .enumerate()
            .map(|(i, v)| if i % 5 == 0 { *v } else { v + rng.random_range(-1.0..1.0) })
            .collect();
        let mask: Vec<f32> = (0..n).map(|i| if i % 9 == 4 { 0.0 } else { 1.0 }).collect();
        let dev = Device::Cpu;
        for clip in [0.0, 0.2] {
            let (loss, d) = eq8_critic_objective(&values, &targets, &old, &mask, clip);
            let v = Var::from_tensor(&Tensor::from_slice(&values, n, &dev).unwrap()).unwrap();
            let t = |x: &[f32]| Tensor::from_slice(x, n, &dev).unwrap();
            let want = eq8_critic_loss(v.as_tensor(), &t(&targets), &t(&old), &t(&mask), clip).unwrap();
            let want_d = want.backward().unwrap().get(v.as_tensor()).unwrap().to_vec1::<f32>().unwrap();
            let want = f64::from(want.to_scalar::<f32>().unwrap());
            assert!((loss - want).abs() <= 1e-5 * want.abs().max(1.0), "clip {clip}: {loss} vs {want}");
            close(&d, &want_d, "value gradient");
        }
    }
}
