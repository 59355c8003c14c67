//! Batching: a minibatch's windows gathered from the rollout into host buffers (inputs, start
//! states, mask, and the per-step values each loss needs), the cut of the shuffled windows
//! into minibatches, and the advantage normalisation.

use crate::config::AlgorithmConfig;
use crate::fused::WindowBatch;
use crate::groups::CriticLayout;
use crate::rollout::{Rollout, Window};

/// A minibatch of windows on the host, batch-major (row `b * L + t`).
#[derive(Debug)]
pub struct Batch {
    /// Inputs `[B * L, width]`, zeros on padding.
    pub x: Vec<f32>,
    /// Hidden state at each window's start, `[B, H]`.
    pub h0: Vec<f32>,
    /// Cell state at each window's start, `[B, H]`.
    pub c0: Vec<f32>,
    /// `[B * L]`, 1 for real steps, 0 for padding.
    pub mask: Vec<f32>,
    /// Windows B.
    pub batch: usize,
    /// Window length L.
    pub len: usize,
    /// Input width.
    pub width: usize,
}

impl Batch {
    /// The fused kernels' view of it.
    pub(super) fn view(&self) -> WindowBatch<'_> {
        WindowBatch { x: &self.x, h0: &self.h0, c0: &self.c0, batch: self.batch, len: self.len, reset: None }
    }
}

/// What the actor loss needs of a minibatch besides the actor's outputs.
#[derive(Debug)]
pub(super) struct ActorInputs {
    pub(super) batch: Batch,
    /// `[B * L, width]` actions taken, zeros on padding.
    pub(super) actions: Vec<f32>,
    pub(super) width: usize,
    /// `[B * L]` log-probabilities when the actions were taken.
    pub(super) old: Vec<f32>,
    /// `[B * L]` advantages (normalised if configured).
    pub(super) adv: Vec<f32>,
    /// `[B * L, n]` flags of the allowed actions when the rollout has action masks (padding
    /// rows allow all), else empty: [`crate::policy::mask_logits`] applies them to the logits.
    pub(super) allowed: Vec<bool>,
}

/// What the critic loss needs of a minibatch besides the critic's outputs.
#[derive(Debug)]
pub(super) struct CriticInputs {
    pub(super) batch: Batch,
    /// `[B * L]` value targets.
    pub(super) returns: Vec<f32>,
    /// `[B * L]` values when collected (for value clipping).
    pub(super) old: Vec<f32>,
}

/// Builds inputs, start states and mask of `windows` (ids into `all`).
fn batch_common(
    all: &[Window],
    states: &[f32],
    windows: &[usize],
    seq_len: usize,
    width: usize,
    hidden: usize,
    row: &mut dyn FnMut(usize, &mut [f32]),
) -> Batch {
    let b = windows.len();
    let mut mask = vec![0.0f32; b * seq_len];
    let mut x = vec![0.0f32; b * seq_len * width];
    let mut h0 = Vec::with_capacity(b * hidden);
    let mut c0 = Vec::with_capacity(b * hidden);
    for (j, &w) in windows.iter().enumerate() {
        for (t, &i) in all[w].steps.iter().take(seq_len).enumerate() {
            let at = j * seq_len + t;
            row(i, &mut x[at * width..(at + 1) * width]);
            mask[at] = 1.0;
        }
        let s = &states[w * 2 * hidden..(w + 1) * 2 * hidden];
        h0.extend_from_slice(&s[..hidden]);
        c0.extend_from_slice(&s[hidden..]);
    }
    Batch { x, h0, c0, mask, batch: b, len: seq_len, width }
}

/// Per-step values gathered for a batch, `[B * L]`, zero on padding.
fn gather(all: &[Window], windows: &[usize], seq_len: usize, f: impl Fn(usize) -> f32) -> Vec<f32> {
    let mut out = vec![0.0f32; windows.len() * seq_len];
    for (j, &w) in windows.iter().enumerate() {
        for (t, &i) in all[w].steps.iter().enumerate() {
            out[j * seq_len + t] = f(i);
        }
    }
    out
}

/// Group `g`'s actor window batch (windows `windows` of its list) and its steps' actions, old
/// log-probabilities, advantages and action masks.
pub(super) fn actor_inputs(r: &Rollout, g: usize, windows: &[usize], cfg: &AlgorithmConfig) -> ActorInputs {
    let l = cfg.sequence_length;
    let group = &r.actor[g];
    let spec = &r.plan.groups[g];
    let d = spec.obs_dim;
    let batch = batch_common(&group.windows, &group.states, windows, l, d, group.hidden, &mut |i, out| {
        out.copy_from_slice(r.obs_of(i))
    });
    let aw = spec.head.action_width();
    let mut actions = vec![0.0f32; windows.len() * l * aw];
    for (j, &w) in windows.iter().enumerate() {
        for (t, &i) in group.windows[w].steps.iter().enumerate() {
            actions[(j * l + t) * aw..(j * l + t + 1) * aw].copy_from_slice(r.action_of(i));
        }
    }
    let old = gather(&group.windows, windows, l, |i| r.log_probs[i]);
    let mut adv = gather(&group.windows, windows, l, |i| r.advantages[i]);
    if cfg.normalize_advantages {
        normalize(&mut adv, &batch.mask);
    }
    let mut allowed = Vec::new();
    let mw = spec.head.mask_width();
    if !r.masks.is_empty() && mw > 0 {
        let ms = r.mask_stride;
        allowed = vec![true; windows.len() * l * mw];
        for (j, &w) in windows.iter().enumerate() {
            for (t, &i) in group.windows[w].steps.iter().enumerate() {
                allowed[(j * l + t) * mw..(j * l + t + 1) * mw].copy_from_slice(&r.masks[i * ms..i * ms + mw]);
            }
        }
    }
    ActorInputs { batch, actions, width: aw, old, adv, allowed }
}

/// The critic's window batch (of a critic with `hidden` units reading rows laid out by
/// `layout`) and its steps' returns and old values.
pub(super) fn critic_inputs(
    r: &Rollout,
    windows: &[usize],
    cfg: &AlgorithmConfig,
    layout: &CriticLayout,
    hidden: usize,
) -> CriticInputs {
    let l = cfg.critic_window();
    let batch = batch_common(&r.critic_windows, &r.critic_states, windows, l, layout.width, hidden, &mut |i, out| {
        r.critic_row(i, layout, out)
    });
    let returns = gather(&r.critic_windows, windows, l, |i| r.returns[i]);
    let old = gather(&r.critic_windows, windows, l, |i| r.values[i]);
    CriticInputs { batch, returns, old }
}

/// Part `j` of `len` items cut into `parts` near-equal contiguous parts (every item in one).
pub(super) fn part(len: usize, parts: usize, j: usize) -> std::ops::Range<usize> {
    j * len / parts..(j + 1) * len / parts
}

fn normalize(adv: &mut [f32], mask: &[f32]) {
    let n: f64 = mask.iter().map(|m| *m as f64).sum();
    if n < 2.0 {
        return;
    }
    let mean: f64 = adv.iter().zip(mask).map(|(a, m)| (*a * *m) as f64).sum::<f64>() / n;
    let var: f64 = adv.iter().zip(mask).map(|(a, m)| *m as f64 * (*a as f64 - mean).powi(2)).sum::<f64>() / (n - 1.0);
    let std = var.sqrt() + 1e-8;
    for (a, m) in adv.iter_mut().zip(mask) {
        *a = if *m > 0.0 { ((*a as f64 - mean) / std) as f32 } else { 0.0 };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ppo::losses::eq8_critic_loss;
    use candle_core::{DType, Device, Tensor};

    fn t(v: &[f64]) -> Tensor {
        Tensor::new(v, &Device::Cpu).unwrap()
    }

    #[test]
    fn windows_shorter_than_l_are_padded_and_masked() {
        let all = vec![Window { steps: vec![4, 5, 6] }, Window { steps: vec![9] }];
        let states = vec![0.5f32; 2 * 2 * 3];
        let mut rows = Vec::new();
        let b = batch_common(&all, &states, &[1, 0], 3, 2, 3, &mut |i, out| {
            rows.push(i);
            out.fill(i as f32);
        });
        assert_eq!(b.mask, vec![1.0, 0.0, 0.0, 1.0, 1.0, 1.0]);
        // Padding rows are zeros, real rows hold their step's data (row b * L + t).
        assert_eq!(b.x, vec![9.0, 9.0, 0.0, 0.0, 0.0, 0.0, 4.0, 4.0, 5.0, 5.0, 6.0, 6.0]);
        assert_eq!(rows, vec![9, 4, 5, 6]);
        let mask = Tensor::from_slice(&b.mask, 6, &Device::Cpu).unwrap().to_dtype(DType::F64).unwrap();
        // Masked steps do not move the loss.
        let v = t(&[1.0, 100.0, -7.0, 1.0, 1.0, 1.0]);
        let r = t(&[0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        let loss = eq8_critic_loss(&v, &r, &r, &mask, 0.0).unwrap().to_scalar::<f64>().unwrap();
        assert_eq!(loss, 1.0);
    }

    #[test]
    fn minibatch_parts_cover_every_window_once() {
        for (len, parts) in [(8, 4), (6, 4), (3750, 119), (50_000, 36), (5, 5)] {
            let mut seen = vec![0; len];
            for j in 0..parts {
                part(len, parts, j).for_each(|i| seen[i] += 1);
            }
            assert!(seen.iter().all(|c| *c == 1), "{len} in {parts}");
        }
    }
}
