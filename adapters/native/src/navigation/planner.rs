//! The navigation env's own controllers, `macrpo eval --baseline planner` and `--baseline
//! avoiding-planner`: planners that know the dynamics. Each agent searches every sequence of
//! its own discrete actions over the next few steps, integrated with the env's own force,
//! damping and step ([`action_force`], [`integrate`]), and takes the first action of the
//! sequence of least cost. The `planner` is blind to the other agents (cost: the summed distance
//! to its landmark); the `avoiding-planner` also predicts each other agent over the same steps
//! (by the blind planner's choices) and adds [`CONTACT_COST`] for every predicted contact. Neither
//! models the contact force. What they score says what the distance term alone, and distance
//! with collisions avoided, allow on a set of episodes, so a trained policy can be compared with
//! them on the same episodes (README, "Results").

use super::{NAVIGATION_ACTIONS, NavigationConfig, NavigationState, action_force, dist, integrate};

/// What the `avoiding-planner` charges for one predicted contact with another agent: the
/// reward the two agents lose together for a step in contact (1 each).
pub const CONTACT_COST: f32 = 2.0;

/// The deepest lookahead [`planned_action`] accepts (steps): each agent searches
/// `5^depth` sequences a step, 78,125 at 7.
pub const MAX_PLANNER_DEPTH: usize = 7;

/// Agent `i`'s planned action in `state`: the first action of the sequence of `depth` actions
/// (fewer when the episode has fewer steps left, `max_steps - t`) that minimises the sum of
/// the agent's distances to its landmark after each of those steps. Ties go to the
/// lower-numbered action (no-op first).
pub fn planned_action(state: &NavigationState, i: usize, depth: usize, config: &NavigationConfig) -> usize {
    let depth = depth.min(config.max_steps.saturating_sub(state.t)).max(1);
    search(state.pos[i], state.vel[i], state.landmarks[i], depth, config).1
}

/// Every agent's action under the `avoiding-planner`: each other agent's positions over the
/// lookahead are predicted by playing [`planned_action`] forward on its own dynamics; agent `i`
/// then searches its own sequences as [`planned_action`] does, adding [`CONTACT_COST`] for each
/// step at which it would be within collision distance of a predicted position. All agents
/// choose from the same state (nobody sees the others' choices of this step).
pub fn avoiding_actions(state: &NavigationState, depth: usize, config: &NavigationConfig) -> Vec<usize> {
    let depth = depth.min(config.max_steps.saturating_sub(state.t)).max(1);
    let predicted: Vec<Vec<[f32; 2]>> = (0..state.pos.len())
        .map(|j| {
            let mut own = NavigationState {
                pos: vec![state.pos[j]],
                vel: vec![state.vel[j]],
                landmarks: vec![state.landmarks[j]],
                t: state.t,
            };
            (0..depth)
                .map(|_| {
                    let a = planned_action(&own, 0, depth, config);
                    integrate(&mut own.vel[0], &mut own.pos[0], action_force(a, config), config);
                    own.t += 1;
                    own.pos[0]
                })
                .collect()
        })
        .collect();
    (0..state.pos.len())
        .map(|i| {
            let others: Vec<&[[f32; 2]]> =
                predicted.iter().enumerate().filter(|(j, _)| *j != i).map(|(_, p)| p.as_slice()).collect();
            let goal = Goal { landmark: state.landmarks[i], others: &others };
            goal.search(state.pos[i], state.vel[i], 0, depth, config).1
        })
        .collect()
}

/// The least summed distance over `depth` steps from position `p` and velocity `v`, and the
/// first action that reaches it.
fn search(p: [f32; 2], v: [f32; 2], landmark: [f32; 2], depth: usize, c: &NavigationConfig) -> (f32, usize) {
    Goal { landmark, others: &[] }.search(p, v, 0, depth, c)
}

/// What one agent's search minimises: the distance to `landmark` after each step, plus
/// [`CONTACT_COST`] per predicted position of another agent (`others[j][k]`: after step k + 1)
/// within collision distance.
struct Goal<'a> {
    landmark: [f32; 2],
    others: &'a [&'a [[f32; 2]]],
}

impl Goal<'_> {
    /// The least cost of steps `k..depth` from position `p` and velocity `v`, and the first
    /// action that reaches it.
    fn search(&self, p: [f32; 2], v: [f32; 2], k: usize, depth: usize, c: &NavigationConfig) -> (f32, usize) {
        if k == depth {
            return (0.0, 0);
        }
        let collide = 2.0 * c.agent_radius;
        let mut best = (f32::INFINITY, 0);
        for a in 0..NAVIGATION_ACTIONS {
            let (mut p2, mut v2) = (p, v);
            integrate(&mut v2, &mut p2, action_force(a, c), c);
            let contacts = self.others.iter().filter(|q| dist(q[k], p2) < collide).count() as f32;
            let cost = dist(p2, self.landmark) + CONTACT_COST * contacts + self.search(p2, v2, k + 1, depth, c).0;
            if cost < best.0 {
                best = (cost, a);
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(pos: [f32; 2], vel: [f32; 2], landmark: [f32; 2], t: usize) -> NavigationState {
        NavigationState { pos: vec![pos], vel: vec![vel], landmarks: vec![landmark], t }
    }

    fn config() -> NavigationConfig {
        NavigationConfig { agents: 1, ..Default::default() }
    }

    /// Actions 1-4 push -x, +x, -y, +y (`action_force`): a landmark straight along an axis
    /// is approached along it, at every depth.
    #[test]
    fn heads_for_a_landmark_along_an_axis() {
        let c = config();
        for depth in 1..=4 {
            assert_eq!(planned_action(&at([0.0, 0.0], [0.0, 0.0], [0.8, 0.0], 0), 0, depth, &c), 2);
            assert_eq!(planned_action(&at([0.0, 0.0], [0.0, 0.0], [-0.8, 0.0], 0), 0, depth, &c), 1);
            assert_eq!(planned_action(&at([0.0, 0.0], [0.0, 0.0], [0.0, -0.8], 0), 0, depth, &c), 3);
            assert_eq!(planned_action(&at([0.0, 0.0], [0.0, 0.0], [0.0, 0.8], 0), 0, depth, &c), 4);
        }
    }

    /// Sitting on its landmark at rest, any push moves the agent away: the no-op.
    #[test]
    fn stays_on_its_landmark() {
        assert_eq!(planned_action(&at([0.3, 0.3], [0.0, 0.0], [0.3, 0.3], 5), 0, 5, &config()), 0);
    }

    /// Moving at 1.0 toward a landmark 0.12 ahead (v' = 0.75 v + 0.5 a, p' = p + 0.1 v'): one
    /// step of +x lands 0.005 past it (p = 0.125, v = 1.25), the best single step, but then
    /// two brakes leave it 0.049 and 0.032 away (0.086 over three steps); coasting twice and
    /// braking gives 0.045 + 0.011 + 0.003 = 0.059. So the greedy depth 1 speeds up and depth 3
    /// does not.
    #[test]
    fn looks_ahead_past_the_greedy_step() {
        let c = config();
        let s = at([0.0, 0.0], [1.0, 0.0], [0.12, 0.0], 0);
        assert_eq!(planned_action(&s, 0, 1, &c), 2, "greedy: the step that lands nearest");
        assert_ne!(planned_action(&s, 0, 3, &c), 2, "three steps ahead: do not speed up past it");
    }

    /// Agent 1 rests on its landmark at the origin, agent 0 starts at rest 0.4 to its left with
    /// its landmark 0.4 to its right: the blind planner drives agent 0 straight through agent 1
    /// (+x), and they touch; under the avoiding planner they do not touch and both still end
    /// near their landmarks. (Two agents dodging head-on from mirrored states would both pick
    /// the same side, the lower-numbered action, and can still meet.) Alone, an agent plays as
    /// the blind planner.
    #[test]
    fn the_avoiding_planner_passes_without_contact() {
        use crate::navigation::{Navigation, NavigationControl};
        use macrpo_env::{MultiAgentEnv, Transition};
        let start = NavigationState {
            pos: vec![[-0.4, 0.0], [0.0, 0.0]],
            vel: vec![[0.0, 0.0], [0.0, 0.0]],
            landmarks: vec![[0.4, 0.0], [0.0, 0.0]],
            t: 0,
        };
        let c = NavigationConfig { agents: 2, max_steps: 15, ..Default::default() };
        assert_eq!((planned_action(&start, 0, 5, &c), planned_action(&start, 1, 5, &c)), (2, 0));
        let play = |control| {
            let mut e = Navigation::new(NavigationConfig { control, ..c.clone() }).unwrap();
            let mut out = Transition::default();
            e.reset(Some(0), &mut out).unwrap();
            e.set_state(start.clone());
            for _ in 0..15 {
                e.step(&[0.0, 0.0], &mut out).unwrap();
            }
            let m: std::collections::HashMap<String, f64> = e.episode_metrics().into_iter().collect();
            (m["contacts"], m["final_distance"])
        };
        let (blind, _) = play(NavigationControl::Planner);
        let (avoiding, left) = play(NavigationControl::AvoidingPlanner);
        assert!(blind >= 2.0, "the blind planner touched {blind} times");
        assert_eq!(avoiding, 0.0, "the avoiding planner touched");
        assert!(left < 0.1, "the avoiding planner ended {left} from the landmarks");
        let alone = at([0.0, 0.0], [1.0, 0.0], [0.12, 0.0], 0);
        for depth in 1..=4 {
            assert_eq!(avoiding_actions(&alone, depth, &config()), vec![planned_action(&alone, 0, depth, &config())]);
        }
    }

    /// The depth is cut to the steps the episode has left: on its last step the planner is the
    /// greedy one.
    #[test]
    fn depth_is_cut_at_the_episode_end() {
        let c = config();
        let last = at([0.0, 0.0], [1.0, 0.0], [0.12, 0.0], c.max_steps - 1);
        assert_eq!(planned_action(&last, 0, 5, &c), planned_action(&last, 0, 1, &c));
    }
}
