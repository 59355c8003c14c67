//! The fused minibatch: every net's forward and backward on the host kernels (`crate::fused`),
//! balanced over the threads in three phases, with only the losses on candle's tape.

use super::batching::{ActorInputs, actor_inputs, critic_inputs};
use super::diagnostics::{ActorStats, MinibatchGradients};
use super::learner::{Actor, Learner, steps_of};
use super::losses::kl_and_clip_fraction;
use super::optimizer::Grad;
use crate::config::AlgorithmConfig;
use crate::fused::objective::{ActorTerms, eq7_actor_objective, eq8_critic_objective};
use crate::fused::{HostNet, Pass, WindowCache};
use crate::nn::Param;
use crate::policy::mask_logits;
use crate::rollout::Rollout;
use crate::{CoreError, Result};
use candle_core::Tensor;

/// The fused kernels' buffers, kept from one minibatch to the next.
pub(super) type CacheSlot = std::sync::Mutex<WindowCache>;

pub(super) fn take_cache(slot: &CacheSlot) -> WindowCache {
    slot.lock().map(|mut c| std::mem::take(&mut *c)).unwrap_or_default()
}

pub(super) fn return_cache(slot: &CacheSlot, cache: WindowCache) {
    if let Ok(mut c) = slot.lock() {
        *c = cache;
    }
}

/// A fused minibatch's results before the optimizer steps: the nets' caches, holding their
/// summed gradients; the tape's gradients of each actor optimizer's other parameters (the
/// log-std); the actors' diagnostics and the critic loss.
#[derive(Debug)]
pub(super) struct FusedStep {
    /// Per group: None when it had no windows in the minibatch.
    pub(super) a_caches: Vec<Option<WindowCache>>,
    pub(super) c_cache: WindowCache,
    pub(super) a_extra: Vec<Vec<Vec<f32>>>,
    pub(super) actor_stats: ActorStats,
    pub(super) critic_loss: f64,
}

impl FusedStep {
    /// Group `g`'s actor optimizer's gradients: the net's (host) then the others (tape).
    pub(super) fn actor_grads(&self, g: usize) -> Result<Option<Vec<Grad<'_>>>> {
        let Some(cache) = &self.a_caches[g] else { return Ok(None) };
        let mut grads: Vec<Grad<'_>> = cache.gradients()?.iter().map(|g| Grad::Host(g)).collect();
        grads.extend(self.a_extra[g].iter().map(|g| Grad::Host(g)));
        Ok(Some(grads))
    }

    /// The critic optimizer's gradients.
    pub(super) fn critic_grads(&self) -> Result<Vec<Grad<'_>>> {
        Ok(self.c_cache.gradients()?.iter().map(|g| Grad::Host(g)).collect())
    }
}

/// Host copies of the actors' and the critic's weights.
pub(super) type Hosts = (Vec<HostNet>, HostNet);

impl Learner {
    /// [`Learner::gradients_here`] with every net on the fused kernels, in three balanced
    /// phases: the forwards of the critic and every group's actor, chunk by chunk over the
    /// threads; the losses and their output gradients (candle's tape), the actors' beside the
    /// critic's; the backwards, interleaved again. The nets' gradients stay in the returned
    /// caches, on the host.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn fused_step(
        &self,
        r: &Rollout,
        a_ids: &[&[usize]],
        c_ids: &[usize],
        cfg: &AlgorithmConfig,
        a_nets: &[HostNet],
        c_net: &HostNet,
    ) -> Result<FusedStep> {
        let (a_in, c_in) = rayon::join(
            || -> Vec<Option<ActorInputs>> {
                a_ids
                    .iter()
                    .enumerate()
                    .map(|(g, ids)| (!ids.is_empty()).then(|| actor_inputs(r, g, ids, cfg)))
                    .collect()
            },
            || critic_inputs(r, c_ids, cfg, &self.layout, self.critic.hidden()),
        );
        let mut c_cache = take_cache(&self.critic_cache);
        let mut a_caches: Vec<Option<WindowCache>> =
            self.actors.iter().zip(&a_in).map(|(a, inp)| inp.as_ref().map(|_| take_cache(&a.cache))).collect();
        let c_view = c_in.batch.view();
        let a_views: Vec<Option<crate::fused::WindowBatch<'_>>> =
            a_in.iter().map(|inp| inp.as_ref().map(|i| i.batch.view())).collect();
        // The critic first: it is the larger net.
        let present: Vec<usize> = (0..a_in.len()).filter(|g| a_in[*g].is_some()).collect();
        {
            let mut passes = vec![Pass { net: c_net, batch: &c_view, cache: &mut c_cache }];
            for (g, (cache, view)) in a_caches.iter_mut().zip(&a_views).enumerate() {
                if let (Some(cache), Some(view)) = (cache.as_mut(), view.as_ref()) {
                    passes.push(Pass { net: &a_nets[g], batch: view, cache });
                }
            }
            HostNet::forward_all(&mut passes)?;
        }
        let log_stds = self.actors.iter().map(Actor::log_std_host).collect::<Result<Vec<_>>>()?;
        let c_out = c_cache.outputs();
        let a_outs: Vec<Option<Vec<f32>>> = a_caches
            .iter()
            .zip(&a_in)
            .map(|(c, inp)| {
                c.as_ref().zip(inp.as_ref()).map(|(c, inp)| {
                    let mut out = c.outputs();
                    // Masked actions' logits are pushed out of the distribution: their gradient is 0.
                    mask_logits(&mut out, &inp.allowed);
                    out
                })
            })
            .collect();
        let (objectives, (critic_loss, d_critic)) = rayon::join(
            || {
                present
                    .iter()
                    .map(|&g| {
                        let (inp, out) = (a_in[g].as_ref(), a_outs[g].as_ref());
                        let (Some(inp), Some(out)) = (inp, out) else { unreachable!("present groups have inputs") };
                        eq7_actor_objective(&ActorTerms {
                            head: self.actors[g].head,
                            out,
                            actions: &inp.actions,
                            log_std: &log_stds[g],
                            old: &inp.old,
                            adv: &inp.adv,
                            mask: &inp.batch.mask,
                            clip: cfg.clip,
                            entropy_coef: cfg.entropy_coef,
                        })
                    })
                    .collect::<Vec<_>>()
            },
            || eq8_critic_objective(&c_out, &c_in.returns, &c_in.old, &c_in.batch.mask, cfg.value_clip),
        );
        let mut parts = Vec::with_capacity(present.len());
        let mut a_extra = vec![Vec::new(); self.actors.len()];
        for (&g, actor) in present.iter().zip(&objectives) {
            let inp = a_in[g].as_ref().ok_or_else(|| CoreError::Kernel("a group lost its inputs".into()))?;
            let (kl, clipped) = kl_and_clip_fraction(&inp.batch.mask, &actor.log_probs, &inp.old, cfg.clip);
            let stats = ActorStats { loss: actor.loss, entropy: actor.entropy, approx_kl: kl, clip_fraction: clipped };
            parts.push((stats, steps_of(inp)));
            // The actor optimizer's parameters after the net's: the log-std of a Gaussian head.
            let a = &self.actors[g];
            let extra = a.opt.params().len() - a.net.params().len();
            a_extra[g] = if extra == 0 { Vec::new() } else { vec![actor.d_log_std.clone()] };
            if a_extra[g].len() != extra {
                return Err(CoreError::Kernel(format!(
                    "{extra} parameters of actor `{}` outside the net, expected the log-std",
                    a.name
                )));
            }
        }
        {
            let mut passes = vec![Pass { net: c_net, batch: &c_view, cache: &mut c_cache }];
            let mut d_outs: Vec<&[f32]> = vec![&d_critic];
            let mut objective = objectives.iter();
            for (g, (cache, view)) in a_caches.iter_mut().zip(&a_views).enumerate() {
                if let (Some(cache), Some(view)) = (cache.as_mut(), view.as_ref()) {
                    passes.push(Pass { net: &a_nets[g], batch: view, cache });
                    let o = objective.next().ok_or_else(|| CoreError::Kernel("an actor lost its objective".into()))?;
                    d_outs.push(&o.d_out);
                }
            }
            HostNet::backward_all(&mut passes, &d_outs)?;
        }
        Ok(FusedStep { a_caches, c_cache, a_extra, actor_stats: ActorStats::combined(&parts), critic_loss })
    }

    /// A fused step's gradients as tensors, in the optimizers' orders.
    pub(super) fn fused_gradients(
        &self,
        r: &Rollout,
        a_ids: &[&[usize]],
        c_ids: &[usize],
        cfg: &AlgorithmConfig,
    ) -> Result<MinibatchGradients> {
        let (a_nets, c_net) = self.host_nets()?;
        let step = self.fused_step(r, a_ids, c_ids, cfg, &a_nets, &c_net)?;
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
        let mut actor = Vec::with_capacity(self.actors.len());
        for (g, a) in self.actors.iter().enumerate() {
            actor.push(match step.actor_grads(g)? {
                Some(grads) => Some(tensors(grads, a.opt.params())?),
                None => None,
            });
        }
        let critic = tensors(step.critic_grads()?, self.critic_opt.params())?;
        let (actor_stats, critic_loss) = (step.actor_stats, step.critic_loss);
        self.return_caches(step);
        Ok(MinibatchGradients { actor, critic, actor_stats, critic_loss })
    }

    /// Host copies of every net's current weights.
    pub(super) fn host_nets(&self) -> Result<Hosts> {
        let (a, c) = rayon::join(
            || self.actors.iter().map(|a| HostNet::from_net(&a.net)).collect::<Result<Vec<_>>>(),
            || HostNet::from_net(&self.critic),
        );
        Ok((a?, c?))
    }

    pub(super) fn return_caches(&self, step: FusedStep) {
        for (a, cache) in self.actors.iter().zip(step.a_caches) {
            if let Some(cache) = cache {
                return_cache(&a.cache, cache);
            }
        }
        return_cache(&self.critic_cache, step.c_cache);
    }
}
