//! The learner: actor, critic and their optimizers, one minibatch (the stock path on candle's
//! tape, or the fused step on the host kernels) and the update loop of K epochs over the
//! rollout's windows.

use super::batching::{ActorInputs, Batch, CriticInputs, actor_inputs, critic_inputs, part};
use super::losses::{eq7_actor_loss, eq8_critic_loss, kl_and_clip_fraction};
use super::optimizer::{Adam, Grad, clip_coefficient, global_norm_of, gradients};
use crate::config::{AlgorithmConfig, Kernels};
use crate::fused::objective::{ActorTerms, eq7_actor_objective, eq8_critic_objective};
use crate::fused::{HostNet, Pass, WindowCache};
use crate::nn::{LstmState, Net, Param};
use crate::policy::{ActionHead, mask_logits};
use crate::rollout::{Rollout, critic_input_width, shuffled};
use crate::{CoreError, Result};
use candle_core::{DType, Device, Tensor, Var};
use rand_chacha::ChaCha8Rng;
use std::sync::atomic::{AtomicBool, Ordering};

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
/// transposes afresh (what that cost, in the minibatch and in the optimizer's step:
/// BENCHMARKS.md). Holding the learner mutably, nothing else can change the weights while the
/// copies live.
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
        let inputs = actor_inputs(r, windows, cfg, self.actor.hidden());
        let out = forward(&self.actor, self.kernels, &inputs.batch, &self.actor_cache)?;
        self.actor_objective(&inputs, &out, cfg)
    }

    /// The actor loss (eq. 7) of the actor's outputs `out` on `inputs`, and its diagnostics
    /// `[loss, entropy, approx KL, clip fraction]`.
    fn actor_objective(&self, inputs: &ActorInputs, out: &Tensor, cfg: &AlgorithmConfig) -> Result<(Tensor, [f64; 4])> {
        let dev = self.actor.device();
        let dt = self.actor.dtype();
        let n = inputs.old.len();
        let act = Tensor::from_slice(&inputs.actions, (n, inputs.width), dev)?.to_dtype(dt)?;
        let log_std = self.log_std.as_ref().map(|v| v.as_tensor());
        let masked;
        let out = if inputs.allowed.is_empty() {
            out
        } else {
            let mut offsets = vec![0.0f32; inputs.allowed.len()];
            mask_logits(&mut offsets, &inputs.allowed);
            masked = out.broadcast_add(&Tensor::from_vec(offsets, out.dims(), dev)?.to_dtype(dt)?)?;
            &masked
        };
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
        let inputs = critic_inputs(r, windows, cfg, self.head, self.critic.hidden());
        let v = forward(&self.critic, self.kernels, &inputs.batch, &self.critic_cache)?;
        self.critic_objective(&inputs, &v, cfg)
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
        let (a_in, c_in) = rayon::join(
            || actor_inputs(r, a_ids, cfg, self.actor.hidden()),
            || critic_inputs(r, c_ids, cfg, self.head, self.critic.hidden()),
        );
        let (mut a_cache, mut c_cache) = (take_cache(&self.actor_cache), take_cache(&self.critic_cache));
        let (a_view, c_view) = (a_in.batch.view(), c_in.batch.view());
        // The critic first in each pair: it is the larger net.
        HostNet::forward_pair(
            Pass { net: c_net, batch: &c_view, cache: &mut c_cache },
            Pass { net: a_net, batch: &a_view, cache: &mut a_cache },
        )?;
        let log_std = self.log_std_host()?;
        let (mut a_out, c_out) = (a_cache.outputs(), c_cache.outputs());
        // Masked actions' logits are pushed out of the distribution: their gradient is 0.
        mask_logits(&mut a_out, &a_in.allowed);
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
