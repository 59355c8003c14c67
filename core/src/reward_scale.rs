//! Reward scaling by the running standard deviation of the discounted return
//! (`algorithm.reward_scale = "return-std"`): the rewards eq. 3-6 learn from are divided by the
//! standard deviation of every agent's discounted return so far (`G <- gamma G + r`, restarted
//! when its episode ends), kept over the whole run. Stable-Baselines3's `VecNormalize`
//! (`norm_reward`) and the "reward scaling" of Engstrom et al. (2020, "Implementation matters
//! in deep policy gradients") do the same. The critic's targets then stay near unit size
//! whatever the env's reward units: a traffic network whose waiting times sum to thousands
//! gives the critic the same problem as one whose rewards sum to a few units, and a jam no
//! longer makes losses of 1e5 that swamp the update. Scores, evaluations and the env's metrics
//! keep the env's own rewards; only learning sees the scaled ones.

use crate::rollout::Rollout;
use serde::{Deserialize, Serialize};

/// Count, mean and sum of squared deviations of a stream of numbers (Chan et al.'s parallel
/// update, batch by batch).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct RunningMoments {
    /// Numbers seen.
    pub count: f64,
    /// Their mean.
    pub mean: f64,
    /// Their sum of squared deviations from the mean.
    pub m2: f64,
}

impl RunningMoments {
    /// Takes in a batch.
    pub fn add(&mut self, xs: &[f64]) {
        if xs.is_empty() {
            return;
        }
        let n = xs.len() as f64;
        let mean = xs.iter().sum::<f64>() / n;
        let m2: f64 = xs.iter().map(|x| (x - mean) * (x - mean)).sum();
        let total = self.count + n;
        let delta = mean - self.mean;
        self.mean += delta * n / total;
        self.m2 += m2 + delta * delta * self.count * n / total;
        self.count = total;
    }

    /// The population variance (0 before two numbers).
    pub fn variance(&self) -> f64 {
        if self.count < 2.0 { 0.0 } else { self.m2 / self.count }
    }
}

/// The discounted returns under way and their running moments.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RewardScale {
    /// The running moments of the discounted returns (kept in checkpoints).
    pub moments: RunningMoments,
    /// Per env and agent slot, the discounted return of its episode so far (`[E*N]`).
    running: Vec<f64>,
}

/// Below this standard deviation rewards are not scaled up further (1e-4 of a reward unit).
const MIN_STD: f64 = 1e-4;

impl RewardScale {
    /// From moments saved in a checkpoint (no returns under way: a resumed run starts new
    /// episodes).
    pub fn from_moments(moments: RunningMoments) -> Self {
        RewardScale { moments, running: Vec::new() }
    }

    /// Takes in a rollout's rewards, step by step per env and agent: each active agent-step
    /// extends its discounted return, whose value joins the moments; an episode's end (its
    /// agent terminated or truncated) or an absent agent restarts it. `carried`: the rollout
    /// continues the previous one's episodes (else every return starts anew).
    pub fn observe(&mut self, r: &Rollout, gamma: f64, carried: bool) {
        let (envs, steps, n) = (r.envs, r.steps, r.agents);
        if !carried || self.running.len() != envs * n {
            self.running = vec![0.0; envs * n];
        }
        let mut seen = Vec::with_capacity(envs * steps * n);
        for e in 0..envs {
            for t in 0..steps {
                for a in 0..n {
                    let i = (e * steps + t) * n + a;
                    let g = &mut self.running[e * n + a];
                    if !r.active[i] {
                        *g = 0.0;
                        continue;
                    }
                    *g = gamma * *g + f64::from(r.rewards[i]);
                    seen.push(*g);
                    if r.terminated[i] || r.truncated[i] {
                        *g = 0.0;
                    }
                }
            }
        }
        self.moments.add(&seen);
    }

    /// What the rewards are multiplied by: 1 / the returns' standard deviation (1 before any).
    pub fn factor(&self) -> f64 {
        if self.moments.count < 2.0 { 1.0 } else { 1.0 / self.moments.variance().sqrt().max(MIN_STD) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn moments_by_batches_equal_those_of_the_whole() {
        let xs = [3.0, -1.0, 4.0, 1.0, -5.0, 9.0, 2.0];
        let mut m = RunningMoments::default();
        m.add(&xs[..3]);
        m.add(&[]);
        m.add(&xs[3..]);
        let mean = xs.iter().sum::<f64>() / 7.0;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / 7.0;
        assert!((m.mean - mean).abs() < 1e-12 && (m.variance() - var).abs() < 1e-12, "{m:?}");
        assert_eq!(m.count, 7.0);
    }

    /// One env, two agent slots, four steps, gamma 0.5, by hand: slot 0 acts throughout and its
    /// episode ends (truncated) at step 1; slot 1 is absent at step 2.
    /// Slot 0: G = 1, 0.5*1 + 2 = 2.5 (truncated: restart), 4, 0.5*4 + 0 = 2.
    /// Slot 1: G = -2, 0.5*-2 + 2 = 1, (absent: restart), 3.
    #[test]
    fn returns_are_discounted_per_agent_and_restart_at_an_episode_end() {
        let r = Rollout {
            envs: 1,
            steps: 4,
            agents: 2,
            rewards: vec![1.0, -2.0, 2.0, 2.0, 4.0, 9.0, 0.0, 3.0],
            active: vec![true, true, true, true, true, false, true, true],
            terminated: vec![false; 8],
            truncated: vec![false, false, true, false, false, false, false, false],
            ..Rollout::default()
        };
        let mut s = RewardScale::default();
        assert_eq!(s.factor(), 1.0);
        s.observe(&r, 0.5, false);
        let seen = [1.0, -2.0, 2.5, 1.0, 4.0, 2.0, 3.0];
        let mut m = RunningMoments::default();
        m.add(&seen);
        assert_eq!(s.moments, m);
        assert!((s.factor() - 1.0 / m.variance().sqrt()).abs() < 1e-12);
        // Carried on, slot 0 (not ended) goes on from 2 and slot 1 from 3; a fresh rollout
        // starts both from 0.
        let one = Rollout {
            envs: 1,
            steps: 1,
            agents: 2,
            rewards: vec![1.0, 1.0],
            active: vec![true, true],
            terminated: vec![false; 2],
            truncated: vec![false; 2],
            ..Rollout::default()
        };
        let mut carried = s.clone();
        carried.observe(&one, 0.5, true);
        let mut fresh = s.clone();
        fresh.observe(&one, 0.5, false);
        let (mut mc, mut mf) = (m, m);
        mc.add(&[2.0, 2.5]);
        mf.add(&[1.0, 1.0]);
        assert_eq!((carried.moments, fresh.moments), (mc, mf));
    }
}
