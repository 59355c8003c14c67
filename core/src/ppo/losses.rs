//! The losses on candle's tape: eq. 7 (the clipped surrogate with the entropy bonus) and eq. 8
//! (the value loss), and the actor's diagnostics (approximate KL, clip fraction). The fused
//! path's twins, with their gradients, are in [`crate::fused::objective`].

use crate::Result;
use candle_core::{DType, Tensor};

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

/// The approximate KL `E[old_logp - logp]` and the fraction of steps whose ratio left the
/// clip range, over the unmasked steps.
pub(super) fn kl_and_clip_fraction(mask: &[f32], log_probs: &[f32], old: &[f32], clip: f64) -> (f64, f64) {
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

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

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
}
