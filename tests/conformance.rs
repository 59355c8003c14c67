//! The env conformance suite, run against every adapter: the native navigation and left turn,
//! and, through env workers, PettingZoo's multiwalker (continuous, in three configurations),
//! pursuit (image observations, discrete actions) and MPE's simple_spread (discrete actions).
//!
//! Each env is checked for: spaces that never change; observations of the right width, finite
//! and inside their spaces; agents that never come back after leaving; the same seed and actions
//! giving the same episode; and, for Python envs, every observation, reward, `terminated` and
//! `truncated` equal to what the simulator itself reports when run directly in Python
//! (tests/python/pettingzoo_episode.py plays the same seed and actions).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use macrpo_env::{EnvSpec, MultiAgentEnv, Space, Transition, check_transition};
use macrpo_python::{PettingZooConfig, WorkerPool};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::io::Write;

/// One played episode: the reset, then per step the actions and the result.
#[derive(Debug, Clone, PartialEq)]
struct Episode {
    reset: Transition,
    actions: Vec<Vec<Option<Vec<f32>>>>,
    steps: Vec<Transition>,
}

fn random_action(space: &Space, rng: &mut ChaCha8Rng) -> Vec<f32> {
    match space {
        Space::Box { low, high } => low
            .iter()
            .zip(high)
            .map(|(l, h)| {
                let (l, h) = (l.max(-1.0), h.min(1.0));
                l + (h - l) * rng.random::<f32>()
            })
            .collect(),
        Space::Discrete { n } => vec![rng.random_range(0..*n) as f32],
    }
}

fn inside(space: &Space, obs: &[f32]) -> bool {
    match space {
        Space::Box { low, high } => {
            obs.len() == low.len() && obs.iter().zip(low.iter().zip(high)).all(|(v, (l, h))| v >= l && v <= h)
        }
        Space::Discrete { .. } => space.contains(obs),
    }
}

/// Plays an episode of at most `max_steps` with actions from `action_seed`, checking the
/// trait's rules at every step.
fn play(env: &mut dyn MultiAgentEnv, seed: u64, action_seed: u64, max_steps: usize) -> Episode {
    let spec: EnvSpec = env.spec().clone();
    let n = spec.num_agents();
    let width = spec.action_spaces.iter().map(Space::width).max().unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(action_seed);
    let mut reset = Transition::default();
    env.reset(Some(seed), &mut reset).unwrap();
    assert_eq!(env.spec(), &spec, "{}: the spec changed at reset", spec.name);
    check_transition(&spec, &vec![true; n], &reset).unwrap();
    let mut active: Vec<bool> = reset.agents.iter().map(|a| a.active).collect();
    assert!(active.iter().any(|a| *a), "{}: nobody starts", spec.name);
    let mut left = vec![false; n];
    for (k, a) in reset.agents.iter().enumerate() {
        if a.active {
            assert!(
                inside(&spec.observation_spaces[k], &a.obs),
                "{}: reset obs of {} outside its space",
                spec.name,
                spec.agents[k]
            );
        }
    }
    let mut ep = Episode { reset, actions: Vec::new(), steps: Vec::new() };
    for _ in 0..max_steps {
        let chosen: Vec<Option<Vec<f32>>> =
            (0..n).map(|k| active[k].then(|| random_action(&spec.action_spaces[k], &mut rng))).collect();
        let mut flat = vec![0.0f32; n * width];
        for (k, a) in chosen.iter().enumerate() {
            if let Some(a) = a {
                flat[k * width..k * width + a.len()].copy_from_slice(a);
            }
        }
        let mut out = Transition::default();
        env.step(&flat, &mut out).unwrap();
        assert!(!out.aborted, "{}: an episode was lost", spec.name);
        assert_eq!(env.spec(), &spec, "{}: the spec changed during the episode", spec.name);
        check_transition(&spec, &active, &out).unwrap();
        for (k, a) in out.agents.iter().enumerate() {
            if left[k] {
                assert!(!a.active, "{}: agent {} came back", spec.name, spec.agents[k]);
            }
            if a.active {
                assert!(a.reward.is_finite(), "{}: reward of {} not finite", spec.name, spec.agents[k]);
                if !a.terminated {
                    assert!(
                        inside(&spec.observation_spaces[k], &a.obs),
                        "{}: obs of {} outside its space",
                        spec.name,
                        spec.agents[k]
                    );
                }
                if a.done() {
                    left[k] = true;
                }
            }
            active[k] = a.active && !a.done();
        }
        ep.actions.push(chosen);
        ep.steps.push(out);
        if !active.iter().any(|a| *a) {
            break;
        }
    }
    ep
}

/// The checks every adapter passes; returns a played episode.
fn conformance(make: &dyn Fn() -> Box<dyn MultiAgentEnv>, max_steps: usize) -> Episode {
    let mut env = make();
    let spec = env.spec().clone();
    assert_eq!(spec.observation_spaces.len(), spec.num_agents());
    assert_eq!(spec.action_spaces.len(), spec.num_agents());
    let first = play(env.as_mut(), 11, 5, max_steps);
    let again = play(env.as_mut(), 11, 5, max_steps);
    assert_eq!(first, again, "{}: the same seed and actions gave another episode on the same env", spec.name);
    let mut other = make();
    assert_eq!(other.spec(), &spec, "{}: two instances have different specs", spec.name);
    let fresh = play(other.as_mut(), 11, 5, max_steps);
    assert_eq!(first, fresh, "{}: the same seed and actions gave another episode on a new env", spec.name);
    let different = play(other.as_mut(), 12, 5, max_steps);
    assert_ne!(first.reset, different.reset, "{}: seeds 11 and 12 start alike", spec.name);
    first
}

fn python_config(module: &str, kwargs: serde_json::Value) -> PettingZooConfig {
    PettingZooConfig { module: module.into(), kwargs: serde_json::from_value(kwargs).unwrap(), ..Default::default() }
}

/// Plays the episode's seed and actions directly in Python and checks the adapter reported the
/// same agents, observations, rewards and flags at every step.
fn matches_python(config: &PettingZooConfig, ep: &Episode, spec: &EnvSpec) {
    let actions: Vec<Vec<Option<Vec<f32>>>> = ep.actions.clone();
    let request = serde_json::json!({
        "module": config.module, "constructor": config.constructor, "kwargs": config.kwargs,
        "seed": 11, "actions": actions,
    });
    let python = common::repo().join(".venv/bin/python");
    let mut child = std::process::Command::new(&python)
        .arg(common::repo().join("tests/python/pettingzoo_episode.py"))
        .env("SDL_VIDEODRIVER", "dummy")
        .env("PYGAME_HIDE_SUPPORT_PROMPT", "1")
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("run .venv/bin/python (scripts/setup-python.sh makes it)");
    child.stdin.take().unwrap().write_all(request.to_string().as_bytes()).unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "the Python reference failed");
    let reference: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let agents: Vec<String> = serde_json::from_value(reference["agents"].clone()).unwrap();
    assert_eq!(agents, spec.agents);
    let floats = |v: &serde_json::Value| -> Vec<f32> { serde_json::from_value::<Vec<f32>>(v.clone()).unwrap() };
    for (k, a) in ep.reset.agents.iter().enumerate() {
        let r = &reference["reset"][&spec.agents[k]];
        assert_eq!(a.active, !r.is_null(), "reset: agent {}", spec.agents[k]);
        if a.active {
            assert_eq!(a.obs, floats(r), "reset obs of {}", spec.agents[k]);
        }
    }
    let steps = reference["steps"].as_array().unwrap();
    assert_eq!(steps.len(), ep.steps.len(), "episode lengths differ");
    for (t, (ours, theirs)) in ep.steps.iter().zip(steps).enumerate() {
        for (k, a) in ours.agents.iter().enumerate() {
            let r = &theirs[&spec.agents[k]];
            assert_eq!(a.active, !r.is_null(), "step {t}: is agent {} in the step", spec.agents[k]);
            if !a.active {
                continue;
            }
            let at = format!("step {t}, agent {}", spec.agents[k]);
            assert_eq!(a.terminated, r["terminated"].as_bool().unwrap(), "{at}: terminated");
            assert_eq!(a.truncated, r["truncated"].as_bool().unwrap(), "{at}: truncated");
            assert_eq!(a.reward, r["reward"].as_f64().unwrap() as f32, "{at}: reward");
            if !r["obs"].is_null() {
                assert_eq!(a.obs, floats(&r["obs"]), "{at}: obs");
            }
        }
    }
}

/// The suite on a Python env, then the comparison with the simulator run directly.
fn python_env(config: PettingZooConfig, max_steps: usize) -> (Episode, EnvSpec) {
    let pool = WorkerPool::new(config.clone(), 1).unwrap();
    let make = || Box::new(pool.make(0).unwrap()) as Box<dyn MultiAgentEnv>;
    let ep = conformance(&make, max_steps);
    let spec = make().spec().clone();
    matches_python(&config, &ep, &spec);
    (ep, spec)
}

fn last_flags(ep: &Episode) -> Vec<(bool, bool)> {
    ep.steps.last().unwrap().agents.iter().map(|a| (a.terminated, a.truncated)).collect()
}

#[test]
fn navigation_conforms() {
    let make = || Box::new(macrpo_native::Navigation::new(Default::default()).unwrap()) as Box<dyn MultiAgentEnv>;
    let ep = conformance(&make, 1000);
    // Navigation ends only by its time limit: every agent truncated at max_steps, none terminated.
    assert_eq!(ep.steps.len(), 25);
    assert!(last_flags(&ep).iter().all(|f| *f == (false, true)));
    assert!(ep.steps[..24].iter().all(|s| s.agents.iter().all(|a| !a.done())));
}

#[test]
fn left_turn_conforms() {
    let make = || Box::new(macrpo_native::LeftTurn::new(Default::default()).unwrap()) as Box<dyn MultiAgentEnv>;
    for seed in 0..3u64 {
        let mut env = make();
        let ep = play(env.as_mut(), seed, seed, 4000);
        // The 60 s limit (600 actions) truncates; anything earlier is a termination of that car.
        for s in &ep.steps[..ep.steps.len().saturating_sub(1)] {
            assert!(s.agents.iter().all(|a| !a.truncated));
        }
        assert!(ep.steps.len() <= 600);
    }
    conformance(&make, 4000);
}

#[test]
fn multiwalker_conforms_and_a_fall_terminates_every_walker() {
    let kwargs = serde_json::json!({"n_walkers": 3, "shared_reward": false, "fall_reward": -100.0,
        "terminate_reward": -100.0, "terminate_on_fall": true, "max_cycles": 500});
    let (ep, spec) = python_env(python_config("pettingzoo.sisl.multiwalker_v10", kwargs), 500);
    assert_eq!(spec.agents, ["walker_0", "walker_1", "walker_2"]);
    assert_eq!(spec.shared_observation_width().unwrap(), 31);
    assert_eq!(spec.action_spaces[0], Space::uniform_box(4, -1.0, 1.0));
    // Random actions make a walker fall long before 500 frames: every walker is terminated,
    // none truncated, and the fallen walker got fall_reward + terminate_reward.
    assert!(ep.steps.len() < 500);
    assert!(last_flags(&ep).iter().all(|f| *f == (true, false)), "{:?}", last_flags(&ep));
    assert!(ep.steps.last().unwrap().agents.iter().any(|a| a.reward < -150.0));
}

#[test]
fn multiwalker_max_cycles_truncate_every_walker() {
    let kwargs = serde_json::json!({"n_walkers": 3, "max_cycles": 6});
    let (ep, _) = python_env(python_config("pettingzoo.sisl.multiwalker_v10", kwargs), 100);
    assert_eq!(ep.steps.len(), 6);
    assert!(last_flags(&ep).iter().all(|f| *f == (false, true)), "{:?}", last_flags(&ep));
}

#[test]
fn multiwalker_removes_fallen_walkers_while_the_others_go_on() {
    let kwargs = serde_json::json!({"n_walkers": 3, "terminate_on_fall": false, "remove_on_fall": true,
        "max_cycles": 300});
    let (ep, _) = python_env(python_config("pettingzoo.sisl.multiwalker_v10", kwargs), 300);
    // Some walker leaves (terminated) at a step where another one goes on.
    let early_leave = ep
        .steps
        .iter()
        .any(|s| s.agents.iter().any(|a| a.active && a.terminated) && s.agents.iter().any(|a| a.active && !a.done()));
    assert!(early_leave, "no walker left before the others in this episode");
}

#[test]
fn pursuit_with_image_observations_and_discrete_actions_conforms() {
    let kwargs = serde_json::json!({"n_pursuers": 4, "n_evaders": 10, "max_cycles": 40});
    let (ep, spec) = python_env(python_config("pettingzoo.sisl.pursuit_v6", kwargs), 100);
    assert_eq!(spec.action_spaces[0], Space::Discrete { n: 5 });
    assert_eq!(spec.shared_observation_width().unwrap(), 7 * 7 * 3, "a 7x7x3 image, flattened");
    assert_eq!(ep.steps.len(), 40);
    assert!(last_flags(&ep).iter().all(|f| *f == (false, true)));
}

#[test]
fn mpe_simple_spread_with_discrete_actions_conforms() {
    let kwargs = serde_json::json!({"N": 3, "max_cycles": 25, "continuous_actions": false});
    let (ep, spec) = python_env(python_config("mpe2.simple_spread_v4", kwargs), 100);
    assert_eq!(spec.action_spaces[0], Space::Discrete { n: 5 });
    assert_eq!(ep.steps.len(), 25);
    assert!(last_flags(&ep).iter().all(|f| *f == (false, true)));
}
