//! The joint advantage and returns of the paper, eq. 3-6, for one env's rollout.
//!
//! Data are `[T][N]` arrays flattened as `t * N + k` (N agent slots). An agent that is not
//! active at a step (it has not joined yet, or it left) is masked out of every sum: "the
//! others" of eq. 4 and 6 at step t are the agents active at step t. A slot that hosts several
//! lives in turn is one column: a life ends where `continues` is false (its advantage and
//! return chains stop there) and the next life's steps start a new chain.
//!
//! The divisor N of eq. 4 and 6 is, by default, the number of agents active at step t, `N_t`
//! ([`Divisor::ActiveAgents`]): with 200 vehicle slots and 10 vehicles present, dividing by
//! the slots would shrink every advantage 20x. For envs whose agents are all present at every
//! step the two are equal; [`Divisor::PossibleAgents`] keeps the fixed N (what this code did
//! before agents could join, and the paper's literal N). `next_value` is `V(o_{t+1}^k)`:
//! the critic's value at that agent's next slot, or at its final observation when it was
//! truncated or the rollout ended, and 0 when it terminated (no bootstrap).

/// Eq. 4: the beta-weighted mean `(own + beta * sum_{j != i} other_j) / N`, used for the mean
/// reward `r_bar_t` and the mean bootstrap value `V_bar(o_T^i)`.
pub fn eq4_weighted_mean(own: f64, others_sum: f64, beta: f64, n: f64) -> f64 {
    (own + beta * others_sum) / n
}

/// Eq. 6: `delta_t^i = (1/N) [ td_i + beta * sum_{j != i} td_j ]` with the one-step TD errors
/// `td_j = r_t^j + gamma V(o_{t+1}^j) - V(o_t^j)`.
pub fn eq6_delta(td_own: f64, td_others_sum: f64, beta: f64, n: f64) -> f64 {
    (td_own + beta * td_others_sum) / n
}

/// Eq. 6 in a consistently normalised form ([`DeltaForm::Normalised`]): the beta-weighted mean
/// `(td_i + beta * sum_{j != i} td_j) / (1 + beta * (N_t - 1))` of the TD errors
/// `td_j = r_bar_t^j + gamma V(o_{t+1}^j) - V(o_t^j)` of the eq. 4 rewards the critic is
/// trained on (eq. 3). A fitted critic then leaves every delta near zero for any beta; the
/// paper's form leaves `(N - 1) r_i / N^2` at beta = 0. At beta = 1 the two are equal whenever
/// the divisor is the agents present (the default) or all N agents are present; with the fixed
/// divisor and fewer agents present they differ.
/// `others` is the number of other agents weighted in (`N_t - 1`).
pub fn eq6_delta_normalised(td_bar_own: f64, td_bar_others_sum: f64, beta: f64, others: f64) -> f64 {
    (td_bar_own + beta * td_bar_others_sum) / (1.0 + beta * others)
}

/// Eq. 5: `A_t = delta_t + (gamma lambda) delta_{t+1} + ...`, computed backwards over one
/// agent's steps. `continues[t]` says whether step `t + 1` belongs to the same episode segment.
pub fn eq5_advantage(deltas: &[f64], continues: &[bool], gamma_lambda: f64) -> Vec<f64> {
    let mut out = vec![0.0; deltas.len()];
    let mut next = 0.0;
    for t in (0..deltas.len()).rev() {
        let carried = if continues[t] { next } else { 0.0 };
        out[t] = deltas[t] + gamma_lambda * carried;
        next = out[t];
    }
    out
}

/// Eq. 3: `R_t = r_bar_t + gamma r_bar_{t+1} + ... + gamma^k V_bar(o_T)`, backwards over one
/// agent's steps. Where `continues[t]` is false the segment ends and `tail[t]` is the bootstrap
/// (the eq. 4 mean of the final values, or 0 when the agent terminated).
pub fn eq3_discounted_return(mean_rewards: &[f64], continues: &[bool], tail: &[f64], gamma: f64) -> Vec<f64> {
    let mut out = vec![0.0; mean_rewards.len()];
    let mut next = 0.0;
    for t in (0..mean_rewards.len()).rev() {
        let after = if continues[t] { next } else { tail[t] };
        out[t] = mean_rewards[t] + gamma * after;
        next = out[t];
    }
    out
}

/// One env's rollout as the advantage sees it (all `[T * N]`, flattened `t * N + k`).
#[derive(Debug, Clone, Copy)]
pub struct EnvSteps<'a> {
    /// Possible agents N.
    pub agents: usize,
    /// `r_t^k`.
    pub rewards: &'a [f32],
    /// `V(o_t^k)`.
    pub values: &'a [f32],
    /// `V(o_{t+1}^k)`, or the final observation's value, or 0 after termination.
    pub next_values: &'a [f32],
    /// Agent k acted at step t.
    pub active: &'a [bool],
    /// Agent k terminated at step t (no bootstrap).
    pub terminated: &'a [bool],
    /// Agent k acts again at step t + 1 of the same episode inside this rollout.
    pub continues: &'a [bool],
}

/// The divisor N of eq. 4 and 6.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Divisor {
    /// A fixed number (the possible agents; 1 for single-agent GAE).
    Fixed(f64),
    /// The number of agents active at the step, `N_t`.
    ActiveAgents,
}

/// Which delta eq. 5 sums (`algorithm.delta_form`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum DeltaForm {
    /// Eq. 6 as the paper writes it ([`eq6_delta`]).
    #[default]
    Paper,
    /// [`eq6_delta_normalised`]: the TD errors of the eq. 4 rewards, weighted by beta and
    /// divided by the weights' sum.
    Normalised,
}

/// What eq. 3's discounted return bootstraps from where an agent's segment is cut (a
/// truncation or the rollout end; a termination bootstraps from 0 either way).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Bootstrap {
    /// Eq. 4's weighted mean of the agents' final values, `(V_i + beta sum_{j != i} V_j) / N`,
    /// as the paper writes eq. 3. Each `V_j` already estimates a beta-weighted return (it is
    /// trained on these targets), so weighting them again is consistent only at beta = 1:
    /// at beta = 0 it shrinks the bootstrap N times, in between it mixes the others' values
    /// in a second time.
    #[default]
    Weighted,
    /// The agent's own final value `V(o_T^i)`: the estimate of the very return being
    /// continued. Equal to [`Bootstrap::Weighted`] at beta = 1 when the agents' final values
    /// are equal.
    Own,
}

/// How agents' information is combined.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Combination {
    /// Weight of the other agents (beta of eq. 4, 6).
    pub beta: f64,
    /// The divisor N of eq. 4, 6. Single-agent GAE is `beta = 0, divisor = Fixed(1)`.
    pub divisor: Divisor,
    /// The form of eq. 6.
    pub delta: DeltaForm,
    /// The bootstrap of eq. 3.
    pub bootstrap: Bootstrap,
}

impl Combination {
    /// The paper's combination, dividing by the agents active at each step.
    pub fn macrpo(beta: f64) -> Self {
        Combination { beta, divisor: Divisor::ActiveAgents, delta: DeltaForm::Paper, bootstrap: Bootstrap::Weighted }
    }

    /// The paper's combination with the fixed divisor N (the possible agents).
    pub fn macrpo_fixed(beta: f64, agents: usize) -> Self {
        Combination {
            beta,
            divisor: Divisor::Fixed(agents as f64),
            delta: DeltaForm::Paper,
            bootstrap: Bootstrap::Weighted,
        }
    }

    /// Single-agent PPO GAE (the NIC ablations).
    pub fn independent() -> Self {
        Combination { beta: 0.0, divisor: Divisor::Fixed(1.0), delta: DeltaForm::Paper, bootstrap: Bootstrap::Weighted }
    }

    /// This combination with eq. 6 in `form`.
    pub fn with_delta(self, form: DeltaForm) -> Self {
        Combination { delta: form, ..self }
    }

    /// This combination with eq. 3 bootstrapping from `bootstrap`.
    pub fn with_bootstrap(self, bootstrap: Bootstrap) -> Self {
        Combination { bootstrap, ..self }
    }
}

/// Advantages (eq. 5 over eq. 6) and discounted returns (eq. 3 over eq. 4) of every active
/// agent-step of one env; inactive slots get 0. Returns `(advantages, returns)`.
///
/// When agent i terminates while others go on, its return ends there (tail 0: its own
/// trajectory has no future), while its last `delta` still carries the others' one-step TD
/// errors, bootstraps included, as eq. 6 writes them.
pub fn joint_advantage_and_returns(
    steps: EnvSteps<'_>,
    combination: Combination,
    gamma: f64,
    gae_lambda: f64,
) -> (Vec<f32>, Vec<f32>) {
    let n = steps.agents;
    let len = steps.rewards.len();
    let t_len = len / n;
    let Combination { beta, divisor, delta, bootstrap } = combination;
    let at = |t: usize, k: usize| t * n + k;
    let mut advantages = vec![0.0f32; len];
    let mut returns = vec![0.0f32; len];
    // Sums over the active agents of each step, so each agent's "others" is sum - own.
    let mut td_sum = vec![0.0f64; t_len];
    let mut reward_sum = vec![0.0f64; t_len];
    let mut next_value_sum = vec![0.0f64; t_len];
    let mut active_count = vec![0.0f64; t_len];
    let td = |i: usize| steps.rewards[i] as f64 + gamma * steps.next_values[i] as f64 - steps.values[i] as f64;
    for t in 0..t_len {
        for k in 0..n {
            let i = at(t, k);
            if steps.active[i] {
                td_sum[t] += td(i);
                reward_sum[t] += steps.rewards[i] as f64;
                next_value_sum[t] += steps.next_values[i] as f64;
                active_count[t] += 1.0;
            }
        }
    }
    let n_at = |t: usize| match divisor {
        Divisor::Fixed(n) => n,
        Divisor::ActiveAgents => active_count[t],
    };
    // The normalised form's TD errors of the eq. 4 rewards, and their sums over each step's
    // active agents.
    let mut td_bar = vec![0.0f64; len];
    let mut td_bar_sum = vec![0.0f64; t_len];
    if delta == DeltaForm::Normalised {
        for t in 0..t_len {
            for k in 0..n {
                let i = at(t, k);
                if steps.active[i] {
                    let own_r = steps.rewards[i] as f64;
                    let r_bar = eq4_weighted_mean(own_r, reward_sum[t] - own_r, beta, n_at(t));
                    td_bar[i] = r_bar + gamma * steps.next_values[i] as f64 - steps.values[i] as f64;
                    td_bar_sum[t] += td_bar[i];
                }
            }
        }
    }
    for k in 0..n {
        let idx: Vec<usize> = (0..t_len).map(|t| at(t, k)).filter(|&i| steps.active[i]).collect();
        if idx.is_empty() {
            continue;
        }
        let mut deltas = Vec::with_capacity(idx.len());
        let mut mean_rewards = Vec::with_capacity(idx.len());
        let mut tails = Vec::with_capacity(idx.len());
        let mut continues = Vec::with_capacity(idx.len());
        for &i in &idx {
            let t = i / n;
            let (own_td, divisor) = (td(i), n_at(t));
            deltas.push(match delta {
                DeltaForm::Paper => eq6_delta(own_td, td_sum[t] - own_td, beta, divisor),
                DeltaForm::Normalised => {
                    eq6_delta_normalised(td_bar[i], td_bar_sum[t] - td_bar[i], beta, active_count[t] - 1.0)
                }
            });
            let own_r = steps.rewards[i] as f64;
            mean_rewards.push(eq4_weighted_mean(own_r, reward_sum[t] - own_r, beta, divisor));
            let own_v = steps.next_values[i] as f64;
            tails.push(match (steps.terminated[i], bootstrap) {
                (true, _) => 0.0,
                (false, Bootstrap::Weighted) => eq4_weighted_mean(own_v, next_value_sum[t] - own_v, beta, divisor),
                (false, Bootstrap::Own) => own_v,
            });
            continues.push(steps.continues[i]);
        }
        let adv = eq5_advantage(&deltas, &continues, gamma * gae_lambda);
        let ret = eq3_discounted_return(&mean_rewards, &continues, &tails, gamma);
        for (j, &i) in idx.iter().enumerate() {
            advantages[i] = adv[j] as f32;
            returns[i] = ret[j] as f32;
        }
    }
    (advantages, returns)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: &[f32], b: &[f64]) {
        assert_eq!(a.len(), b.len());
        for (x, y) in a.iter().zip(b) {
            assert!((*x as f64 - y).abs() < 1e-5, "{a:?} vs {b:?}");
        }
    }

    #[test]
    fn eq4_and_eq6_by_hand() {
        assert_eq!(eq4_weighted_mean(1.0, 3.0, 0.5, 2.0), 1.25);
        assert_eq!(eq6_delta(-0.5, 1.0, 1.0, 3.0), 0.5 / 3.0);
        assert_eq!(eq6_delta(-0.5, 1.0, 0.0, 3.0), -0.5 / 3.0);
    }

    #[test]
    fn eq5_and_eq3_restart_at_segment_ends() {
        // deltas 1, 2 | 4 with gamma*lambda 0.5: A = 1 + 0.5*2 = 2, 2, 4.
        let a = eq5_advantage(&[1.0, 2.0, 4.0], &[true, false, false], 0.5);
        assert_eq!(a, vec![2.0, 2.0, 4.0]);
        // rewards 1, 1 | 2, tails 10 (truncated) and 0; gamma 0.9: R1 = 1 + 9 = 10, R0 = 1 + 9 = 10.
        let r = eq3_discounted_return(&[1.0, 1.0, 2.0], &[true, false, false], &[0.0, 10.0, 0.0], 0.9);
        assert!((r[1] - 10.0).abs() < 1e-12 && (r[0] - 10.0).abs() < 1e-12 && r[2] == 2.0);
    }

    /// Two agents, two steps, truncated after step 1 (bootstrap from the final values).
    /// r = [[1, 3], [2, 0]], V = [[0.5, 1], [1, 2]], V_final = [4, 6], gamma 0.5, lambda 1.
    type Columns = (Vec<f32>, Vec<f32>, Vec<f32>, Vec<bool>, Vec<bool>, Vec<bool>);

    fn steps(agents: usize, c: &Columns) -> EnvSteps<'_> {
        EnvSteps {
            agents,
            rewards: &c.0,
            values: &c.1,
            next_values: &c.2,
            active: &c.3,
            terminated: &c.4,
            continues: &c.5,
        }
    }

    fn two_agents_truncated() -> Columns {
        let rewards = vec![1.0, 3.0, 2.0, 0.0];
        let values = vec![0.5, 1.0, 1.0, 2.0];
        let next_values = vec![1.0, 2.0, 4.0, 6.0];
        (rewards, values, next_values, vec![true; 4], vec![false; 4], vec![true, true, false, false])
    }

    #[test]
    fn n2_beta_0_half_1_truncated_bootstraps() {
        let (r, v, nv, act, term, cont) = two_agents_truncated();
        let columns = (r, v, nv, act, term, cont);
        let steps = steps(2, &columns);
        // td: t0: a0 = 1 + 0.5*1 - 0.5 = 1, a1 = 3 + 1 - 1 = 3; t1: a0 = 2 + 2 - 1 = 3, a1 = 0 + 3 - 2 = 1.
        for (beta, adv, ret) in [
            // beta 0: delta = td/2. A0 = [0.5 + 0.5*1.5, 1.5] = [1.25, 1.5]; A1 = [1.5 + 0.5*0.5, 0.5].
            // returns: rbar = r/2, tail = Vfinal/2: a0 t1 = 1 + 0.5*2 = 2, t0 = 0.5 + 0.5*2 = 1.5;
            // a1 t1 = 0 + 0.5*3 = 1.5, t0 = 1.5 + 0.75 = 2.25.
            (0.0, [1.25, 1.75, 1.5, 0.5], [1.5, 2.25, 2.0, 1.5]),
            // beta 0.5: delta t0 a0 = (1 + 1.5)/2 = 1.25, a1 = (3 + 0.5)/2 = 1.75;
            // t1 a0 = (3 + 0.5)/2 = 1.75, a1 = (1 + 1.5)/2 = 1.25. A = t0 + 0.5 t1.
            // rbar t0: a0 (1 + 1.5)/2 = 1.25, a1 (3 + 0.5)/2 = 1.75; t1: a0 1, a1 0.5.
            // tails: a0 (4 + 3)/2 = 3.5, a1 (6 + 2)/2 = 4. R t1: a0 1 + 1.75 = 2.75, a1 0.5 + 2 = 2.5.
            // R t0: a0 1.25 + 1.375 = 2.625, a1 1.75 + 1.25 = 3.
            (0.5, [1.25 + 0.875, 1.75 + 0.625, 1.75, 1.25], [2.625, 3.0, 2.75, 2.5]),
            // beta 1: both agents share delta (sum)/2: t0 2, t1 2 -> A t0 3, t1 2.
            // rbar t0 2, t1 1; tail 5. R t1 = 1 + 2.5 = 3.5, R t0 = 2 + 1.75 = 3.75.
            (1.0, [3.0, 3.0, 2.0, 2.0], [3.75, 3.75, 3.5, 3.5]),
        ] {
            let (a, rt) = joint_advantage_and_returns(steps, Combination::macrpo_fixed(beta, 2), 0.5, 1.0);
            close(&a, &adv);
            close(&rt, &ret);
        }
    }

    #[test]
    fn the_own_bootstrap_continues_each_return_from_its_own_final_value() {
        let columns = two_agents_truncated();
        let steps = steps(2, &columns);
        // Final values (next_values at t1): a0 4, a1 6; the rewards' weighting is eq. 4's.
        for (beta, ret) in [
            // beta 0: rbar = r/2; tails 4 and 6 (the weighted bootstrap halves them: 2, 3).
            // a0 t1 = 1 + 0.5*4 = 3, t0 = 0.5 + 0.5*3 = 2; a1 t1 = 0 + 0.5*6 = 3, t0 = 1.5 + 1.5 = 3.
            (0.0, [2.0, 3.0, 3.0, 3.0]),
            // beta 0.5: rbar t0 [1.25, 1.75], t1 [1, 0.5]. a0 t1 = 1 + 2 = 3, t0 = 1.25 + 1.5 = 2.75;
            // a1 t1 = 0.5 + 3 = 3.5, t0 = 1.75 + 1.75 = 3.5.
            (0.5, [2.75, 3.5, 3.0, 3.5]),
            // beta 1: rbar t0 2, t1 1. a0 t1 = 1 + 2 = 3, t0 = 2 + 1.5 = 3.5; a1 t1 = 1 + 3 = 4, t0 = 4.
            (1.0, [3.5, 4.0, 3.0, 4.0]),
        ] {
            let c = Combination::macrpo_fixed(beta, 2).with_bootstrap(Bootstrap::Own);
            let (a, rt) = joint_advantage_and_returns(steps, c, 0.5, 1.0);
            close(&rt, &ret);
            // The advantages do not depend on the bootstrap of the returns.
            let (paper, _) = joint_advantage_and_returns(steps, Combination::macrpo_fixed(beta, 2), 0.5, 1.0);
            assert_eq!(a, paper);
        }
    }

    #[test]
    fn eq6_normalised_by_hand() {
        // (own + beta * others) / (1 + beta * (N - 1)): N = 3, beta 0.5 -> weights sum 2.
        assert_eq!(eq6_delta_normalised(1.0, 3.0, 0.5, 2.0), 1.25);
        assert_eq!(eq6_delta_normalised(-0.5, 7.0, 0.0, 2.0), -0.5);
    }

    #[test]
    fn normalised_delta_by_hand_and_equal_to_the_papers_at_beta_1() {
        let columns = two_agents_truncated();
        let steps = steps(2, &columns);
        // td_bar_j = r_bar_j + 0.5 V' - V, gamma 0.5, lambda 1 (so A_t = d_t + 0.5 d_{t+1}).
        // beta 0: r_bar = r / 2: t0 [0.5, 1.5], t1 [1, 0] -> td_bar t0 [0.5 + 0.5 - 0.5, 1.5 + 1 - 1] =
        // [0.5, 1.5], t1 [1 + 2 - 1, 0 + 3 - 2] = [2, 1]; delta = own. A t0 = [0.5 + 1, 1.5 + 0.5].
        // beta 0.5: r_bar t0 [1.25, 1.75], t1 [1, 0.5] -> td_bar t0 [1.25, 1.75], t1 [2, 1.5];
        // delta = (own + 0.5 other) / 1.5: t0 [2.125, 2.375] / 1.5, t1 [2.75, 2.5] / 1.5.
        // beta 1: the paper's [3, 3, 2, 2].
        for (beta, adv) in [
            (0.0, [1.5, 2.0, 2.0, 1.0]),
            (0.5, [(2.125 + 0.5 * 2.75) / 1.5, (2.375 + 0.5 * 2.5) / 1.5, 2.75 / 1.5, 2.5 / 1.5]),
            (1.0, [3.0, 3.0, 2.0, 2.0]),
        ] {
            let c = Combination::macrpo_fixed(beta, 2).with_delta(DeltaForm::Normalised);
            let (a, rt) = joint_advantage_and_returns(steps, c, 0.5, 1.0);
            close(&a, &adv);
            // The returns (the critic's targets) are the paper's in either form.
            let (_, paper) = joint_advantage_and_returns(steps, Combination::macrpo_fixed(beta, 2), 0.5, 1.0);
            assert_eq!(rt, paper);
        }
    }

    /// At beta = 1 the two forms agree with the divisor of the agents present, also when one
    /// is absent, and differ with the fixed divisor then (`sum r / N + (gamma sum V' - sum V) /
    /// N_t` against `(sum r + gamma sum V' - sum V) / N`).
    #[test]
    fn at_beta_1_the_forms_agree_unless_a_fixed_divisor_meets_an_absent_agent() {
        // Three slots, one step, agent 2 absent; r = [1, 2], V = [0.5, 1], terminated.
        let columns: Columns = (
            vec![1.0, 2.0, 0.0],
            vec![0.5, 1.0, 0.0],
            vec![0.0; 3],
            vec![true, true, false],
            vec![true, true, false],
            vec![false; 3],
        );
        let steps = steps(3, &columns);
        let active = Combination::macrpo(1.0);
        let (a, _) = joint_advantage_and_returns(steps, active, 0.9, 1.0);
        let (b, _) = joint_advantage_and_returns(steps, active.with_delta(DeltaForm::Normalised), 0.9, 1.0);
        close(&a, &[0.75, 0.75, 0.0]); // (3 - 1.5) / 2
        close(&b, &[0.75, 0.75, 0.0]);
        let fixed = Combination::macrpo_fixed(1.0, 3);
        let (a, _) = joint_advantage_and_returns(steps, fixed, 0.9, 1.0);
        let (b, _) = joint_advantage_and_returns(steps, fixed.with_delta(DeltaForm::Normalised), 0.9, 1.0);
        close(&a, &[0.5, 0.5, 0.0]); // (3 - 1.5) / 3
        close(&b, &[0.25, 0.25, 0.0]); // 3 / 3 - 1.5 / 2
    }

    /// One-step episodes and a critic that has fitted eq. 3's returns exactly, V = r_bar: the
    /// normalised deltas vanish for every beta; the paper's keep `r_i - r_bar_i` (divided and
    /// mixed), zero only at beta = 1.
    #[test]
    fn a_fitted_critic_leaves_no_normalised_delta() {
        let (r, n) = ([1.0f32, 3.0, -2.0], 3.0);
        for beta in [0.0, 0.25, 0.5, 1.0] {
            let total: f32 = r.iter().sum();
            let v: Vec<f32> = r.iter().map(|x| (x + beta as f32 * (total - x)) / n as f32).collect();
            let columns = (r.to_vec(), v, vec![0.0; 3], vec![true; 3], vec![true; 3], vec![false; 3]);
            let steps = steps(3, &columns);
            let c = Combination::macrpo_fixed(beta, 3);
            let (normalised, _) = joint_advantage_and_returns(steps, c.with_delta(DeltaForm::Normalised), 0.99, 0.95);
            close(&normalised, &[0.0; 3]);
            let (paper, _) = joint_advantage_and_returns(steps, c, 0.99, 0.95);
            let biased = paper.iter().any(|a| a.abs() > 1e-3);
            assert_eq!(biased, beta < 1.0, "beta {beta}: {paper:?}");
        }
    }

    #[test]
    fn terminated_does_not_bootstrap() {
        let (r, v, mut nv, act, mut term, cont) = two_agents_truncated();
        term[2] = true;
        term[3] = true;
        nv[2] = 0.0;
        nv[3] = 0.0;
        let columns = (r, v, nv, act, term, cont);
        let steps = steps(2, &columns);
        // beta 1, gamma 0.5, lambda 1: td t1: a0 = 2 - 1 = 1, a1 = 0 - 2 = -2 -> delta -0.5 each.
        // t0 deltas as before: 2. A t0 = 2 - 0.25 = 1.75. Returns: R t1 = 1, R t0 = 2 + 0.5 = 2.5.
        let (a, rt) = joint_advantage_and_returns(steps, Combination::macrpo_fixed(1.0, 2), 0.5, 1.0);
        close(&a, &[1.75, 1.75, -0.5, -0.5]);
        close(&rt, &[2.5, 2.5, 1.0, 1.0]);
    }

    #[test]
    fn n3_with_an_agent_that_finishes_first() {
        // Three agents, two steps. Agent 2 terminates at step 0 (inactive at step 1); agents 0 and
        // 1 are truncated after step 1. gamma 1, lambda 1, beta 1, N = 3.
        // r = [[1, 2, 3], [1, 1, -]], V = [[0, 0, 1], [1, 2, -]], next: [[1, 2, 0], [3, 3, -]].
        let r = vec![1.0, 2.0, 3.0, 1.0, 1.0, 0.0];
        let v = vec![0.0, 0.0, 1.0, 1.0, 2.0, 0.0];
        let nv = vec![1.0, 2.0, 0.0, 3.0, 3.0, 0.0];
        let act = vec![true, true, true, true, true, false];
        let term = vec![false, false, true, false, false, false];
        let cont = vec![true, true, false, false, false, false];
        let columns = (r, v, nv, act, term, cont);
        let steps = steps(3, &columns);
        // td t0 = [2, 4, 2] (sum 8) -> delta 8/3 each; td t1 = [3, 2] (sum 5; agent 2 masked) -> 5/3.
        // A: a0, a1 at t0 = 8/3 + 5/3 = 13/3; a2 at t0 = 8/3 (it does not continue); t1 = 5/3.
        // Returns: rbar t0 = 6/3 = 2 for all; t1 = 2/3. Tails at t1: (3 + 3)/3 = 2 for a0, a1.
        // R t1 = 2/3 + 2 = 8/3; R t0 (a0, a1) = 2 + 8/3 = 14/3; a2 terminated: R = 2.
        let (a, rt) = joint_advantage_and_returns(steps, Combination::macrpo_fixed(1.0, 3), 1.0, 1.0);
        close(&a, &[13.0 / 3.0, 13.0 / 3.0, 8.0 / 3.0, 5.0 / 3.0, 5.0 / 3.0, 0.0]);
        close(&rt, &[14.0 / 3.0, 14.0 / 3.0, 2.0, 8.0 / 3.0, 8.0 / 3.0, 0.0]);
        // beta 0.5: delta t0 a0 = (2 + 0.5*6)/3 = 5/3, a1 = (4 + 0.5*4)/3 = 2, a2 = (2 + 0.5*6)/3 = 5/3;
        // t1 a0 = (3 + 1)/3 = 4/3, a1 = (2 + 1.5)/3 = 7/6.
        let (a, _) = joint_advantage_and_returns(steps, Combination::macrpo_fixed(0.5, 3), 1.0, 1.0);
        close(&a, &[5.0 / 3.0 + 4.0 / 3.0, 2.0 + 7.0 / 6.0, 5.0 / 3.0, 4.0 / 3.0, 7.0 / 6.0, 0.0]);
    }

    /// Lives that join and leave: three slots, six steps, gamma 1, lambda 1, beta 1.
    /// Slot 0: agent A, present all along (the rollout ends after step 5; V(o_6) = 3).
    /// Slot 1: agent B joins at step 2, terminates at step 3; its slot is reused by D at step 5.
    /// Slot 2: agent C joins at step 4.
    #[test]
    fn lives_that_join_and_leave_divide_by_the_agents_present() {
        let (n, t_len) = (3, 6);
        let mut c: Columns =
            (vec![0.0; 18], vec![0.0; 18], vec![0.0; 18], vec![false; 18], vec![false; 18], vec![false; 18]);
        let at = |t: usize, k: usize| t * n + k;
        for t in 0..t_len {
            c.0[at(t, 0)] = 1.0; // A's reward 1 at every step
            c.3[at(t, 0)] = true;
            c.5[at(t, 0)] = t < 5;
        }
        c.1[at(2, 0)] = 1.0; // V(A, 2) = 1, so A's next value at step 1 is 1
        c.2[at(1, 0)] = 1.0;
        c.2[at(5, 0)] = 3.0; // A's bootstrap at the rollout end
        for (t, r, cont) in [(2, 2.0, true), (3, 4.0, false)] {
            c.0[at(t, 1)] = r; // B
            c.3[at(t, 1)] = true;
            c.5[at(t, 1)] = cont;
        }
        c.4[at(3, 1)] = true; // B terminates: no bootstrap
        c.0[at(5, 1)] = 6.0; // D, a new life in slot 1 (its chain does not join B's)
        c.3[at(5, 1)] = true;
        for (t, r, cont) in [(4, 0.0, true), (5, 3.0, false)] {
            c.0[at(t, 2)] = r; // C
            c.3[at(t, 2)] = true;
            c.5[at(t, 2)] = cont;
        }
        let steps = steps(n, &c);
        // Agents present N_t = 1, 1, 2, 2, 2, 3. TD errors r + V' - V:
        // t0: A 1. t1: A 1 + 1 = 2. t2: A 1 - 1 = 0, B 2. t3: A 1, B 4. t4: A 1, C 0.
        // t5: A 1 + 3 = 4, C 3, D 6.
        // eq. 6, beta 1 (every present agent gets sum / N_t): 1, 2, 1, 2.5, 0.5, 13/3.
        // eq. 5 backwards along each life:
        // A: t5 13/3, t4 29/6, t3 22/3, t2 25/3, t1 31/3, t0 34/3. B: t3 2.5, t2 3.5.
        // C: t5 13/3, t4 29/6. D: t5 13/3.
        let (a, ret) = joint_advantage_and_returns(steps, Combination::macrpo(1.0), 1.0, 1.0);
        let mut want_a = vec![0.0f64; 18];
        for (t, v) in [34.0 / 3.0, 31.0 / 3.0, 25.0 / 3.0, 22.0 / 3.0, 29.0 / 6.0, 13.0 / 3.0].iter().enumerate() {
            want_a[at(t, 0)] = *v;
        }
        want_a[at(2, 1)] = 3.5;
        want_a[at(3, 1)] = 2.5;
        want_a[at(5, 1)] = 13.0 / 3.0;
        want_a[at(4, 2)] = 29.0 / 6.0;
        want_a[at(5, 2)] = 13.0 / 3.0;
        close(&a, &want_a);
        // eq. 4 mean rewards: 1, 1, 1.5, 2.5, 0.5, 10/3; tails at step 5 (not terminated): the mean
        // of the present agents' final values (3 + 0 + 0) / 3 = 1; B's tail is 0 (terminated).
        // eq. 3: A: t5 13/3, t4 29/6, t3 22/3, t2 53/6, t1 59/6, t0 65/6. B: t3 2.5, t2 4.
        // C: t5 13/3, t4 29/6. D: t5 13/3.
        let mut want_r = vec![0.0f64; 18];
        for (t, v) in [65.0 / 6.0, 59.0 / 6.0, 53.0 / 6.0, 22.0 / 3.0, 29.0 / 6.0, 13.0 / 3.0].iter().enumerate() {
            want_r[at(t, 0)] = *v;
        }
        want_r[at(2, 1)] = 4.0;
        want_r[at(3, 1)] = 2.5;
        want_r[at(5, 1)] = 13.0 / 3.0;
        want_r[at(4, 2)] = 29.0 / 6.0;
        want_r[at(5, 2)] = 13.0 / 3.0;
        close(&ret, &want_r);
        // With the fixed N = 3 every delta is divided by 3 whoever is present: A's advantage at
        // step 0 is (1 + 2 + 2 + 5 + 1 + 13) / 3 = 8 instead of 34/3.
        let (fixed, _) = joint_advantage_and_returns(steps, Combination::macrpo_fixed(1.0, 3), 1.0, 1.0);
        assert!((fixed[0] - 8.0).abs() < 1e-5, "{}", fixed[0]);
    }

    #[test]
    fn independent_is_single_agent_gae() {
        let (r, v, nv, act, term, cont) = two_agents_truncated();
        let columns = (r, v, nv, act, term, cont);
        let steps = steps(2, &columns);
        // td as above; A a0 = [1 + 0.5*3, 3], a1 = [3 + 0.5, 1]; R a0 t1 = 2 + 2 = 4, t0 = 1 + 2 = 3;
        // a1 t1 = 0 + 3 = 3, t0 = 3 + 1.5 = 4.5.
        let (a, rt) = joint_advantage_and_returns(steps, Combination::independent(), 0.5, 1.0);
        close(&a, &[2.5, 3.5, 3.0, 1.0]);
        close(&rt, &[3.0, 4.5, 4.0, 3.0]);
    }
}
