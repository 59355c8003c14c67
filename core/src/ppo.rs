//! The PPO update: minibatches of windows, the clipped surrogate with entropy bonus (eq. 7),
//! the value loss (eq. 8), global grad-norm clipping and Adam, separately for actor and critic.

use crate::config::{AlgorithmConfig, Kernels};
use crate::fused::objective::{ActorTerms, eq7_actor_objective, eq8_critic_objective};
use crate::fused::{HostNet, Pass, WindowBatch, WindowCache};
use crate::nn::{LstmState, Net, Param};
use crate::policy::ActionHead;
use crate::rollout::{Rollout, Window, critic_input_width, shuffled};
use crate::{CoreError, Result};
use candle_core::{DType, Device, Tensor, Var};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, Ordering};

/// Adam with PyTorch's defaults (betas 0.9, 0.999, eps 1e-8, no weight decay). Written here
/// rather than taken from candle because candle's optimizer keeps its moments private, and a
/// checkpoint must hold them. The moments live on the host at the parameters' precision (as
/// PyTorch computes them), and each step is one host loop per parameter, the parameters in
/// parallel: cheaper than the dozen candle ops per parameter it replaces, and, with the moments
/// kept on the host, one copy of each weight in and out instead of four tensors built and read
/// back per parameter (0.55 of a 12.6 ms 64 x 40 minibatch before, measured).
#[derive(Debug)]
pub struct Adam {
    params: Vec<Param>,
    m: Vec<Moment>,
    v: Vec<Moment>,
    /// Steps taken.
    pub step: u64,
    /// Current learning rate.
    pub lr: f64,
}

/// One moment of one parameter, flattened, at the parameter's precision.
#[derive(Debug, Clone)]
enum Moment {
    F32(Vec<f32>),
    F64(Vec<f64>),
}

impl Moment {
    fn zeros(t: &Tensor) -> Self {
        match t.dtype() {
            DType::F64 => Moment::F64(vec![0.0; t.elem_count()]),
            _ => Moment::F32(vec![0.0; t.elem_count()]),
        }
    }

    fn to_tensor(&self, like: &Tensor) -> Result<Tensor> {
        Ok(match self {
            Moment::F32(x) => Tensor::from_slice(x, like.dims(), like.device())?,
            Moment::F64(x) => Tensor::from_slice(x, like.dims(), like.device())?,
        })
    }

    fn from_tensor(t: &Tensor, like: &Tensor) -> Result<Self> {
        let flat = t.flatten_all()?;
        Ok(match like.dtype() {
            DType::F64 => Moment::F64(flat.to_dtype(DType::F64)?.to_vec1()?),
            _ => Moment::F32(flat.to_dtype(DType::F32)?.to_vec1()?),
        })
    }
}

const BETA1: f64 = 0.9;
const BETA2: f64 = 0.999;
const EPS: f64 = 1e-8;

/// The scalars of one Adam step: gradient scale, learning rate, bias corrections.
#[derive(Debug, Clone, Copy)]
struct AdamStep {
    scale: f64,
    lr: f64,
    c1: f64,
    c2: f64,
}

/// One Adam step on host slices, for f32 and f64 parameters.
trait AdamFloat: candle_core::WithDType {
    fn adam(w: &mut [Self], g: &[Self], m: &mut [Self], v: &mut [Self], k: AdamStep);
}

macro_rules! adam_float {
    ($t:ty) => {
        impl AdamFloat for $t {
            fn adam(w: &mut [$t], g: &[$t], m: &mut [$t], v: &mut [$t], k: AdamStep) {
                pulp::Arch::new().dispatch(AdamLoop { w, g, m, v, k });
            }
        }

        impl pulp::WithSimd for AdamLoop<'_, $t> {
            type Output = ();
            // Inlined into `dispatch`'s function for the CPU's best instruction set, so the loop
            // is vectorised for it (16 lanes with AVX-512).
            #[inline(always)]
            fn with_simd<S: pulp::Simd>(self, _: S) {
                let AdamLoop { w, g, m, v, k } = self;
                let (b1, b2, eps) = (BETA1 as $t, BETA2 as $t, EPS as $t);
                // PyTorch's form: step lr / c1, denominator sqrt(v) / sqrt(c2) + eps (the
                // division by sqrt(c2) as a multiplication: equal up to rounding).
                let (scale, step, inv_sqrt_c2) = (k.scale as $t, (k.lr / k.c1) as $t, (1.0 / k.c2.sqrt()) as $t);
                for (((w, g), m), v) in w.iter_mut().zip(g).zip(m.iter_mut()).zip(v.iter_mut()) {
                    let g = g * scale;
                    *m = b1 * *m + (1.0 - b1) * g;
                    *v = b2 * *v + (1.0 - b2) * g * g;
                    *w -= step * *m / (v.sqrt() * inv_sqrt_c2 + eps);
                }
            }
        }
    };
}

/// One Adam step's slices, for [`pulp`]'s dispatch.
struct AdamLoop<'a, T> {
    w: &'a mut [T],
    g: &'a [T],
    m: &'a mut [T],
    v: &'a mut [T],
    k: AdamStep,
}

adam_float!(f32);
adam_float!(f64);

/// A parameter's gradient: a tensor (the stock path, and the tape's gradients) or a host
/// slice (the fused kernels').
#[derive(Debug, Clone, Copy)]
pub enum Grad<'a> {
    /// From candle.
    Tensor(&'a Tensor),
    /// f32 on the host, flattened.
    Host(&'a [f32]),
}

impl Grad<'_> {
    fn host<T: AdamFloat>(&self) -> Result<std::borrow::Cow<'_, [T]>> {
        match self {
            Grad::Tensor(g) => Ok(std::borrow::Cow::Owned(g.flatten_all()?.to_dtype(T::DTYPE)?.to_vec1::<T>()?)),
            Grad::Host(g) => Ok(std::borrow::Cow::Owned(g.iter().map(|v| T::from_f64(f64::from(*v))).collect())),
        }
    }

    /// Its squared L2 norm, summed in f64.
    fn squared_norm(&self) -> Result<f64> {
        Ok(match self {
            Grad::Tensor(g) => match g.dtype() {
                DType::F64 => g.flatten_all()?.to_vec1::<f64>()?.iter().map(|v| v * v).sum::<f64>(),
                _ => sum_of_squares(&g.flatten_all()?.to_dtype(DType::F32)?.to_vec1::<f32>()?),
            },
            Grad::Host(g) => sum_of_squares(g),
        })
    }
}

/// `sum g^2` in f64 with eight running sums, which the compiler vectorises; one running sum
/// waits on every add (0.13 ms for the critic's 136 k gradients, measured).
fn sum_of_squares(g: &[f32]) -> f64 {
    let mut acc = [0.0f64; 8];
    let chunks = g.chunks_exact(8);
    let tail: f64 = chunks.remainder().iter().map(|v| f64::from(*v) * f64::from(*v)).sum();
    for c in chunks {
        for (a, v) in acc.iter_mut().zip(c) {
            *a += f64::from(*v) * f64::from(*v);
        }
    }
    acc.iter().sum::<f64>() + tail
}

fn adam_param<T: AdamFloat>(p: &Param, g: &[T], m: &mut [T], v: &mut [T], k: AdamStep) -> Result<()> {
    let t = p.var.as_tensor();
    let mut w = t.flatten_all()?.to_vec1::<T>()?;
    if g.len() != w.len() || m.len() != w.len() {
        return Err(CoreError::Kernel(format!("gradient of `{}` has the wrong size", p.name)));
    }
    T::adam(&mut w, g, m, v, k);
    p.var.set(&Tensor::from_vec(w, t.dims(), t.device())?)?;
    Ok(())
}

/// One Adam step on a host copy `w` of `p`'s weights, then `p` set from it.
fn adam_host(p: &Param, w: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32], k: AdamStep) -> Result<()> {
    if g.len() != w.len() || m.len() != w.len() {
        return Err(CoreError::Kernel(format!("gradient or host copy of `{}` has the wrong size", p.name)));
    }
    f32::adam(w, g, m, v, k);
    let t = p.var.as_tensor();
    p.var.set(&Tensor::from_slice(w, t.dims(), t.device())?)?;
    Ok(())
}

impl Adam {
    /// Zero moments for `params`.
    pub fn new(params: Vec<Param>, lr: f64) -> Result<Self> {
        let m: Vec<Moment> = params.iter().map(|p| Moment::zeros(p.var.as_tensor())).collect();
        Ok(Adam { v: m.clone(), m, params, step: 0, lr })
    }

    /// The parameters it updates.
    pub fn params(&self) -> &[Param] {
        &self.params
    }

    /// One update with `grads` (same order as the parameters).
    pub fn apply(&mut self, grads: &[Tensor]) -> Result<()> {
        self.apply_scaled(grads, 1.0)
    }

    /// One update with `grads` multiplied by `scale` (the grad-norm clipping coefficient).
    pub fn apply_scaled(&mut self, grads: &[Tensor], scale: f64) -> Result<()> {
        let grads: Vec<Grad<'_>> = grads.iter().map(Grad::Tensor).collect();
        self.apply_grads(&grads, scale)
    }

    /// [`Adam::apply_scaled`] with gradients from either source; the parameters are updated
    /// in parallel on the caller's rayon threads.
    pub fn apply_grads(&mut self, grads: &[Grad<'_>], scale: f64) -> Result<()> {
        self.apply_host(grads, scale, &mut [])
    }

    /// [`Adam::apply_grads`] where the first `host.len()` parameters (f32) also have a host
    /// copy: it is updated in place and the parameter set from it, so the two stay equal.
    pub fn apply_host(&mut self, grads: &[Grad<'_>], scale: f64, host: &mut [Vec<f32>]) -> Result<()> {
        if grads.len() != self.params.len() || host.len() > self.params.len() {
            return Err(CoreError::Kernel(format!(
                "{} gradients and {} host copies for {} parameters",
                grads.len(),
                host.len(),
                self.params.len()
            )));
        }
        self.step += 1;
        let t = self.step as i32;
        let k = AdamStep { scale, lr: self.lr, c1: 1.0 - BETA1.powi(t), c2: 1.0 - BETA2.powi(t) };
        let mut copies: Vec<Option<&mut Vec<f32>>> = host.iter_mut().map(Some).collect();
        copies.resize_with(self.params.len(), || None);
        self.params
            .par_iter()
            .zip(self.m.par_iter_mut())
            .zip(self.v.par_iter_mut())
            .zip(grads.par_iter())
            .zip(copies.par_iter_mut())
            .map(|((((p, m), v), g), copy)| match (m, v, copy) {
                (Moment::F32(m), Moment::F32(v), Some(w)) => match g {
                    Grad::Host(g) => adam_host(p, w, g, m, v, k),
                    Grad::Tensor(_) => adam_host(p, w, &g.host::<f32>()?, m, v, k),
                },
                (Moment::F64(m), Moment::F64(v), None) => adam_param::<f64>(p, &g.host::<f64>()?, m, v, k),
                (Moment::F32(m), Moment::F32(v), None) => match g {
                    Grad::Host(g) => adam_param::<f32>(p, g, m, v, k),
                    Grad::Tensor(_) => adam_param::<f32>(p, &g.host::<f32>()?, m, v, k),
                },
                _ => Err(CoreError::Kernel(format!("optimizer state of `{}` has mixed precision", p.name))),
            })
            .collect()
    }

    /// The moments as named tensors (`{prefix}.{param}.m` and `.v`).
    pub fn state(&self, prefix: &str) -> Result<Vec<(String, Tensor)>> {
        let mut out = Vec::new();
        for (j, p) in self.params.iter().enumerate() {
            let like = p.var.as_tensor();
            out.push((format!("{prefix}.{}.m", p.name), self.m[j].to_tensor(like)?));
            out.push((format!("{prefix}.{}.v", p.name), self.v[j].to_tensor(like)?));
        }
        Ok(out)
    }

    /// Restores the moments from named tensors written by [`Adam::state`].
    pub fn load_state(&mut self, prefix: &str, get: &dyn Fn(&str) -> Result<Tensor>) -> Result<()> {
        for j in 0..self.params.len() {
            let name = &self.params[j].name;
            let like = self.params[j].var.as_tensor();
            let m = get(&format!("{prefix}.{name}.m"))?;
            let v = get(&format!("{prefix}.{name}.v"))?;
            if m.dims() != like.dims() || v.dims() != like.dims() {
                return Err(CoreError::Checkpoint(format!("optimizer state `{prefix}.{name}` has the wrong shape")));
            }
            self.m[j] = Moment::from_tensor(&m, like)?;
            self.v[j] = Moment::from_tensor(&v, like)?;
        }
        Ok(())
    }
}

/// Gradients of `loss` for `params` (zeros where a parameter got none).
pub fn gradients(loss: &Tensor, params: &[Param]) -> Result<Vec<Tensor>> {
    let store = loss.backward()?;
    params
        .iter()
        .map(|p| match store.get(p.var.as_tensor()) {
            Some(g) => Ok(g.clone()),
            None => Ok(p.var.as_tensor().zeros_like()?),
        })
        .collect()
}

/// The global L2 norm of `grads` (summed on the host in f64).
pub fn global_norm(grads: &[Tensor]) -> Result<f64> {
    let grads: Vec<Grad<'_>> = grads.iter().map(Grad::Tensor).collect();
    global_norm_of(&grads)
}

/// [`global_norm`] of gradients from either source.
pub fn global_norm_of(grads: &[Grad<'_>]) -> Result<f64> {
    let mut sq = 0.0f64;
    for g in grads {
        sq += g.squared_norm()?;
    }
    Ok(sq.sqrt())
}

/// The factor PyTorch's `clip_grad_norm_` scales gradients of global norm `norm` by: at most 1,
/// `max_norm / (norm + 1e-6)` above the limit.
pub fn clip_coefficient(norm: f64, max_norm: f64) -> f64 {
    (max_norm / (norm + 1e-6)).min(1.0)
}

/// Scales `grads` so their global L2 norm is at most `max_norm` (PyTorch's
/// `clip_grad_norm_`, with its 1e-6 guard). Returns the norm before clipping.
pub fn clip_global_norm(grads: &mut [Tensor], max_norm: f64) -> Result<f64> {
    let norm = global_norm(grads)?;
    let coef = clip_coefficient(norm, max_norm);
    if coef < 1.0 {
        for g in grads.iter_mut() {
            *g = (&*g * coef)?;
        }
    }
    Ok(norm)
}

fn masked_mean(x: &Tensor, mask: &Tensor, count: f64) -> Result<Tensor> {
    Ok(((x * mask)?.sum_all()? / count)?)
}

/// Eq. 7 as a loss to minimise: `-(E[min(rho A, clip(rho, 1-eps, 1+eps) A)] + c E[S])` over
/// the unmasked steps, `rho = exp(logp - old_logp)`. Returns (loss, surrogate, entropy mean).
pub fn eq7_actor_loss(
    log_probs: &Tensor,
    old_log_probs: &Tensor,
    advantages: &Tensor,
    entropy: &Tensor,
    mask: &Tensor,
    clip: f64,
    entropy_coef: f64,
) -> Result<(Tensor, Tensor, Tensor)> {
    let count = mask.sum_all()?.to_dtype(DType::F64)?.to_scalar::<f64>()?.max(1.0);
    let ratio = (log_probs - old_log_probs)?.exp()?;
    let unclipped = (&ratio * advantages)?;
    let clipped = (ratio.clamp(1.0 - clip, 1.0 + clip)? * advantages)?;
    let surrogate = masked_mean(&unclipped.minimum(&clipped)?, mask, count)?;
    let ent = masked_mean(entropy, mask, count)?;
    let loss = ((&surrogate + (&ent * entropy_coef)?)? * -1.0)?;
    Ok((loss, surrogate, ent))
}

/// Eq. 8: `E[(V(o_t) - V_targ)^2]` over the unmasked steps; with `value_clip > 0`, PPO2's
/// clipped form `max((V - R)^2, (V_old + clip(V - V_old, ±c) - R)^2)`.
pub fn eq8_critic_loss(
    values: &Tensor,
    targets: &Tensor,
    old_values: &Tensor,
    mask: &Tensor,
    value_clip: f64,
) -> Result<Tensor> {
    let count = mask.sum_all()?.to_dtype(DType::F64)?.to_scalar::<f64>()?.max(1.0);
    let err = (values - targets)?.sqr()?;
    let err = if value_clip > 0.0 {
        let clipped = (old_values + (values - old_values)?.clamp(-value_clip, value_clip)?)?;
        err.maximum(&(clipped - targets)?.sqr()?)?
    } else {
        err
    };
    masked_mean(&err, mask, count)
}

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
    fn view(&self) -> WindowBatch<'_> {
        WindowBatch { x: &self.x, h0: &self.h0, c0: &self.c0, batch: self.batch, len: self.len, reset: None }
    }
}

/// What the actor loss needs of a minibatch besides the actor's outputs.
#[derive(Debug)]
struct ActorInputs {
    batch: Batch,
    /// `[B * L, width]` actions taken, zeros on padding.
    actions: Vec<f32>,
    width: usize,
    /// `[B * L]` log-probabilities when the actions were taken.
    old: Vec<f32>,
    /// `[B * L]` advantages (normalised if configured).
    adv: Vec<f32>,
}

/// What the critic loss needs of a minibatch besides the critic's outputs.
#[derive(Debug)]
struct CriticInputs {
    batch: Batch,
    /// `[B * L]` value targets.
    returns: Vec<f32>,
    /// `[B * L]` values when collected (for value clipping).
    old: Vec<f32>,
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

/// Uses the fused kernels for f32 nets unless the configuration asks for the stock ops.
fn uses_fused(net: &Net, kernels: Kernels) -> bool {
    kernels == Kernels::Fused && net.dtype() == DType::F32 && net.device().is_cpu()
}

/// The fused kernels' buffers, kept from one minibatch to the next.
type CacheSlot = std::sync::Mutex<WindowCache>;

fn take_cache(slot: &CacheSlot) -> WindowCache {
    slot.lock().map(|mut c| std::mem::take(&mut *c)).unwrap_or_default()
}

fn return_cache(slot: &CacheSlot, cache: WindowCache) {
    if let Ok(mut c) = slot.lock() {
        *c = cache;
    }
}

/// The net's outputs `[B * L, out]` on `batch`: on candle's tape for the stock ops; a
/// constant for the fused kernels, whose minibatches take their gradients elsewhere
/// ([`Learner::fused_step`]).
fn forward(net: &Net, kernels: Kernels, batch: &Batch, slot: &CacheSlot) -> Result<Tensor> {
    let (b, l) = (batch.batch, batch.len);
    if uses_fused(net, kernels) {
        let host = HostNet::from_net(net)?;
        let mut cache = take_cache(slot);
        host.forward(&batch.view(), &mut cache)?;
        let out = Tensor::from_vec(cache.outputs(), (cache.rows(), host.outputs()), net.device())?;
        return_cache(slot, cache);
        return Ok(out);
    }
    let dev = net.device();
    let x = Tensor::from_slice(&batch.x, (b, l, batch.width), dev)?.to_dtype(net.dtype())?;
    // Untracked inputs may be sliced per step (`shared/spec/candle.md`, trap 1).
    let inputs = (0..l).map(|t| Ok(x.narrow(1, t, 1)?.squeeze(1)?)).collect::<Result<Vec<_>>>()?;
    let h = net.hidden();
    let state = LstmState {
        h: Tensor::from_slice(&batch.h0, (b, h), dev)?.to_dtype(net.dtype())?,
        c: Tensor::from_slice(&batch.c0, (b, h), dev)?.to_dtype(net.dtype())?,
    };
    net.window(&inputs, &state)
}

/// The approximate KL `E[old_logp - logp]` and the fraction of steps whose ratio left the
/// clip range, over the unmasked steps.
fn kl_and_clip_fraction(mask: &[f32], log_probs: &[f32], old: &[f32], clip: f64) -> (f64, f64) {
    let (mut kl, mut clipped, mut count) = (0.0f64, 0.0f64, 0.0f64);
    for ((m, new), old) in mask.iter().zip(log_probs).zip(old) {
        if *m > 0.0 {
            let diff = (*old - *new) as f64;
            kl += diff;
            if ((-diff).exp() - 1.0).abs() > clip {
                clipped += 1.0;
            }
            count += 1.0;
        }
    }
    let count = count.max(1.0);
    (kl / count, clipped / count)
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

/// The unclipped gradients of one minibatch and its losses.
#[derive(Debug)]
pub struct MinibatchGradients {
    /// Actor parameters then the log-std, in the actor optimizer's order.
    pub actor: Vec<Tensor>,
    /// Critic parameters, in the critic optimizer's order.
    pub critic: Vec<Tensor>,
    /// `[loss, entropy, approx KL, clip fraction]` of the actor.
    pub actor_stats: [f64; 4],
    /// The critic loss (eq. 8).
    pub critic_loss: f64,
}

/// Averages of one iteration's update.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct UpdateStats {
    /// Mean actor loss.
    pub actor_loss: f64,
    /// Mean critic loss.
    pub critic_loss: f64,
    /// Mean policy entropy.
    pub entropy: f64,
    /// Mean approximate KL, `E[old_logp - logp]`.
    pub approx_kl: f64,
    /// Fraction of steps whose ratio was clipped.
    pub clip_fraction: f64,
    /// Mean actor gradient norm before clipping.
    pub actor_grad_norm: f64,
    /// Mean critic gradient norm before clipping.
    pub critic_grad_norm: f64,
    /// Minibatch updates done.
    pub minibatches: usize,
}

/// A fused minibatch's results before the optimizer steps: the two nets' caches, holding their
/// summed gradients; the tape's gradients of the actor optimizer's other parameters (the
/// log-std); the actor's diagnostics and the critic loss.
#[derive(Debug)]
struct FusedStep {
    a_cache: WindowCache,
    c_cache: WindowCache,
    a_extra: Vec<Vec<f32>>,
    actor_stats: [f64; 4],
    critic_loss: f64,
}

impl FusedStep {
    /// The actor optimizer's gradients: the net's (host) then the others (tape).
    fn actor_grads(&self) -> Result<Vec<Grad<'_>>> {
        let mut g: Vec<Grad<'_>> = self.a_cache.gradients()?.iter().map(|g| Grad::Host(g)).collect();
        g.extend(self.a_extra.iter().map(|g| Grad::Host(g)));
        Ok(g)
    }

    /// The critic optimizer's gradients.
    fn critic_grads(&self) -> Result<Vec<Grad<'_>>> {
        Ok(self.c_cache.gradients()?.iter().map(|g| Grad::Host(g)).collect())
    }
}

/// A run of minibatch updates on one learner. With the fused kernels it keeps host copies of
/// both nets' weights, updated in place by each optimizer step (which then sets the nets from
/// them), so a minibatch neither copies the weights out of the nets nor allocates their
/// transposes afresh: that was 0.25 ms of a 12.3 ms 64 x 40 minibatch, and more of the
/// optimizer's 0.5 ms (measured). Holding the learner mutably, nothing else can change the
/// weights while the copies live.
#[derive(Debug)]
pub struct UpdateSession<'l> {
    learner: &'l mut Learner,
    /// The actor's and the critic's host copies, once a fused minibatch has made them.
    hosts: Option<(HostNet, HostNet)>,
}

impl UpdateSession<'_> {
    /// One minibatch, as [`Learner::minibatch`].
    pub fn minibatch(
        &mut self,
        r: &Rollout,
        a_ids: &[usize],
        c_ids: &[usize],
        cfg: &AlgorithmConfig,
        s: &mut UpdateStats,
    ) -> Result<()> {
        let hosts = &mut self.hosts;
        self.learner.on_threads(|l| l.minibatch_here(r, a_ids, c_ids, cfg, s, hosts))
    }
}

/// Actor, critic and their optimizers.
#[derive(Debug)]
pub struct Learner {
    /// The shared actor.
    pub actor: Net,
    /// Gaussian log-std (None for categorical heads).
    pub log_std: Option<Var>,
    /// The centralized critic.
    pub critic: Net,
    /// Action head.
    pub head: ActionHead,
    /// The actor's optimizer.
    pub actor_opt: Adam,
    /// The critic's optimizer.
    pub critic_opt: Adam,
    /// Observation width.
    pub obs_dim: usize,
    /// Which implementation runs the nets (from the configuration).
    pub kernels: Kernels,
    /// The threads the fused kernels spread a minibatch over (None: the caller's rayon pool).
    pool: Option<std::sync::Arc<rayon::ThreadPool>>,
    /// The fused kernels' buffers of the actor and the critic.
    actor_cache: CacheSlot,
    critic_cache: CacheSlot,
}

impl Learner {
    /// Fresh networks for `obs_dim` observations and `head`, seeded.
    pub fn new(cfg: &AlgorithmConfig, obs_dim: usize, head: ActionHead, seed: u64, dtype: DType) -> Result<Self> {
        let dev = Device::Cpu;
        let recurrent = cfg.variant.recurrent();
        let actor = Net::new(seed, obs_dim, cfg.actor_hidden, head.outputs(), recurrent, 1.0, dtype, &dev)?;
        let critic_in = critic_input_width(obs_dim, cfg.critic_input, head);
        let critic = Net::new(seed.wrapping_add(1), critic_in, cfg.critic_hidden, 1, recurrent, 1.0, dtype, &dev)?;
        let log_std = match head {
            ActionHead::Gaussian { dim } => {
                Some(Var::from_tensor(&Tensor::full(cfg.initial_log_std, dim, &dev)?.to_dtype(dtype)?)?)
            }
            ActionHead::Categorical { .. } => None,
        };
        let mut actor_params = actor.params();
        if let Some(ls) = &log_std {
            actor_params.push(Param { name: "log_std".into(), var: ls.clone() });
        }
        let actor_opt = Adam::new(actor_params, cfg.actor_lr)?;
        let critic_opt = Adam::new(critic.params(), cfg.critic_lr)?;
        Ok(Learner {
            actor,
            log_std,
            critic,
            head,
            actor_opt,
            critic_opt,
            obs_dim,
            kernels: cfg.kernels,
            pool: None,
            actor_cache: CacheSlot::default(),
            critic_cache: CacheSlot::default(),
        })
    }

    /// Runs the fused kernels' minibatch work on `threads` threads of their own (0 = one per
    /// core), apart from the env threads, so `run.tensor_threads` means what it says.
    pub fn set_threads(&mut self, threads: usize) -> Result<()> {
        let threads = if threads == 0 { std::thread::available_parallelism().map_or(1, |n| n.get()) } else { threads };
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .thread_name(|i| format!("macrpo-learner-{i}"))
            .build()
            .map_err(|e| CoreError::Kernel(format!("starting {threads} learner threads: {e}")))?;
        self.pool = Some(std::sync::Arc::new(pool));
        Ok(())
    }

    /// Runs `f` on the learner's threads.
    fn on_threads<T: Send>(&mut self, f: impl FnOnce(&mut Self) -> T + Send) -> T {
        match self.pool.clone() {
            Some(pool) => pool.install(|| f(self)),
            None => f(self),
        }
    }

    /// The Gaussian log-std on the host (empty for categorical).
    pub fn log_std_host(&self) -> Result<Vec<f32>> {
        match &self.log_std {
            Some(v) => Ok(v.as_tensor().to_dtype(DType::F32)?.to_vec1()?),
            None => Ok(Vec::new()),
        }
    }

    /// The actor loss of a set of actor windows (building the batch from the rollout) and its
    /// diagnostics `[loss, entropy, approx KL, clip fraction]`.
    pub fn actor_loss(&self, r: &Rollout, windows: &[usize], cfg: &AlgorithmConfig) -> Result<(Tensor, [f64; 4])> {
        let inputs = self.actor_inputs(r, windows, cfg);
        let out = forward(&self.actor, self.kernels, &inputs.batch, &self.actor_cache)?;
        self.actor_objective(&inputs, &out, cfg)
    }

    /// The actor's window batch and its steps' actions, old log-probabilities and advantages.
    fn actor_inputs(&self, r: &Rollout, windows: &[usize], cfg: &AlgorithmConfig) -> ActorInputs {
        let l = cfg.sequence_length;
        let d = r.obs_dim;
        let batch =
            batch_common(&r.actor_windows, &r.actor_states, windows, l, d, self.actor.hidden(), &mut |i, out| {
                out.copy_from_slice(&r.obs[i * d..(i + 1) * d])
            });
        let aw = r.action_width;
        let mut actions = vec![0.0f32; windows.len() * l * aw];
        for (j, &w) in windows.iter().enumerate() {
            for (t, &i) in r.actor_windows[w].steps.iter().enumerate() {
                actions[(j * l + t) * aw..(j * l + t + 1) * aw].copy_from_slice(&r.actions[i * aw..(i + 1) * aw]);
            }
        }
        let old = gather(&r.actor_windows, windows, l, |i| r.log_probs[i]);
        let mut adv = gather(&r.actor_windows, windows, l, |i| r.advantages[i]);
        if cfg.normalize_advantages {
            normalize(&mut adv, &batch.mask);
        }
        ActorInputs { batch, actions, width: aw, old, adv }
    }

    /// The actor loss (eq. 7) of the actor's outputs `out` on `inputs`, and its diagnostics
    /// `[loss, entropy, approx KL, clip fraction]`.
    fn actor_objective(&self, inputs: &ActorInputs, out: &Tensor, cfg: &AlgorithmConfig) -> Result<(Tensor, [f64; 4])> {
        let dev = self.actor.device();
        let dt = self.actor.dtype();
        let n = inputs.old.len();
        let act = Tensor::from_slice(&inputs.actions, (n, inputs.width), dev)?.to_dtype(dt)?;
        let log_std = self.log_std.as_ref().map(|v| v.as_tensor());
        let (logp, ent) = self.head.log_prob_entropy(out, &act, log_std)?;
        let old_t = Tensor::from_slice(&inputs.old, n, dev)?.to_dtype(dt)?;
        let adv_t = Tensor::from_slice(&inputs.adv, n, dev)?.to_dtype(dt)?;
        let mask = Tensor::from_slice(&inputs.batch.mask, n, dev)?.to_dtype(dt)?;
        let (loss, _, entropy) = eq7_actor_loss(&logp, &old_t, &adv_t, &ent, &mask, cfg.clip, cfg.entropy_coef)?;
        // Diagnostics on the host.
        let lp: Vec<f32> = logp.to_dtype(DType::F32)?.to_vec1()?;
        let (kl, clipped) = kl_and_clip_fraction(&inputs.batch.mask, &lp, &inputs.old, cfg.clip);
        let stats = [
            loss.to_dtype(DType::F64)?.to_scalar::<f64>()?,
            entropy.to_dtype(DType::F64)?.to_scalar::<f64>()?,
            kl,
            clipped,
        ];
        Ok((loss, stats))
    }

    /// The critic loss of a set of critic windows.
    pub fn critic_loss(&self, r: &Rollout, windows: &[usize], cfg: &AlgorithmConfig) -> Result<Tensor> {
        let inputs = self.critic_inputs(r, windows, cfg);
        let v = forward(&self.critic, self.kernels, &inputs.batch, &self.critic_cache)?;
        self.critic_objective(&inputs, &v, cfg)
    }

    /// The critic's window batch and its steps' returns and old values.
    fn critic_inputs(&self, r: &Rollout, windows: &[usize], cfg: &AlgorithmConfig) -> CriticInputs {
        let l = cfg.sequence_length;
        let width = r.critic_width(cfg.critic_input, self.head);
        let head = self.head;
        let batch = batch_common(
            &r.critic_windows,
            &r.critic_states,
            windows,
            l,
            width,
            self.critic.hidden(),
            &mut |i, out| r.critic_row(i, cfg.critic_input, head, out),
        );
        let returns = gather(&r.critic_windows, windows, l, |i| r.returns[i]);
        let old = gather(&r.critic_windows, windows, l, |i| r.values[i]);
        CriticInputs { batch, returns, old }
    }

    /// The critic loss (eq. 8) of the critic's outputs `v` `[B * L, 1]` on `inputs`.
    fn critic_objective(&self, inputs: &CriticInputs, v: &Tensor, cfg: &AlgorithmConfig) -> Result<Tensor> {
        let dev = self.critic.device();
        let dt = self.critic.dtype();
        let n = inputs.old.len();
        let v = v.squeeze(1)?;
        let targets = Tensor::from_slice(&inputs.returns, n, dev)?.to_dtype(dt)?;
        let old = Tensor::from_slice(&inputs.old, n, dev)?.to_dtype(dt)?;
        let mask = Tensor::from_slice(&inputs.batch.mask, n, dev)?.to_dtype(dt)?;
        eq8_critic_loss(&v, &targets, &old, &mask, cfg.value_clip)
    }

    /// One minibatch: an actor step on actor windows `a_ids` and a critic step on critic windows
    /// `c_ids`, each with its own gradient clipping and Adam; adds to the running sums in `s`.
    pub fn minibatch(
        &mut self,
        r: &Rollout,
        a_ids: &[usize],
        c_ids: &[usize],
        cfg: &AlgorithmConfig,
        s: &mut UpdateStats,
    ) -> Result<()> {
        self.session().minibatch(r, a_ids, c_ids, cfg, s)
    }

    /// A run of minibatch updates (see [`UpdateSession`]); [`Learner::update`] runs its
    /// epochs in one.
    pub fn session(&mut self) -> UpdateSession<'_> {
        UpdateSession { learner: self, hosts: None }
    }

    /// The unclipped gradients of a minibatch's actor loss (actor windows `a_ids`; actor
    /// parameters then the log-std) and critic loss (critic windows `c_ids`), with the actor's
    /// diagnostics `[loss, entropy, approx KL, clip fraction]` and the critic loss. Runs on the
    /// learner's threads.
    pub fn minibatch_gradients(
        &mut self,
        r: &Rollout,
        a_ids: &[usize],
        c_ids: &[usize],
        cfg: &AlgorithmConfig,
    ) -> Result<MinibatchGradients> {
        self.on_threads(|l| l.gradients_here(r, a_ids, c_ids, cfg))
    }

    fn gradients_here(
        &self,
        r: &Rollout,
        a_ids: &[usize],
        c_ids: &[usize],
        cfg: &AlgorithmConfig,
    ) -> Result<MinibatchGradients> {
        if uses_fused(&self.actor, self.kernels) && uses_fused(&self.critic, self.kernels) {
            return self.fused_gradients(r, a_ids, c_ids, cfg);
        }
        // The actor's and the critic's steps are independent (the advantages are fixed for the
        // iteration): they run side by side, each also spread over the threads.
        let (actor, critic) = rayon::join(
            || -> Result<(Vec<Tensor>, [f64; 4])> {
                let (loss, st) = self.actor_loss(r, a_ids, cfg)?;
                Ok((gradients(&loss, self.actor_opt.params())?, st))
            },
            || -> Result<(Vec<Tensor>, f64)> {
                let vloss = self.critic_loss(r, c_ids, cfg)?;
                let g = gradients(&vloss, self.critic_opt.params())?;
                Ok((g, vloss.to_dtype(DType::F64)?.to_scalar::<f64>()?))
            },
        );
        let ((actor, actor_stats), (critic, critic_loss)) = (actor?, critic?);
        Ok(MinibatchGradients { actor, critic, actor_stats, critic_loss })
    }

    /// [`Learner::gradients_here`] with both nets on the fused kernels, in three balanced
    /// phases: the two forwards, paired chunk by chunk over the threads; the two losses and
    /// their output gradients (candle's tape), side by side; the two backwards, paired again.
    /// The nets' gradients stay in the returned caches, on the host.
    #[allow(clippy::too_many_arguments)]
    fn fused_step(
        &self,
        r: &Rollout,
        a_ids: &[usize],
        c_ids: &[usize],
        cfg: &AlgorithmConfig,
        a_net: &HostNet,
        c_net: &HostNet,
    ) -> Result<FusedStep> {
        let (a_in, c_in) = rayon::join(|| self.actor_inputs(r, a_ids, cfg), || self.critic_inputs(r, c_ids, cfg));
        let (mut a_cache, mut c_cache) = (take_cache(&self.actor_cache), take_cache(&self.critic_cache));
        let (a_view, c_view) = (a_in.batch.view(), c_in.batch.view());
        // The critic first in each pair: it is the larger net.
        HostNet::forward_pair(
            Pass { net: c_net, batch: &c_view, cache: &mut c_cache },
            Pass { net: a_net, batch: &a_view, cache: &mut a_cache },
        )?;
        let log_std = self.log_std_host()?;
        let (a_out, c_out) = (a_cache.outputs(), c_cache.outputs());
        let (actor, (critic_loss, d_critic)) = rayon::join(
            || {
                eq7_actor_objective(&ActorTerms {
                    head: self.head,
                    out: &a_out,
                    actions: &a_in.actions,
                    log_std: &log_std,
                    old: &a_in.old,
                    adv: &a_in.adv,
                    mask: &a_in.batch.mask,
                    clip: cfg.clip,
                    entropy_coef: cfg.entropy_coef,
                })
            },
            || eq8_critic_objective(&c_out, &c_in.returns, &c_in.old, &c_in.batch.mask, cfg.value_clip),
        );
        let (kl, clipped) = kl_and_clip_fraction(&a_in.batch.mask, &actor.log_probs, &a_in.old, cfg.clip);
        let actor_stats = [actor.loss, actor.entropy, kl, clipped];
        // The actor optimizer's parameters after the net's: the log-std of a Gaussian head.
        let extra = self.actor_opt.params().len() - self.actor.params().len();
        let a_extra = if extra == 0 { Vec::new() } else { vec![actor.d_log_std] };
        if a_extra.len() != extra {
            return Err(CoreError::Kernel(format!("{extra} actor parameters outside the net, expected the log-std")));
        }
        let d_actor = actor.d_out;
        HostNet::backward_pair(
            Pass { net: c_net, batch: &c_view, cache: &mut c_cache },
            &d_critic,
            Pass { net: a_net, batch: &a_view, cache: &mut a_cache },
            &d_actor,
        )?;
        Ok(FusedStep { a_cache, c_cache, a_extra, actor_stats, critic_loss })
    }

    /// A fused step's gradients as tensors, in the optimizers' orders.
    fn fused_gradients(
        &self,
        r: &Rollout,
        a_ids: &[usize],
        c_ids: &[usize],
        cfg: &AlgorithmConfig,
    ) -> Result<MinibatchGradients> {
        let (a_net, c_net) = self.host_nets()?;
        let step = self.fused_step(r, a_ids, c_ids, cfg, &a_net, &c_net)?;
        let tensors = |grads: Vec<Grad<'_>>, params: &[Param]| -> Result<Vec<Tensor>> {
            grads
                .iter()
                .zip(params)
                .map(|(g, p)| match g {
                    Grad::Tensor(t) => Ok((*t).clone()),
                    Grad::Host(h) => Ok(Tensor::from_slice(h, p.var.as_tensor().dims(), p.var.as_tensor().device())?),
                })
                .collect()
        };
        let actor = tensors(step.actor_grads()?, self.actor_opt.params())?;
        let critic = tensors(step.critic_grads()?, self.critic_opt.params())?;
        let (actor_stats, critic_loss) = (step.actor_stats, step.critic_loss);
        self.return_caches(step);
        Ok(MinibatchGradients { actor, critic, actor_stats, critic_loss })
    }

    /// Host copies of both nets' current weights.
    fn host_nets(&self) -> Result<(HostNet, HostNet)> {
        let (a, c) = rayon::join(|| HostNet::from_net(&self.actor), || HostNet::from_net(&self.critic));
        Ok((a?, c?))
    }

    fn return_caches(&self, step: FusedStep) {
        return_cache(&self.actor_cache, step.a_cache);
        return_cache(&self.critic_cache, step.c_cache);
    }

    fn minibatch_here(
        &mut self,
        r: &Rollout,
        a_ids: &[usize],
        c_ids: &[usize],
        cfg: &AlgorithmConfig,
        s: &mut UpdateStats,
        hosts: &mut Option<(HostNet, HostNet)>,
    ) -> Result<()> {
        let max = cfg.max_grad_norm;
        let step = |opt: &mut Adam, g: &[Grad<'_>], host: &mut [Vec<f32>]| -> Result<f64> {
            let norm = global_norm_of(g)?;
            opt.apply_host(g, clip_coefficient(norm, max), host)?;
            Ok(norm)
        };
        let (norms, st, vloss) = if uses_fused(&self.actor, self.kernels) && uses_fused(&self.critic, self.kernels) {
            // The fused kernels' gradients go to the optimizers straight from the host, and
            // the optimizers update the host copies the next minibatch runs on.
            let (mut a_net, mut c_net) = match hosts.take() {
                Some(h) => h,
                None => self.host_nets()?,
            };
            let fused = self.fused_step(r, a_ids, c_ids, cfg, &a_net, &c_net)?;
            let (ga, gc) = (fused.actor_grads()?, fused.critic_grads()?);
            let (actor_opt, critic_opt) = (&mut self.actor_opt, &mut self.critic_opt);
            let norms = rayon::join(
                || {
                    let norm = step(actor_opt, &ga, a_net.params_mut());
                    a_net.derive();
                    norm
                },
                || {
                    let norm = step(critic_opt, &gc, c_net.params_mut());
                    c_net.derive();
                    norm
                },
            );
            let out = (norms, fused.actor_stats, fused.critic_loss);
            drop((ga, gc));
            self.return_caches(fused);
            if out.0.0.is_ok() && out.0.1.is_ok() {
                *hosts = Some((a_net, c_net));
            }
            out
        } else {
            let MinibatchGradients { actor: ga, critic: gc, actor_stats, critic_loss } =
                self.gradients_here(r, a_ids, c_ids, cfg)?;
            let (ga, gc): (Vec<Grad<'_>>, Vec<Grad<'_>>) =
                (ga.iter().map(Grad::Tensor).collect(), gc.iter().map(Grad::Tensor).collect());
            let (actor_opt, critic_opt) = (&mut self.actor_opt, &mut self.critic_opt);
            (rayon::join(|| step(actor_opt, &ga, &mut []), || step(critic_opt, &gc, &mut [])), actor_stats, critic_loss)
        };
        s.actor_grad_norm += norms.0?;
        s.critic_grad_norm += norms.1?;
        s.actor_loss += st[0];
        s.entropy += st[1];
        s.approx_kl += st[2];
        s.clip_fraction += st[3];
        s.critic_loss += vloss;
        s.minibatches += 1;
        Ok(())
    }

    /// K epochs of minibatch updates over the rollout's windows at the given learning rates.
    /// Returns `None` when `stop` is raised between two minibatches.
    pub fn update(
        &mut self,
        r: &Rollout,
        cfg: &AlgorithmConfig,
        rng: &mut ChaCha8Rng,
        lr: (f64, f64),
        stop: &AtomicBool,
    ) -> Result<Option<UpdateStats>> {
        self.actor_opt.lr = lr.0;
        self.critic_opt.lr = lr.1;
        let batches = r.actor_windows.len().div_ceil(cfg.batch_windows).max(1);
        let mut s = UpdateStats::default();
        let mut session = self.session();
        for _ in 0..cfg.epochs {
            let a_order = shuffled(r.actor_windows.len(), rng);
            let c_order = shuffled(r.critic_windows.len(), rng);
            for j in 0..batches {
                if stop.load(Ordering::SeqCst) {
                    return Ok(None);
                }
                let a_ids = &a_order[part(a_order.len(), batches, j)];
                let c_ids = &c_order[part(c_order.len(), batches, j)];
                if a_ids.is_empty() || c_ids.is_empty() {
                    continue;
                }
                session.minibatch(r, a_ids, c_ids, cfg, &mut s)?;
            }
        }
        let m = s.minibatches.max(1) as f64;
        for v in [
            &mut s.actor_loss,
            &mut s.critic_loss,
            &mut s.entropy,
            &mut s.approx_kl,
            &mut s.clip_fraction,
            &mut s.actor_grad_norm,
            &mut s.critic_grad_norm,
        ] {
            *v /= m;
        }
        Ok(Some(s))
    }
}

/// Part `j` of `len` items cut into `parts` near-equal contiguous parts (every item in one).
fn part(len: usize, parts: usize, j: usize) -> std::ops::Range<usize> {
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

    fn t(v: &[f64]) -> Tensor {
        Tensor::new(v, &Device::Cpu).unwrap()
    }

    #[test]
    fn eq7_by_hand() {
        // ratios e^0 = 1, e^ln2 = 2 (clipped to 1.2 with A > 0), e^-ln2 = 0.5 with A < 0 (min picks
        // clipped 0.8 * -1 = -0.8); the last step is masked.
        let logp = t(&[0.0, 2f64.ln(), -(2f64.ln()), 5.0]);
        let old = t(&[0.0, 0.0, 0.0, 0.0]);
        let adv = t(&[1.0, 1.0, -1.0, 100.0]);
        let ent = t(&[1.0, 2.0, 3.0, 100.0]);
        let mask = t(&[1.0, 1.0, 1.0, 0.0]);
        let (loss, sur, e) = eq7_actor_loss(&logp, &old, &adv, &ent, &mask, 0.2, 0.01).unwrap();
        let want_sur = (1.0 + 1.2 - 0.8) / 3.0;
        assert!((sur.to_scalar::<f64>().unwrap() - want_sur).abs() < 1e-12);
        assert!((e.to_scalar::<f64>().unwrap() - 2.0).abs() < 1e-12);
        assert!((loss.to_scalar::<f64>().unwrap() + want_sur + 0.02).abs() < 1e-12);
    }

    #[test]
    fn eq8_by_hand() {
        let v = t(&[1.0, 2.0, 0.0]);
        let r = t(&[0.0, 4.0, 9.0]);
        let old = t(&[1.5, 1.0, 0.0]);
        let mask = t(&[1.0, 1.0, 0.0]);
        let plain = eq8_critic_loss(&v, &r, &old, &mask, 0.0).unwrap();
        assert!((plain.to_scalar::<f64>().unwrap() - (1.0 + 4.0) / 2.0).abs() < 1e-12);
        // clip 0.2: step 0: V_clip = 1.3 -> (1.3)^2 = 1.69 > 1; step 1: V_clip = 1.2 -> 7.84 > 4.
        let clipped = eq8_critic_loss(&v, &r, &old, &mask, 0.2).unwrap();
        assert!((clipped.to_scalar::<f64>().unwrap() - (1.69 + 7.84) / 2.0).abs() < 1e-9);
    }

    #[test]
    fn adam_matches_pytorch_first_steps() {
        // torch.optim.Adam([p], lr=0.1) on p = [1.0, -2.0] with grads [0.5, -1.0] then [0.1, 0.2]:
        // step 1 moves each coordinate by lr * sign(g) = [0.9, -1.9]; step 2 (by hand):
        // m = [0.095, -0.07], v = [0.00025985, 0.00103996]; mhat = m / 0.19, vhat = v / 0.001999.
        let var = Var::from_tensor(&t(&[1.0, -2.0])).unwrap();
        let mut opt = Adam::new(vec![Param { name: "p".into(), var: var.clone() }], 0.1).unwrap();
        opt.apply(&[t(&[0.5, -1.0])]).unwrap();
        let p1 = var.as_tensor().to_vec1::<f64>().unwrap();
        assert!((p1[0] - 0.9).abs() < 1e-6 && (p1[1] + 1.9).abs() < 1e-6);
        opt.apply(&[t(&[0.1, 0.2])]).unwrap();
        let p2 = var.as_tensor().to_vec1::<f64>().unwrap();
        let step = |m: f64, v: f64| 0.1 * (m / 0.19) / ((v / 0.001999).sqrt() + 1e-8);
        let m = [0.9 * 0.05 + 0.1 * 0.1, 0.9 * -0.1 + 0.1 * 0.2];
        let v = [0.999 * 0.00025 + 0.001 * 0.01, 0.999 * 0.001 + 0.001 * 0.04];
        assert!((p2[0] - (p1[0] - step(m[0], v[0]))).abs() < 1e-9);
        assert!((p2[1] - (p1[1] - step(m[1], v[1]))).abs() < 1e-9);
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

    #[test]
    fn grad_norm_clip_scales_to_the_limit() {
        let mut g = vec![t(&[3.0]), t(&[4.0])];
        let n = clip_global_norm(&mut g, 1.0).unwrap();
        assert!((n - 5.0).abs() < 1e-12);
        let a = g[0].to_vec1::<f64>().unwrap()[0];
        let b = g[1].to_vec1::<f64>().unwrap()[0];
        assert!(((a * a + b * b).sqrt() - 1.0).abs() < 1e-6);
        let mut small = vec![t(&[0.3])];
        clip_global_norm(&mut small, 1.0).unwrap();
        assert_eq!(small[0].to_vec1::<f64>().unwrap()[0], 0.3);
    }
}
