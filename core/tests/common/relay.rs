//! `Relay`, a scripted env with two groups and lives that come and go, for the core's tests.
//!
//! Slot 0, `pilot` (group `pilot`): present from the reset; observation of 3 numbers; 4
//! discrete actions, of which action `t % 4` is masked out at step t; reward 1 for action
//! `(t + 1) % 4`. Slots 1 and 2, `cargo_0` and `cargo_1` (group `cargo`): observation of 5
//! numbers; a box action of 2 in [-1, 1]; reward `-|a_0 - x_0|`. `cargo_0` joins after step 2,
//! terminates at step 5, its slot is reused by the life `cargo_0#2` that joins after step 7 and
//! terminates at step 9; `cargo_1` joins after step 4. Everyone present is truncated at step 12.

use macrpo_env::{AgentStep, EnvSpec, MultiAgentEnv, Result, Space, Transition};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

pub struct Relay {
    spec: EnvSpec,
    rng: ChaCha8Rng,
    t: usize,
    present: [bool; 3],
    x: [Vec<f32>; 3],
}

impl Default for Relay {
    fn default() -> Self {
        Relay {
            spec: EnvSpec {
                name: "relay".into(),
                agents: vec!["pilot".into(), "cargo_0".into(), "cargo_1".into()],
                observation_spaces: vec![
                    Space::uniform_box(3, -1.0, 1.0),
                    Space::uniform_box(5, -1.0, 1.0),
                    Space::uniform_box(5, -1.0, 1.0),
                ],
                action_spaces: vec![
                    Space::Discrete { n: 4 },
                    Space::uniform_box(2, -1.0, 1.0),
                    Space::uniform_box(2, -1.0, 1.0),
                ],
                groups: vec!["pilot".into(), "cargo".into(), "cargo".into()],
                idle_steps: false,
            },
            rng: ChaCha8Rng::seed_from_u64(0),
            t: 0,
            present: [false; 3],
            x: [Vec::new(), Vec::new(), Vec::new()],
        }
    }
}

/// Episode length.
pub const RELAY_STEPS: usize = 12;

impl Relay {
    fn observe(&mut self, k: usize) -> Vec<f32> {
        let width = if k == 0 { 3 } else { 5 };
        self.x[k] = (0..width).map(|_| self.rng.random_range(-1.0f32..1.0)).collect();
        self.x[k].clone()
    }

    fn mask(&self) -> Vec<bool> {
        (0..4).map(|a| a != self.t % 4).collect()
    }
}

impl MultiAgentEnv for Relay {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, seed: Option<u64>, out: &mut Transition) -> Result<()> {
        if let Some(s) = seed {
            self.rng = ChaCha8Rng::seed_from_u64(s);
        }
        self.t = 0;
        self.present = [true, false, false];
        *out = Transition::with_agents(3);
        out.agents[0] =
            AgentStep { active: true, obs: self.observe(0), action_mask: self.mask(), ..Default::default() };
        Ok(())
    }

    fn step(&mut self, actions: &[f32], out: &mut Transition) -> Result<()> {
        let stride = self.spec.action_stride();
        let t_before = self.t;
        self.t += 1;
        let t = self.t;
        *out = Transition::with_agents(3);
        for k in 0..3 {
            if !self.present[k] {
                continue;
            }
            let a = &actions[k * stride..];
            let reward = if k == 0 {
                assert_ne!(a[0] as usize, t_before % 4, "a masked action was taken");
                f32::from(a[0] as usize == (t_before + 1) % 4)
            } else {
                -(a[0] - self.x[k][0]).abs()
            };
            let terminated = k == 1 && (t == 5 || t == 9);
            let truncated = !terminated && t == RELAY_STEPS;
            out.agents[k] =
                AgentStep { active: true, obs: self.observe(k), reward, terminated, truncated, ..Default::default() };
            if k == 0 && !truncated {
                out.agents[k].action_mask = self.mask();
            }
            if terminated || truncated {
                self.present[k] = false;
            }
        }
        for (k, at, life) in [(1, 2, None), (2, 4, None), (1, 7, Some("cargo_0#2"))] {
            if t == at {
                self.present[k] = true;
                out.agents[k] = AgentStep {
                    active: true,
                    obs: self.observe(k),
                    joined: true,
                    life: life.map(String::from),
                    ..Default::default()
                };
            }
        }
        Ok(())
    }
}
