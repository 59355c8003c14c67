//! The navigation env's own controller, `macrpo eval --baseline planner`: a planner that knows
//! the dynamics. Each agent searches every sequence of its own discrete actions over the next
//! few steps, integrated with the env's own force, damping and step ([`action_force`],
//! [`integrate`]), and takes the first action of the sequence whose summed distance to its
//! landmark is least. It is blind to the other agents: no contact forces, no collision
//! penalty. What it scores says what the distance term alone allows on a set of episodes, so a
//! trained policy can be compared with it on the same episodes (README, "Results").

use super::{NAVIGATION_ACTIONS, NavigationConfig, NavigationState, action_force, dist, integrate};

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

/// The least summed distance over `depth` steps from position `p` and velocity `v`, and the
/// first action that reaches it.
fn search(p: [f32; 2], v: [f32; 2], landmark: [f32; 2], depth: usize, c: &NavigationConfig) -> (f32, usize) {
    if depth == 0 {
        return (0.0, 0);
    }
    let mut best = (f32::INFINITY, 0);
    for a in 0..NAVIGATION_ACTIONS {
        let (mut p2, mut v2) = (p, v);
        integrate(&mut v2, &mut p2, action_force(a, c), c);
        let cost = dist(p2, landmark) + search(p2, v2, landmark, depth - 1, c).0;
        if cost < best.0 {
            best = (cost, a);
        }
    }
    best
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

    /// The depth is cut to the steps the episode has left: on its last step the planner is the
    /// greedy one.
    #[test]
    fn depth_is_cut_at_the_episode_end() {
        let c = config();
        let last = at([0.0, 0.0], [1.0, 0.0], [0.12, 0.0], c.max_steps - 1);
        assert_eq!(planned_action(&last, 0, 5, &c), planned_action(&last, 0, 1, &c));
    }
}
