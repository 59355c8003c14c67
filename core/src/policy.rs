//! Action distributions of the actor: categorical over logits, or a Gaussian with a
//! state-independent trainable log-std (no squashing; the env clips).

use crate::{CoreError, Result};
use candle_core::{D, Tensor};
use macrpo_env::Space;
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

const LOG_2PI: f64 = 1.837_877_066_409_345_5;

/// What a masked-out action's logit becomes in training (added to it): its probability is 0 in
/// f32 and f64 (`exp(-1e9)` underflows), so it contributes nothing to the log-softmax, the
/// entropy or their gradients, and unlike `-inf` it never makes `0 * inf` in the entropy.
pub const MASKED_LOGIT: f32 = -1.0e9;

/// Adds [`MASKED_LOGIT`] to the logits of disallowed actions: `logits` and `allowed` are
/// `[R, n]` row-major.
pub fn mask_logits(logits: &mut [f32], allowed: &[bool]) {
    for (l, ok) in logits.iter_mut().zip(allowed) {
        if !ok {
            *l += MASKED_LOGIT;
        }
    }
}

/// The actor's output head.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ActionHead {
    /// `n` logits, sampled categorically, argmax at evaluation.
    Categorical {
        /// Number of actions.
        n: usize,
    },
    /// `dim` means; standard deviation `exp(log_std)`; the mean at evaluation.
    Gaussian {
        /// Action dimensions.
        dim: usize,
    },
}

impl ActionHead {
    /// The head for an action space.
    pub fn for_space(space: &Space) -> Result<Self> {
        match space {
            Space::Discrete { n } if *n >= 1 => Ok(ActionHead::Categorical { n: *n }),
            Space::Box { low, .. } if !low.is_empty() => Ok(ActionHead::Gaussian { dim: low.len() }),
            other => Err(CoreError::Config(macrpo_env::FieldError::new(
                "env action space",
                format!("unsupported action space {other:?}"),
            ))),
        }
    }

    /// Outputs of the actor network (logits or means).
    pub fn outputs(self) -> usize {
        match self {
            ActionHead::Categorical { n } => n,
            ActionHead::Gaussian { dim } => dim,
        }
    }

    /// Flags of an action mask for this head: `n` for categorical, 0 for Gaussian (no masks).
    pub fn mask_width(self) -> usize {
        match self {
            ActionHead::Categorical { n } => n,
            ActionHead::Gaussian { .. } => 0,
        }
    }

    /// Numbers one action takes in a flat buffer.
    pub fn action_width(self) -> usize {
        match self {
            ActionHead::Categorical { .. } => 1,
            ActionHead::Gaussian { dim } => dim,
        }
    }

    /// Log-probabilities `[R]` and entropies `[R]` of `actions` (`[R, width]`, discrete as
    /// indices) under the network outputs `[R, outputs]`.
    pub fn log_prob_entropy(
        self,
        outputs: &Tensor,
        actions: &Tensor,
        log_std: Option<&Tensor>,
    ) -> Result<(Tensor, Tensor)> {
        match self {
            ActionHead::Categorical { .. } => {
                let lsm = candle_nn::ops::log_softmax(outputs, D::Minus1)?;
                let idx = actions.to_dtype(candle_core::DType::U32)?;
                let logp = lsm.gather(&idx, 1)?.squeeze(1)?;
                let entropy = (lsm.exp()? * &lsm)?.sum(1)?.neg()?;
                Ok((logp, entropy))
            }
            ActionHead::Gaussian { .. } => {
                let log_std = log_std.ok_or_else(|| {
                    CoreError::Config(macrpo_env::FieldError::new("log_std", "a Gaussian head needs its log-std"))
                })?;
                let z = actions.broadcast_sub(outputs)?.broadcast_div(&log_std.exp()?)?;
                let per_dim = ((z.sqr()? * -0.5)?.broadcast_sub(log_std)? - 0.5 * LOG_2PI)?;
                let logp = per_dim.sum(1)?;
                let ent = (log_std + (0.5 + 0.5 * LOG_2PI))?.sum_all()?;
                let entropy = ent.broadcast_as(logp.shape())?.contiguous()?;
                Ok((logp, entropy))
            }
        }
    }

    /// Picks an action from one agent's outputs into `action` and returns its log-probability.
    /// `deterministic` takes the argmax or the mean. A categorical `mask` (`n` flags, at least
    /// one set) restricts the choice to the allowed actions, renormalised over them; the
    /// random number is drawn the same way with or without one.
    pub fn sample<R: Rng>(
        self,
        outputs: &[f32],
        log_std: &[f32],
        mask: Option<&[bool]>,
        deterministic: bool,
        rng: &mut R,
        action: &mut [f32],
    ) -> f32 {
        match self {
            ActionHead::Categorical { .. } => {
                let allowed = |i: usize| mask.is_none_or(|m| m[i]);
                let max = outputs
                    .iter()
                    .enumerate()
                    .filter(|(i, _)| allowed(*i))
                    .map(|(_, l)| *l)
                    .fold(f32::NEG_INFINITY, f32::max);
                let weight = |i: usize, l: f32| if allowed(i) { ((l - max) as f64).exp() } else { 0.0 };
                let total: f64 = outputs.iter().enumerate().map(|(i, l)| weight(i, *l)).sum();
                let log_z = max as f64 + total.ln();
                let choice = if deterministic {
                    argmax(outputs, mask)
                } else {
                    let u: f64 = rng.random::<f64>() * total;
                    let mut acc = 0.0;
                    let mut pick = (0..outputs.len()).rev().find(|i| allowed(*i)).unwrap_or(0);
                    for (i, l) in outputs.iter().enumerate() {
                        acc += weight(i, *l);
                        if allowed(i) && u < acc {
                            pick = i;
                            break;
                        }
                    }
                    pick
                };
                action[0] = choice as f32;
                (outputs[choice] as f64 - log_z) as f32
            }
            ActionHead::Gaussian { .. } => {
                let mut logp = 0.0f64;
                for ((a, mu), ls) in action.iter_mut().zip(outputs).zip(log_std) {
                    let z: f64 = if deterministic { 0.0 } else { StandardNormal.sample(rng) };
                    *a = (*mu as f64 + z * (*ls as f64).exp()) as f32;
                    logp += -0.5 * z * z - *ls as f64 - 0.5 * LOG_2PI;
                }
                logp as f32
            }
        }
    }

    /// A Gaussian head's expected applied action into `action`: per dimension the mean of
    /// `clip(mu + sigma z, low, high)`, what the env applies on average when it clips the
    /// policy's samples to its action space ([`expected_clipped`]); `low` and `high` are that
    /// space's bounds (infinite ones leave the mean as it is). Returns the log-density of the
    /// action under the policy. A categorical head has no such average: it takes the argmax,
    /// as [`ActionHead::sample`] does when deterministic.
    pub fn expected<R: Rng>(
        self,
        outputs: &[f32],
        log_std: &[f32],
        mask: Option<&[bool]>,
        bounds: (&[f32], &[f32]),
        rng: &mut R,
        action: &mut [f32],
    ) -> f32 {
        match self {
            ActionHead::Categorical { .. } => self.sample(outputs, log_std, mask, true, rng, action),
            ActionHead::Gaussian { .. } => {
                let (low, high) = bounds;
                let mut logp = 0.0f64;
                for (k, ((a, mu), ls)) in action.iter_mut().zip(outputs).zip(log_std).enumerate() {
                    let (mu, ls) = (*mu as f64, *ls as f64);
                    let sigma = ls.exp();
                    let lo = low.get(k).map_or(f64::NEG_INFINITY, |l| *l as f64);
                    let hi = high.get(k).map_or(f64::INFINITY, |h| *h as f64);
                    let e = expected_clipped(mu, sigma, lo, hi);
                    *a = e as f32;
                    let z = (e - mu) / sigma;
                    logp += -0.5 * z * z - ls - 0.5 * LOG_2PI;
                }
                logp as f32
            }
        }
    }

    /// A uniformly random action (the random-policy baseline): uniform over the discrete
    /// choices (the allowed ones under a mask), or uniform in `[-1, 1]` per dimension.
    pub fn random<R: Rng>(self, mask: Option<&[bool]>, rng: &mut R, action: &mut [f32]) {
        match self {
            ActionHead::Categorical { n } => match mask {
                None => action[0] = rng.random_range(0..n) as f32,
                Some(m) => {
                    let count = m.iter().filter(|ok| **ok).count().max(1);
                    let j = rng.random_range(0..count);
                    action[0] = m.iter().enumerate().filter(|(_, ok)| **ok).nth(j).map_or(0, |(i, _)| i) as f32;
                }
            },
            ActionHead::Gaussian { .. } => action.iter_mut().for_each(|a| *a = rng.random_range(-1.0..=1.0)),
        }
    }
}

/// E[clip(X, low, high)] for X ~ N(`mu`, `sigma`^2): the mean of a Gaussian action after the
/// env clips it to `[low, high]`. With alpha = (low - mu) / sigma, beta = (high - mu) / sigma,
/// Phi and phi the standard normal's distribution and density:
/// low Phi(alpha) + mu (Phi(beta) - Phi(alpha)) + sigma (phi(alpha) - phi(beta)) + high (1 - Phi(beta)),
/// each tail's term left out where its bound is infinite. It lies strictly inside the bounds
/// and is below `clip(mu)` in magnitude: at mu 0.8 and sigma 1 in [-1, 1] it is 0.507. A
/// `sigma` of 0 (or not finite and positive) gives `clip(mu)`.
pub fn expected_clipped(mu: f64, sigma: f64, low: f64, high: f64) -> f64 {
    if !(sigma > 0.0 && sigma.is_finite()) {
        return mu.clamp(low, high);
    }
    let cdf = |x: f64| 0.5 * libm::erfc(-x / std::f64::consts::SQRT_2);
    let pdf = |x: f64| (-0.5 * x * x).exp() / (2.0 * std::f64::consts::PI).sqrt();
    let mut e = 0.0;
    let (mut lo_cdf, mut hi_cdf) = (0.0, 1.0);
    if low.is_finite() {
        let a = (low - mu) / sigma;
        lo_cdf = cdf(a);
        e += low * lo_cdf + sigma * pdf(a);
    }
    if high.is_finite() {
        let b = (high - mu) / sigma;
        hi_cdf = cdf(b);
        e += high * 0.5 * libm::erfc(b / std::f64::consts::SQRT_2) - sigma * pdf(b);
    }
    e + mu * (hi_cdf - lo_cdf)
}

/// The first index of the largest value (among the allowed ones under a mask).
fn argmax(v: &[f32], mask: Option<&[bool]>) -> usize {
    let allowed = |i: usize| mask.is_none_or(|m| m[i]);
    let mut best: Option<usize> = None;
    for (i, x) in v.iter().enumerate() {
        if allowed(i) && best.is_none_or(|b| *x > v[b]) {
            best = Some(i);
        }
    }
    best.unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;
    use rand::SeedableRng;

    #[test]
    fn categorical_log_prob_and_entropy_by_hand() {
        let dev = Device::Cpu;
        // logits [0, ln 3] -> p = [0.25, 0.75]
        let out = Tensor::new(&[[0.0f64, 3.0f64.ln()]], &dev).unwrap();
        let act = Tensor::new(&[[1.0f64]], &dev).unwrap();
        let (lp, ent) = ActionHead::Categorical { n: 2 }.log_prob_entropy(&out, &act, None).unwrap();
        let lp = lp.to_vec1::<f64>().unwrap()[0];
        let ent = ent.to_vec1::<f64>().unwrap()[0];
        assert!((lp - 0.75f64.ln()).abs() < 1e-12);
        assert!((ent - -(0.25 * 0.25f64.ln() + 0.75 * 0.75f64.ln())).abs() < 1e-12);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let mut a = [0.0];
        let lp = ActionHead::Categorical { n: 2 }.sample(&[0.0, 3.0f32.ln()], &[], None, true, &mut rng, &mut a);
        assert_eq!(a[0], 1.0);
        assert!((lp - 0.75f32.ln()).abs() < 1e-6);
    }

    #[test]
    fn gaussian_log_prob_and_entropy_by_hand() {
        let dev = Device::Cpu;
        let out = Tensor::new(&[[0.5f64, -1.0]], &dev).unwrap();
        let act = Tensor::new(&[[1.5f64, -1.0]], &dev).unwrap();
        let log_std = Tensor::new(&[0.0f64, 2.0f64.ln()], &dev).unwrap();
        let (lp, ent) = ActionHead::Gaussian { dim: 2 }.log_prob_entropy(&out, &act, Some(&log_std)).unwrap();
        // dim 0: z = 1, std 1: -0.5 - 0.5 ln 2pi; dim 1: z = 0, std 2: -ln 2 - 0.5 ln 2pi.
        let want = -0.5 - LOG_2PI - 2.0f64.ln();
        assert!((lp.to_vec1::<f64>().unwrap()[0] - want).abs() < 1e-12);
        let want_ent = 2.0 * (0.5 + 0.5 * LOG_2PI) + 2.0f64.ln();
        assert!((ent.to_vec1::<f64>().unwrap()[0] - want_ent).abs() < 1e-12);
    }

    /// E[clip(X, -1, 1)], X ~ N(0.8, 1), by hand from the normal tables: alpha = -1.8, beta =
    /// 0.2; Phi(-1.8) = 0.035930, Phi(0.2) = 0.579260, phi(-1.8) = 0.078950, phi(0.2) = 0.391043:
    /// -0.035930 + 0.8 * 0.543330 + (0.078950 - 0.391043) + 0.420740 = 0.507381.
    #[test]
    fn expected_clipped_by_hand() {
        assert!((expected_clipped(0.8, 1.0, -1.0, 1.0) - 0.507381).abs() < 1e-5);
        // Symmetric: the negated mean gives the negated action; a centred mean gives 0.
        assert!((expected_clipped(-0.8, 1.0, -1.0, 1.0) + 0.507381).abs() < 1e-5);
        assert!(expected_clipped(0.0, 3.0, -1.0, 1.0).abs() < 1e-12);
        // No bounds: the mean. A one-sided bound: E[max(X, 0)] = sigma phi(0) at mu 0.
        assert_eq!(expected_clipped(0.3, 2.0, f64::NEG_INFINITY, f64::INFINITY), 0.3);
        assert!((expected_clipped(0.0, 2.0, 0.0, f64::INFINITY) - 2.0 * 0.398942).abs() < 1e-5);
        // A vanishing deviation gives the clipped mean; a huge one the bounds' midpoint.
        assert!((expected_clipped(0.8, 1e-9, -1.0, 1.0) - 0.8).abs() < 1e-9);
        assert_eq!(expected_clipped(1.7, 0.0, -1.0, 1.0), 1.0);
        assert!((expected_clipped(5.0, 1e6, -1.0, 3.0) - 1.0).abs() < 1e-3);
        // Against a Monte Carlo estimate of the same clip.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let n = 200_000;
        let mc: f64 = (0..n)
            .map(|_| {
                let z: f64 = StandardNormal.sample(&mut rng);
                (1.3 + 0.7 * z).clamp(-1.0, 1.0)
            })
            .sum::<f64>()
            / n as f64;
        assert!((expected_clipped(1.3, 0.7, -1.0, 1.0) - mc).abs() < 3e-3, "{mc}");
    }

    #[test]
    fn gaussian_expected_action_is_the_clipped_mean_in_expectation() {
        let head = ActionHead::Gaussian { dim: 2 };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let mut a = [0.0f32; 2];
        let lp = head.expected(&[0.8, -0.2], &[0.0, 0.5f32.ln()], None, (&[-1.0, -1.0], &[1.0, 1.0]), &mut rng, &mut a);
        assert!((a[0] as f64 - 0.507381).abs() < 1e-5, "{a:?}");
        let want1 = expected_clipped(-0.2, 0.5, -1.0, 1.0);
        assert!((a[1] as f64 - want1).abs() < 1e-6 && (want1 + 0.2).abs() < 0.02, "{a:?}");
        // Its log-density: z = (a - mu) / sigma per dimension.
        let z0 = (0.507381 - 0.8) / 1.0;
        let z1 = (want1 + 0.2) / 0.5;
        let want = -0.5 * z0 * z0 - 0.5 * z1 * z1 - 0.5f64.ln() - LOG_2PI;
        assert!((lp as f64 - want).abs() < 1e-4, "{lp} vs {want}");
        // A categorical head takes its argmax.
        let mut c = [0.0f32];
        ActionHead::Categorical { n: 3 }.expected(&[0.1, 2.0, 0.3], &[], None, (&[], &[]), &mut rng, &mut c);
        assert_eq!(c[0], 1.0);
    }

    #[test]
    fn categorical_sampling_follows_probabilities() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut counts = [0usize; 2];
        let mut a = [0.0];
        for _ in 0..4000 {
            ActionHead::Categorical { n: 2 }.sample(&[0.0, 3.0f32.ln()], &[], None, false, &mut rng, &mut a);
            counts[a[0] as usize] += 1;
        }
        let frac = counts[1] as f64 / 4000.0;
        assert!((frac - 0.75).abs() < 0.03, "{frac}");
    }

    /// Logits [0, ln 2, ln 3, ln 4] (p = 0.1, 0.2, 0.3, 0.4), action 2 masked out: the allowed
    /// ones renormalise to 1/7, 2/7, 4/7.
    #[test]
    fn masked_actions_are_never_taken_and_renormalise() {
        let logits = [0.0f32, 2.0f32.ln(), 3.0f32.ln(), 4.0f32.ln()];
        let mask = [true, true, false, true];
        let head = ActionHead::Categorical { n: 4 };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut a = [0.0];
        let mut counts = [0usize; 4];
        for _ in 0..7000 {
            let lp = head.sample(&logits, &[], Some(&mask), false, &mut rng, &mut a);
            let k = a[0] as usize;
            counts[k] += 1;
            let want = [1.0f32 / 7.0, 2.0 / 7.0, 0.0, 4.0 / 7.0][k];
            assert!((lp - want.ln()).abs() < 1e-5, "log-prob of {k}: {lp}");
        }
        assert_eq!(counts[2], 0, "a masked action was sampled");
        assert!((counts[3] as f64 / 7000.0 - 4.0 / 7.0).abs() < 0.02, "{counts:?}");
        // The argmax skips the masked best action.
        let lp = head.sample(&[0.0, 5.0, 1.0, 0.5], &[], Some(&[true, false, true, true]), true, &mut rng, &mut a);
        assert_eq!(a[0], 2.0);
        let z = 1.0f64 + 1.0f64.exp() + 0.5f64.exp();
        assert!((lp as f64 - (1.0 - z.ln())).abs() < 1e-6);
        for _ in 0..200 {
            head.random(Some(&mask), &mut rng, &mut a);
            assert_ne!(a[0], 2.0, "the random baseline took a masked action");
        }
        // Training: the masked log-probability and entropy, by hand.
        let mut masked = logits.to_vec();
        mask_logits(&mut masked, &mask);
        let dev = Device::Cpu;
        let out = Tensor::from_slice(&masked, (1, 4), &dev).unwrap();
        let act = Tensor::new(&[[3.0f32]], &dev).unwrap();
        let (lp, ent) = head.log_prob_entropy(&out, &act, None).unwrap();
        let (lp, ent) = (lp.to_vec1::<f32>().unwrap()[0] as f64, ent.to_vec1::<f32>().unwrap()[0] as f64);
        assert!((lp - (4.0f64 / 7.0).ln()).abs() < 1e-6, "{lp}");
        let p = [1.0f64 / 7.0, 2.0 / 7.0, 4.0 / 7.0];
        let want: f64 = -p.iter().map(|p| p * p.ln()).sum::<f64>();
        assert!((ent - want).abs() < 1e-6, "{ent} vs {want}");
    }
}
