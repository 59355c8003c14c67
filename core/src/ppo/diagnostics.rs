//! What the update reports: a minibatch's gradients with the actors' diagnostics
//! ([`MinibatchGradients`], [`ActorStats`]), an update's means ([`UpdateStats`]) and the
//! critic's explained variance on a rollout.

use candle_core::Tensor;

/// The actors' diagnostics of one minibatch (with several groups, their means weighted by the
/// groups' steps in the minibatch: [`ActorStats::combined`]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ActorStats {
    /// The actor loss (eq. 7, entropy bonus included).
    pub loss: f64,
    /// Mean policy entropy, nats.
    pub entropy: f64,
    /// Approximate KL divergence `E[old_logp - logp]` from the collecting policy, nats.
    pub approx_kl: f64,
    /// Fraction of the steps whose probability ratio left the clip range.
    pub clip_fraction: f64,
}

impl ActorStats {
    /// Several groups' diagnostics, each with its steps `(stats, steps)`, as one: one group's
    /// own, else the means weighted by steps.
    pub fn combined(parts: &[(ActorStats, f64)]) -> ActorStats {
        if let [(one, _)] = parts {
            return *one;
        }
        let total: f64 = parts.iter().map(|(_, w)| w).sum::<f64>().max(1.0);
        let mut out = ActorStats::default();
        for (st, w) in parts {
            out.loss += st.loss * w / total;
            out.entropy += st.entropy * w / total;
            out.approx_kl += st.approx_kl * w / total;
            out.clip_fraction += st.clip_fraction * w / total;
        }
        out
    }
}

/// The critic's explained variance `1 - Var[R - V] / Var[R]` over the agent-steps where
/// `active` holds: how much of the returns' spread the values `V` predict (1: all of it, 0: no
/// more than their mean, below 0: worse than the mean). NaN when fewer than two steps are
/// active or the returns do not vary, where it is undefined. The sums run in f64.
pub fn explained_variance(values: &[f32], returns: &[f32], active: &[bool]) -> f64 {
    // (return, error) of each active step.
    let steps =
        || values.iter().zip(returns).zip(active).filter(|(_, a)| **a).map(|((v, r), _)| (*r as f64, (*r - *v) as f64));
    let n = steps().count() as f64;
    if n < 2.0 {
        return f64::NAN;
    }
    let (sum_r, sum_e) = steps().fold((0.0, 0.0), |(sr, se), (r, e)| (sr + r, se + e));
    let (mean_r, mean_e) = (sum_r / n, sum_e / n);
    // Two passes: the deviations from the means, so a large mean costs no precision.
    let (ss_r, ss_e) =
        steps().fold((0.0, 0.0), |(sr, se), (r, e)| (sr + (r - mean_r).powi(2), se + (e - mean_e).powi(2)));
    if ss_r <= 0.0 { f64::NAN } else { 1.0 - ss_e / ss_r }
}

/// The unclipped gradients of one minibatch and its losses.
#[derive(Debug)]
pub struct MinibatchGradients {
    /// Per group with windows in the minibatch (None: none), its actor's parameters then the
    /// log-std, in its optimizer's order.
    pub actor: Vec<Option<Vec<Tensor>>>,
    /// Critic parameters, in the critic optimizer's order.
    pub critic: Vec<Tensor>,
    /// The actors' diagnostics (with several groups, their means weighted by the groups' steps
    /// in the minibatch).
    pub actor_stats: ActorStats,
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
    /// Mean actor gradient norm before clipping (with several groups: the mean of theirs).
    pub actor_grad_norm: f64,
    /// Mean critic gradient norm before clipping.
    pub critic_grad_norm: f64,
    /// Minibatch updates done.
    pub minibatches: usize,
    /// Actor optimizer steps skipped because the actor loss or its gradients were not finite
    /// (one per group and minibatch: a group's step is skipped when its gradient norm is not
    /// finite, or when the groups' combined loss is not); the actor means above leave their
    /// minibatches out.
    pub skipped_actor_steps: usize,
    /// Critic optimizer steps skipped because the critic loss or its gradients were not
    /// finite; the critic means above leave their minibatches out.
    pub skipped_critic_steps: usize,
    /// Minibatches in which an actor step was skipped (the actor means leave them out).
    #[serde(skip)]
    pub(super) skipped_actor_batches: usize,
}

impl UpdateStats {
    /// Turns the sums of [`Learner::update`](super::Learner::update)'s minibatches into means over the minibatches
    /// whose steps were taken (NaN when every one was skipped).
    pub(super) fn finish(&mut self) {
        let actor_batches = self.minibatches.saturating_sub(self.skipped_actor_batches);
        let critic_batches = self.minibatches.saturating_sub(self.skipped_critic_steps);
        let all = self.minibatches;
        let mean = |sum: &mut f64, n: usize| *sum = if n == 0 && all > 0 { f64::NAN } else { *sum / n.max(1) as f64 };
        for v in [&mut self.actor_loss, &mut self.entropy, &mut self.approx_kl, &mut self.clip_fraction] {
            mean(v, actor_batches);
        }
        mean(&mut self.actor_grad_norm, actor_batches);
        mean(&mut self.critic_loss, critic_batches);
        mean(&mut self.critic_grad_norm, critic_batches);
    }

    /// Optimizer steps skipped for non-finite losses or gradients, actors' and critic's.
    pub fn skipped_steps(&self) -> usize {
        self.skipped_actor_steps + self.skipped_critic_steps
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn explained_variance_by_hand() {
        // Returns 1, 2, 3, 4 (variance 1.25); values 1, 2, 3, 2: errors 0, 0, 0, 2, whose
        // variance is 4/4 - (2/4)^2 = 0.75, so 1 - 0.75 / 1.25 = 0.4. The inactive fifth step
        // (a huge error) is left out.
        let ev = explained_variance(
            &[1.0, 2.0, 3.0, 2.0, -50.0],
            &[1.0, 2.0, 3.0, 4.0, 9.0],
            &[true, true, true, true, false],
        );
        assert!((ev - 0.4).abs() < 1e-12, "{ev}");
        // Perfect values explain everything; the returns' mean explains nothing; a constant
        // offset costs nothing (the variance of the error is what counts).
        let r = [1.0, 2.0, 3.0, 4.0];
        let all = [true; 4];
        assert_eq!(explained_variance(&r, &r, &all), 1.0);
        assert_eq!(explained_variance(&[2.5; 4], &r, &all), 0.0);
        assert_eq!(explained_variance(&[0.0, 1.0, 2.0, 3.0], &r, &all), 1.0);
        // Values that go against the returns explain less than nothing: errors -3, -1, 1, 3
        // have variance 5, four times the returns' 1.25.
        assert_eq!(explained_variance(&[4.0, 3.0, 2.0, 1.0], &r, &all), -3.0);
    }

    #[test]
    fn explained_variance_is_undefined_without_spread() {
        assert!(explained_variance(&[0.0, 1.0], &[2.0, 2.0], &[true, true]).is_nan());
        assert!(explained_variance(&[0.0, 1.0], &[1.0, 2.0], &[true, false]).is_nan());
        assert!(explained_variance(&[], &[], &[]).is_nan());
    }

    #[test]
    fn groups_combine_weighted_by_their_steps() {
        let a = ActorStats { loss: 1.0, entropy: 2.0, approx_kl: 0.1, clip_fraction: 0.5 };
        let b = ActorStats { loss: 4.0, entropy: 8.0, approx_kl: 0.4, clip_fraction: 0.0 };
        assert_eq!(ActorStats::combined(&[(a, 7.0)]), a, "one group is its own");
        // Weights 1 and 3: loss (1 + 12) / 4 = 3.25, entropy (2 + 24) / 4 = 6.5,
        // KL (0.1 + 1.2) / 4 = 0.325, clip fraction 0.5 / 4 = 0.125.
        let c = ActorStats::combined(&[(a, 1.0), (b, 3.0)]);
        let want = [3.25, 6.5, 0.325, 0.125];
        for (got, want) in [c.loss, c.entropy, c.approx_kl, c.clip_fraction].into_iter().zip(want) {
            assert!((got - want).abs() < 1e-12, "{c:?}");
        }
    }
}
