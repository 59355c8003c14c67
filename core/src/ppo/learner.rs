//! The learner: every group's actor, the critic and their optimizers, one minibatch (the stock
//! path on candle's tape, or the fused step on the host kernels) and the update loop of K
//! epochs over the rollout's windows.

use super::batching::{ActorInputs, Batch, CriticInputs, actor_inputs, critic_inputs, part};
use super::diagnostics::{ActorStats, MinibatchGradients, UpdateStats};
use super::fused_step::{CacheSlot, Hosts, return_cache, take_cache};
use super::losses::{eq7_actor_loss, eq8_critic_loss, kl_and_clip_fraction};
use super::optimizer::{Adam, Grad, clip_coefficient, global_norm_of, gradients};
use crate::config::{AlgorithmConfig, Kernels};
use crate::fused::HostNet;
use crate::groups::{CriticLayout, GroupPlan};
use crate::nn::{LstmState, Net, Param};
use crate::policy::{ActionHead, mask_logits};
use crate::rollout::{Rollout, shuffled};
use crate::{CoreError, Result};
use candle_core::{DType, Device, Tensor, Var};
use rand_chacha::ChaCha8Rng;
use std::sync::atomic::{AtomicBool, Ordering};

/// An epoch whose mean approximate KL exceeds this many times `algorithm.target_kl` ends the
/// update (Stable-Baselines3's rule).
pub const KL_STOP_FACTOR: f64 = 1.5;

/// Uses the fused kernels for f32 nets unless the configuration asks for the stock ops.
fn uses_fused(net: &Net, kernels: Kernels) -> bool {
    kernels == Kernels::Fused && net.dtype() == DType::F32 && net.device().is_cpu()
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
    // Untracked inputs may be sliced per step: only a tracked tensor's `narrow` costs the
    // backward a zero-padded copy of the full tensor per slice.
    let inputs = (0..l).map(|t| Ok(x.narrow(1, t, 1)?.squeeze(1)?)).collect::<Result<Vec<_>>>()?;
    let h = net.hidden();
    let state = LstmState {
        h: Tensor::from_slice(&batch.h0, (b, h), dev)?.to_dtype(net.dtype())?,
        c: Tensor::from_slice(&batch.c0, (b, h), dev)?.to_dtype(net.dtype())?,
    };
    net.window(&inputs, &state)
}

/// One group's actor: its network, Gaussian log-std, head, optimizer and initial rate.
#[derive(Debug)]
pub struct Actor {
    /// The group's name.
    pub name: String,
    /// The network, shared by the group's agents.
    pub net: Net,
    /// Gaussian log-std (None for categorical heads).
    pub log_std: Option<Var>,
    /// Action head.
    pub head: ActionHead,
    /// Its optimizer.
    pub opt: Adam,
    /// Observation width.
    pub obs_dim: usize,
    /// Initial learning rate (the schedule starts from it).
    pub lr: f64,
    pub(super) cache: CacheSlot,
}

impl Actor {
    /// The Gaussian log-std on the host (empty for categorical).
    pub fn log_std_host(&self) -> Result<Vec<f32>> {
        match &self.log_std {
            Some(v) => Ok(v.as_tensor().to_dtype(DType::F32)?.to_vec1()?),
            None => Ok(Vec::new()),
        }
    }

    /// Projects the Gaussian log-std onto `max` (`algorithm.max_log_std`), after an optimizer
    /// step; nothing without a bound or for a categorical head. Adam's moments are left as they
    /// are, so the bound holds while the gradient keeps pushing past it.
    fn project_log_std(&self, max: Option<f64>) -> Result<()> {
        if let (Some(v), Some(max)) = (&self.log_std, max) {
            v.set(&v.as_tensor().minimum(max)?)?;
        }
        Ok(())
    }

    /// The actor loss (eq. 7) of the actor's outputs `out` on `inputs`, and its diagnostics.
    fn objective(&self, inputs: &ActorInputs, out: &Tensor, cfg: &AlgorithmConfig) -> Result<(Tensor, ActorStats)> {
        let dev = self.net.device();
        let dt = self.net.dtype();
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
        let stats = ActorStats {
            loss: loss.to_dtype(DType::F64)?.to_scalar::<f64>()?,
            entropy: entropy.to_dtype(DType::F64)?.to_scalar::<f64>()?,
            approx_kl: kl,
            clip_fraction: clipped,
        };
        Ok((loss, stats))
    }
}

/// One group's gradients, diagnostics and steps in a minibatch.
type GroupGradients = (Vec<Tensor>, ActorStats, f64);

/// Steps of a batch (its mask's sum), the weight of its group's diagnostics.
pub(super) fn steps_of(inputs: &ActorInputs) -> f64 {
    inputs.batch.mask.iter().map(|m| *m as f64).sum()
}

/// A run of minibatch updates on one learner. With the fused kernels it keeps host copies of
/// every net's weights, updated in place by each optimizer step (which then sets the nets from
/// them), so a minibatch neither copies the weights out of the nets nor allocates their
/// transposes afresh (what that cost, in the minibatch and in the optimizer's step:
/// BENCHMARKS.md). Holding the learner mutably, nothing else can change the weights while the
/// copies live.
#[derive(Debug)]
pub struct UpdateSession<'l> {
    learner: &'l mut Learner,
    /// The host copies, once a fused minibatch has made them.
    hosts: Option<Hosts>,
}

impl UpdateSession<'_> {
    /// One minibatch, as [`Learner::minibatch`].
    pub fn minibatch(
        &mut self,
        r: &Rollout,
        a_ids: &[&[usize]],
        c_ids: &[usize],
        cfg: &AlgorithmConfig,
        s: &mut UpdateStats,
    ) -> Result<()> {
        let hosts = &mut self.hosts;
        self.learner.on_threads(|l| l.minibatch_here(r, a_ids, c_ids, cfg, s, hosts))
    }
}

/// Every group's actor, the critic and their optimizers.
#[derive(Debug)]
pub struct Learner {
    /// Per group, its actor (in the plan's group order).
    pub actors: Vec<Actor>,
    /// The centralized critic.
    pub critic: Net,
    /// The critic's optimizer.
    pub critic_opt: Adam,
    /// Which agent is in which group.
    pub plan: GroupPlan,
    /// How an agent's observation enters the critic.
    pub layout: CriticLayout,
    /// Which implementation runs the nets (from the configuration).
    pub kernels: Kernels,
    /// The threads the fused kernels spread a minibatch over (None: the caller's rayon pool).
    pub(super) pool: Option<std::sync::Arc<rayon::ThreadPool>>,
    /// The fused kernels' buffers of the critic.
    pub(super) critic_cache: CacheSlot,
}

impl Learner {
    /// Fresh networks for the groups of `plan`, seeded: group g's actor from
    /// `seed + g * 2^32`, the critic from `seed + 1`.
    pub fn new(cfg: &AlgorithmConfig, plan: &GroupPlan, seed: u64, dtype: DType) -> Result<Self> {
        let dev = Device::Cpu;
        let recurrent = cfg.variant.recurrent();
        let mut actors = Vec::with_capacity(plan.groups.len());
        for (g, spec) in plan.groups.iter().enumerate() {
            let head = spec.head;
            let seed_g = seed.wrapping_add((g as u64) << 32);
            let net = Net::new(seed_g, spec.obs_dim, spec.hidden, head.outputs(), recurrent, 1.0, dtype, &dev)?;
            let log_std = match head {
                ActionHead::Gaussian { dim } => {
                    Some(Var::from_tensor(&Tensor::full(cfg.initial_log_std, dim, &dev)?.to_dtype(dtype)?)?)
                }
                ActionHead::Categorical { .. } => None,
            };
            let mut params = net.params();
            if let Some(ls) = &log_std {
                params.push(Param { name: "log_std".into(), var: ls.clone() });
            }
            actors.push(Actor {
                name: spec.name.clone(),
                opt: Adam::new(params, spec.lr)?,
                net,
                log_std,
                head,
                obs_dim: spec.obs_dim,
                lr: spec.lr,
                cache: CacheSlot::default(),
            });
        }
        let layout = plan.critic_layout(cfg.critic_input);
        let critic = Net::new(seed.wrapping_add(1), layout.width, cfg.critic_hidden, 1, recurrent, 1.0, dtype, &dev)?;
        let critic_opt = Adam::new(critic.params(), cfg.critic_lr)?;
        Ok(Learner {
            actors,
            critic,
            critic_opt,
            plan: plan.clone(),
            layout,
            kernels: cfg.kernels,
            pool: None,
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
            .start_handler(|_| {
                crate::float_mode::flush_subnormals();
            })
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

    /// Where this learner's numbers are subnormal: every net's weights and Adam moments, and the
    /// fused kernels' buffers as the last minibatch left them (activations, states, gradients).
    /// Meaningful with subnormals kept (`MACRPO_KEEP_SUBNORMALS=1`): flushing threads make none.
    pub fn subnormal_census(&self) -> Result<Vec<crate::float_mode::Census>> {
        let mut out = Vec::new();
        let nets = self
            .actors
            .iter()
            .map(|a| (format!("actor {}", a.name), &a.opt, &a.cache))
            .chain(std::iter::once(("critic".to_string(), &self.critic_opt, &self.critic_cache)));
        for (net, opt, cache) in nets {
            let mut rows = opt.subnormal_census()?;
            if let Ok(c) = cache.lock() {
                rows.extend(c.subnormal_census().into_iter().map(|(b, n, t)| (b.to_string(), n, t)));
            }
            out.extend(rows.into_iter().map(|(buffer, subnormal, total)| crate::float_mode::Census {
                net: net.clone(),
                buffer,
                subnormal,
                total,
            }));
        }
        Ok(out)
    }

    /// Whether every net (the critic and every group's actor) runs on the fused kernels.
    pub fn runs_fused(&self) -> bool {
        self.all_fused()
    }

    fn all_fused(&self) -> bool {
        uses_fused(&self.critic, self.kernels) && self.actors.iter().all(|a| uses_fused(&a.net, self.kernels))
    }

    /// Group `g`'s actor loss on its actor windows `windows` (building the batch from the
    /// rollout) and its diagnostics.
    pub fn actor_loss(
        &self,
        r: &Rollout,
        g: usize,
        windows: &[usize],
        cfg: &AlgorithmConfig,
    ) -> Result<(Tensor, ActorStats)> {
        let a = &self.actors[g];
        let inputs = actor_inputs(r, g, windows, cfg);
        let out = forward(&a.net, self.kernels, &inputs.batch, &a.cache)?;
        a.objective(&inputs, &out, cfg)
    }

    /// The critic loss of a set of critic windows.
    pub fn critic_loss(&self, r: &Rollout, windows: &[usize], cfg: &AlgorithmConfig) -> Result<Tensor> {
        let inputs = critic_inputs(r, windows, cfg, &self.layout, self.critic.hidden());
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

    /// One minibatch: for each group an actor step on its actor windows `a_ids[g]` (none when
    /// empty) and a critic step on critic windows `c_ids`, each with its own gradient clipping
    /// and Adam; adds to the running sums in `s`.
    pub fn minibatch(
        &mut self,
        r: &Rollout,
        a_ids: &[&[usize]],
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

    /// The unclipped gradients of a minibatch's actor losses (group g's actor windows
    /// `a_ids[g]`; parameters then the log-std) and critic loss (critic windows `c_ids`), with
    /// the actors' diagnostics and the critic loss. Runs on the learner's threads.
    pub fn minibatch_gradients(
        &mut self,
        r: &Rollout,
        a_ids: &[&[usize]],
        c_ids: &[usize],
        cfg: &AlgorithmConfig,
    ) -> Result<MinibatchGradients> {
        self.on_threads(|l| l.gradients_here(r, a_ids, c_ids, cfg))
    }

    fn gradients_here(
        &self,
        r: &Rollout,
        a_ids: &[&[usize]],
        c_ids: &[usize],
        cfg: &AlgorithmConfig,
    ) -> Result<MinibatchGradients> {
        if self.all_fused() {
            return self.fused_gradients(r, a_ids, c_ids, cfg);
        }
        // The actors' and the critic's steps are independent (the advantages are fixed for the
        // iteration): they run side by side, each also spread over the threads.
        let (actors, critic) = rayon::join(
            || -> Result<Vec<Option<GroupGradients>>> {
                let mut out = Vec::with_capacity(self.actors.len());
                for (g, ids) in a_ids.iter().enumerate() {
                    if ids.is_empty() {
                        out.push(None);
                        continue;
                    }
                    let (loss, st) = self.actor_loss(r, g, ids, cfg)?;
                    let steps: usize =
                        ids.iter().map(|w| r.actor[g].windows[*w].steps.len().min(cfg.sequence_length)).sum();
                    out.push(Some((gradients(&loss, self.actors[g].opt.params())?, st, steps as f64)));
                }
                Ok(out)
            },
            || -> Result<(Vec<Tensor>, f64)> {
                let vloss = self.critic_loss(r, c_ids, cfg)?;
                let g = gradients(&vloss, self.critic_opt.params())?;
                Ok((g, vloss.to_dtype(DType::F64)?.to_scalar::<f64>()?))
            },
        );
        let (actors, (critic, critic_loss)) = (actors?, critic?);
        let parts: Vec<(ActorStats, f64)> = actors.iter().flatten().map(|(_, st, w)| (*st, *w)).collect();
        let actor_stats = ActorStats::combined(&parts);
        let actor = actors.into_iter().map(|a| a.map(|(g, _, _)| g)).collect();
        Ok(MinibatchGradients { actor, critic, actor_stats, critic_loss })
    }

    fn minibatch_here(
        &mut self,
        r: &Rollout,
        a_ids: &[&[usize]],
        c_ids: &[usize],
        cfg: &AlgorithmConfig,
        s: &mut UpdateStats,
        hosts: &mut Option<Hosts>,
    ) -> Result<()> {
        let max = cfg.max_grad_norm;
        // A step whose loss or gradient norm is not finite is skipped (PyTorch's GradScaler
        // does the same with inf gradients): Adam's moments and the weights stay as they were.
        let step = |opt: &mut Adam, g: &[Grad<'_>], host: &mut [Vec<f32>], loss: f64| -> Result<(f64, bool)> {
            let norm = global_norm_of(g)?;
            if !(norm.is_finite() && loss.is_finite()) {
                return Ok((norm, false));
            }
            opt.apply_host(g, clip_coefficient(norm, max), host)?;
            Ok((norm, true))
        };
        let (norms, st, vloss) = if self.all_fused() {
            // The fused kernels' gradients go to the optimizers straight from the host, and
            // the optimizers update the host copies the next minibatch runs on.
            let (mut a_nets, mut c_net) = match hosts.take() {
                Some(h) => h,
                None => self.host_nets()?,
            };
            let fused = self.fused_step(r, a_ids, c_ids, cfg, &a_nets, &c_net)?;
            let ga = (0..self.actors.len()).map(|g| fused.actor_grads(g)).collect::<Result<Vec<_>>>()?;
            let gc = fused.critic_grads()?;
            let (a_loss, c_loss) = (fused.actor_stats.loss, fused.critic_loss);
            let (actors, critic_opt) = (&mut self.actors, &mut self.critic_opt);
            let norms = rayon::join(
                || -> Result<Vec<(f64, bool)>> {
                    let mut norms = Vec::new();
                    for ((a, net), g) in actors.iter_mut().zip(a_nets.iter_mut()).zip(&ga) {
                        if let Some(g) = g {
                            norms.push(step(&mut a.opt, g, net.params_mut(), a_loss)?);
                            a.project_log_std(cfg.max_log_std)?;
                            net.derive();
                        }
                    }
                    Ok(norms)
                },
                || {
                    let norm = step(critic_opt, &gc, c_net.params_mut(), c_loss);
                    c_net.derive();
                    norm
                },
            );
            let out = (norms, fused.actor_stats, fused.critic_loss);
            drop((ga, gc));
            self.return_caches(fused);
            if out.0.0.is_ok() && out.0.1.is_ok() {
                *hosts = Some((a_nets, c_net));
            }
            out
        } else {
            let MinibatchGradients { actor: ga, critic: gc, actor_stats, critic_loss } =
                self.gradients_here(r, a_ids, c_ids, cfg)?;
            let ga: Vec<Option<Vec<Grad<'_>>>> =
                ga.iter().map(|g| g.as_ref().map(|g| g.iter().map(Grad::Tensor).collect())).collect();
            let gc: Vec<Grad<'_>> = gc.iter().map(Grad::Tensor).collect();
            let (actors, critic_opt) = (&mut self.actors, &mut self.critic_opt);
            let norms = rayon::join(
                || -> Result<Vec<(f64, bool)>> {
                    let mut norms = Vec::new();
                    for (a, g) in actors.iter_mut().zip(&ga) {
                        if let Some(g) = g {
                            norms.push(step(&mut a.opt, g, &mut [], actor_stats.loss)?);
                            a.project_log_std(cfg.max_log_std)?;
                        }
                    }
                    Ok(norms)
                },
                || step(critic_opt, &gc, &mut [], critic_loss),
            );
            (norms, actor_stats, critic_loss)
        };
        let actor_norms = norms.0?;
        let (critic_norm, critic_applied) = norms.1?;
        let skipped = actor_norms.iter().filter(|(_, applied)| !applied).count();
        s.skipped_actor_steps += skipped;
        if skipped > 0 {
            s.skipped_actor_batches += 1;
        } else {
            s.actor_grad_norm += actor_norms.iter().map(|(n, _)| n).sum::<f64>() / actor_norms.len().max(1) as f64;
            s.actor_loss += st.loss;
            s.entropy += st.entropy;
            s.approx_kl += st.approx_kl;
            s.clip_fraction += st.clip_fraction;
        }
        if critic_applied {
            s.critic_grad_norm += critic_norm;
            s.critic_loss += vloss;
        } else {
            s.skipped_critic_steps += 1;
        }
        s.minibatches += 1;
        Ok(())
    }

    /// K epochs of minibatch updates over the rollout's windows (fewer when an epoch's mean
    /// approximate KL passes `KL_STOP_FACTOR x algorithm.target_kl`) at the learning rates of
    /// `iteration` (each actor's schedule from its group's initial rate). Every group's windows
    /// are cut into as many minibatches as the actor windows of all groups fill
    /// (`algorithm.batch_windows` each), and so are the critic's. Returns `None` when `stop`
    /// is raised between two minibatches.
    pub fn update(
        &mut self,
        r: &Rollout,
        cfg: &AlgorithmConfig,
        rng: &mut ChaCha8Rng,
        iteration: usize,
        stop: &AtomicBool,
    ) -> Result<Option<UpdateStats>> {
        for a in &mut self.actors {
            a.opt.lr = cfg.learning_rate(a.lr, iteration);
        }
        self.critic_opt.lr = cfg.learning_rate(cfg.critic_lr, iteration);
        // The entropy factor of this iteration (`algorithm.entropy_final`), for every loss below.
        let cfg = &AlgorithmConfig { entropy_coef: cfg.entropy_coef_at(iteration), ..cfg.clone() };
        let batches = r.actor_window_count().div_ceil(cfg.batch_windows).max(1);
        let mut s = UpdateStats::default();
        let mut session = self.session();
        for _ in 0..cfg.epochs {
            let (kl_before, batches_before) = (s.approx_kl, s.minibatches - s.skipped_actor_batches);
            let a_orders: Vec<Vec<usize>> = r.actor.iter().map(|g| shuffled(g.windows.len(), rng)).collect();
            let c_order = shuffled(r.critic_windows.len(), rng);
            for j in 0..batches {
                if stop.load(Ordering::SeqCst) {
                    return Ok(None);
                }
                let a_ids: Vec<&[usize]> = a_orders.iter().map(|o| &o[part(o.len(), batches, j)]).collect();
                let c_ids = &c_order[part(c_order.len(), batches, j)];
                if a_ids.iter().all(|ids| ids.is_empty()) || c_ids.is_empty() {
                    continue;
                }
                session.minibatch(r, &a_ids, c_ids, cfg, &mut s)?;
            }
            // `algorithm.target_kl`: the epoch moved the policy too far from the one that
            // collected the data; the epochs left would move it further on stale advantages.
            let counted = (s.minibatches - s.skipped_actor_batches).saturating_sub(batches_before);
            if let Some(target) = cfg.target_kl
                && counted > 0
                && (s.approx_kl - kl_before) / counted as f64 > KL_STOP_FACTOR * target
            {
                break;
            }
        }
        s.finish();
        Ok(Some(s))
    }
}
