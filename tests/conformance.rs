//! The env conformance suite, run against every adapter: the native navigation and left turn,
//! and, through env workers, PettingZoo's multiwalker (continuous, in three configurations),
//! pursuit (image observations, discrete actions), MPE's simple_spread (discrete actions) and
//! simple_speaker_listener (two groups of different spaces), and the scripted envs of
//! tests/python/macrpo_test_envs.py (agents that join and leave, slots reused by new lives,
//! action masks in the observation dict and in the infos).
//!
//! Each env is checked for: spaces and groups that never change, agents of one group with equal
//! spaces; observations of the right width, finite and inside their spaces; agents that enter a
//! slot only at a reset or marked `joined` (a reused slot is a new life), never while its last
//! life is still in it; action masks of the space's size that allow some action (the random
//! actions are drawn from what they allow); the same seed and actions giving the same episode;
//! and, for Python envs, every observation, mask, reward, `terminated` and `truncated` equal to
//! what the simulator itself reports when run directly in Python
//! (tests/python/pettingzoo_episode.py plays the same seed and actions).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use macrpo_env::{EnvSpec, MultiAgentEnv, Space, Transition, check_reset, check_transition};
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

impl Episode {
    /// Per slot, its lives as (the step it starts at, 0 for the reset; the step it leaves at).
    fn lives(&self) -> Vec<Vec<(usize, Option<usize>)>> {
        let mut lives: Vec<Vec<(usize, Option<usize>)>> =
            self.reset.agents.iter().map(|a| if a.active { vec![(0, None)] } else { Vec::new() }).collect();
        for (t, s) in self.steps.iter().enumerate() {
            for (k, a) in s.agents.iter().enumerate() {
                if a.joined {
                    lives[k].push((t + 1, None));
                }
                if a.active && a.done() {
                    lives[k].last_mut().unwrap().1 = Some(t + 1);
                }
            }
        }
        lives
    }
}

/// A random action of `space`; for a discrete agent one its `mask` allows (empty: any).
fn random_action(space: &Space, mask: &[bool], rng: &mut ChaCha8Rng) -> Vec<f32> {
    match space {
        Space::Box { low, high } => low
            .iter()
            .zip(high)
            .map(|(l, h)| {
                let (l, h) = (l.max(-1.0), h.min(1.0));
                l + (h - l) * rng.random::<f32>()
            })
            .collect(),
        Space::Discrete { n } if mask.is_empty() => vec![rng.random_range(0..*n) as f32],
        Space::Discrete { .. } => {
            let allowed: Vec<usize> = (0..mask.len()).filter(|i| mask[*i]).collect();
            vec![allowed[rng.random_range(0..allowed.len())] as f32]
        }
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

/// The per-agent checks of a reset's or a step's result `out` (`at` says which): observations
/// inside their spaces, finite rewards, masks only on discrete agents, of the space's size and
/// allowing some action for an agent that acts next.
fn check_agents(spec: &EnvSpec, out: &Transition, at: &str) {
    for (k, a) in out.agents.iter().enumerate().filter(|(_, a)| a.active) {
        let who = format!("{}: {at}: agent {}", spec.name, spec.agents[k]);
        assert!(a.reward.is_finite(), "{who}: reward not finite");
        if !a.terminated {
            assert!(inside(&spec.observation_spaces[k], &a.obs), "{who}: obs outside its space");
        }
        if a.action_mask.is_empty() {
            continue;
        }
        match spec.action_spaces[k] {
            Space::Discrete { n } => assert_eq!(a.action_mask.len(), n, "{who}: mask of another size than its space"),
            Space::Box { .. } => panic!("{who}: a mask on a box action space"),
        }
        assert!(a.done() || a.action_mask.iter().any(|m| *m), "{who}: its mask allows no action");
    }
    for (k, a) in out.agents.iter().enumerate().filter(|(_, a)| !a.active) {
        assert!(a.action_mask.is_empty() && !a.joined, "{}: {at}: empty slot {} has a mask or joined", spec.name, k);
    }
}

/// Plays an episode of at most `max_steps` with actions from `action_seed` (a discrete agent's
/// drawn from what its last mask allows), checking the trait's rules at every step.
fn play(env: &mut dyn MultiAgentEnv, seed: u64, action_seed: u64, max_steps: usize) -> Episode {
    let spec: EnvSpec = env.spec().clone();
    let n = spec.num_agents();
    let stride = spec.action_stride();
    assert_eq!(stride, spec.action_spaces.iter().map(Space::width).max().unwrap());
    let mut rng = ChaCha8Rng::seed_from_u64(action_seed);
    let mut reset = Transition::default();
    env.reset(Some(seed), &mut reset).unwrap();
    assert_eq!(env.spec(), &spec, "{}: the spec (spaces, groups) changed at reset", spec.name);
    check_reset(&spec, &reset).unwrap();
    check_agents(&spec, &reset, "reset");
    let mut active: Vec<bool> = reset.agents.iter().map(|a| a.active).collect();
    let mut masks: Vec<Vec<bool>> = reset.agents.iter().map(|a| a.action_mask.clone()).collect();
    let mut ep = Episode { reset, actions: Vec::new(), steps: Vec::new() };
    for t in 1..=max_steps {
        let chosen: Vec<Option<Vec<f32>>> =
            (0..n).map(|k| active[k].then(|| random_action(&spec.action_spaces[k], &masks[k], &mut rng))).collect();
        let mut flat = vec![0.0f32; n * stride];
        for (k, a) in chosen.iter().enumerate() {
            if let Some(a) = a {
                flat[k * stride..k * stride + a.len()].copy_from_slice(a);
            }
        }
        let mut out = Transition::default();
        env.step(&flat, &mut out).unwrap();
        assert!(!out.aborted, "{}: an episode was lost", spec.name);
        assert_eq!(env.spec(), &spec, "{}: the spec changed during the episode", spec.name);
        check_transition(&spec, &active, &out).unwrap();
        check_agents(&spec, &out, &format!("step {t}"));
        for (k, a) in out.agents.iter().enumerate() {
            // Into an empty slot only as a new life; never into a slot whose life is still there.
            assert!(
                !a.active || active[k] || a.joined,
                "{}: agent {} came back without joining",
                spec.name,
                spec.agents[k]
            );
            assert!(!a.joined || !active[k], "{}: agent {} joined an occupied slot", spec.name, spec.agents[k]);
            if a.joined {
                assert!(
                    !a.done() && a.reward == 0.0,
                    "{}: agent {} joined done or rewarded",
                    spec.name,
                    spec.agents[k]
                );
            }
            active[k] = a.active && !a.done();
            masks[k] = if active[k] { a.action_mask.clone() } else { Vec::new() };
        }
        let over = spec.episode_over(&out);
        assert!(
            over || spec.idle_steps || active.iter().any(|a| *a),
            "{}: step {t}: nobody active but the episode goes on",
            spec.name
        );
        ep.actions.push(chosen);
        ep.steps.push(out);
        if over {
            break;
        }
    }
    ep
}

/// The groups' rules: one group per agent (or none declared), agents of one group with equal
/// observation and action spaces.
fn check_groups(spec: &EnvSpec) {
    assert!(spec.groups.is_empty() || spec.groups.len() == spec.num_agents(), "{}: groups", spec.name);
    for k in 0..spec.num_agents() {
        for j in 0..k {
            if spec.group_of(j) == spec.group_of(k) {
                let (a, b) = (&spec.agents[j], &spec.agents[k]);
                assert_eq!(spec.observation_spaces[j], spec.observation_spaces[k], "{a} and {b}: observation spaces");
                assert_eq!(spec.action_spaces[j], spec.action_spaces[k], "{a} and {b}: action spaces");
            }
        }
    }
}

/// The checks every adapter passes; returns a played episode.
fn conformance(make: &dyn Fn() -> Box<dyn MultiAgentEnv>, max_steps: usize) -> Episode {
    let mut env = make();
    let spec = env.spec().clone();
    spec.validate().unwrap();
    check_groups(&spec);
    let first = play(env.as_mut(), 11, 5, max_steps);
    let again = play(env.as_mut(), 11, 5, max_steps);
    assert_eq!(first, again, "{}: the same seed and actions gave another episode on the same env", spec.name);
    let mut other = make();
    assert_eq!(other.spec(), &spec, "{}: two instances have different specs", spec.name);
    let fresh = play(other.as_mut(), 11, 5, max_steps);
    assert_eq!(first, fresh, "{}: the same seed and actions gave another episode on a new env", spec.name);
    let different = play(other.as_mut(), 12, 5, max_steps);
    if spec.idle_steps {
        // Its episodes may all start empty (nobody on the road yet): the seed shows later.
        assert_ne!(first.steps, different.steps, "{}: seeds 11 and 12 give the same episode", spec.name);
    } else {
        assert_ne!(first.reset, different.reset, "{}: seeds 11 and 12 start alike", spec.name);
    }
    first
}

fn python_config(module: &str, kwargs: serde_json::Value) -> PettingZooConfig {
    PettingZooConfig { module: module.into(), kwargs: serde_json::from_value(kwargs).unwrap(), ..Default::default() }
}

/// The JSON that `tests/python/<script>` writes for `request` on its stdin: a simulator played
/// directly in Python, without the worker.
fn python_reference(script: &str, request: &serde_json::Value) -> serde_json::Value {
    let mut child = std::process::Command::new(common::repo().join(".venv/bin/python"))
        .arg(common::repo().join("tests/python").join(script))
        .env("SDL_VIDEODRIVER", "dummy")
        .env("PYGAME_HIDE_SUPPORT_PROMPT", "1")
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("run .venv/bin/python (scripts/setup-python.sh makes it)");
    child.stdin.take().unwrap().write_all(request.to_string().as_bytes()).unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "the Python reference {script} failed");
    serde_json::from_slice(&out.stdout).unwrap()
}

/// Plays the episode's seed and actions directly in Python and checks the adapter reported the
/// same agents, observations, masks, rewards and flags at every step; an agent the simulator
/// reports in a step without having acted is a join (reward 0 by the trait), or, when it comes
/// already done, left out by the adapter (that life never acts).
fn matches_python(config: &PettingZooConfig, ep: &Episode, spec: &EnvSpec) {
    let actions: Vec<Vec<Option<Vec<f32>>>> = ep.actions.clone();
    let request = serde_json::json!({
        "module": config.module, "constructor": config.constructor, "kwargs": config.kwargs,
        "python_path": config.python_path, "seed": 11, "actions": actions,
    });
    let reference = python_reference("pettingzoo_episode.py", &request);
    let agents: Vec<String> = serde_json::from_value(reference["agents"].clone()).unwrap();
    assert_eq!(agents, spec.agents);
    let floats = |v: &serde_json::Value| -> Vec<f32> { serde_json::from_value::<Vec<f32>>(v.clone()).unwrap() };
    let mask = |v: &serde_json::Value| -> Vec<bool> {
        if v.is_null() {
            Vec::new()
        } else {
            serde_json::from_value::<Vec<u8>>(v.clone()).unwrap().iter().map(|m| *m == 1).collect()
        }
    };
    for (k, a) in ep.reset.agents.iter().enumerate() {
        let r = &reference["reset"][&spec.agents[k]];
        assert_eq!(a.active, !r.is_null(), "reset: agent {}", spec.agents[k]);
        if a.active {
            assert_eq!(a.obs, floats(&r["obs"]), "reset obs of {}", spec.agents[k]);
            assert_eq!(a.action_mask, mask(&r["mask"]), "reset mask of {}", spec.agents[k]);
        }
    }
    let mut acting: Vec<bool> = ep.reset.agents.iter().map(|a| a.active).collect();
    let steps = reference["steps"].as_array().unwrap();
    assert_eq!(steps.len(), ep.steps.len(), "episode lengths differ");
    for (t, (ours, theirs)) in ep.steps.iter().zip(steps).enumerate() {
        for (k, a) in ours.agents.iter().enumerate() {
            let r = &theirs[&spec.agents[k]];
            let at = format!("step {}, agent {}", t + 1, spec.agents[k]);
            let reported = !r.is_null();
            let done = reported && (r["terminated"].as_bool().unwrap() || r["truncated"].as_bool().unwrap());
            let joins = reported && !acting[k];
            let left_out = joins && done;
            assert_eq!(a.active, reported && !left_out, "{at}: is the agent in the step");
            assert_eq!(a.joined, joins && !done, "{at}: joined");
            acting[k] = a.active && !a.done();
            if !a.active {
                continue;
            }
            assert_eq!(a.terminated, r["terminated"].as_bool().unwrap(), "{at}: terminated");
            assert_eq!(a.truncated, r["truncated"].as_bool().unwrap(), "{at}: truncated");
            let reward = if a.joined { 0.0 } else { r["reward"].as_f64().unwrap() as f32 };
            assert_eq!(a.reward, reward, "{at}: reward");
            if !r["obs"].is_null() {
                assert_eq!(a.obs, floats(&r["obs"]), "{at}: obs");
            }
            let expected = if a.done() { Vec::new() } else { mask(&r["mask"]) };
            assert_eq!(a.action_mask, expected, "{at}: mask (sent for the agents that act next)");
        }
    }
}

/// The suite on a Python env, then the comparison with the simulator run directly.
fn python_env(config: PettingZooConfig, max_steps: usize) -> (Episode, EnvSpec) {
    let pool = WorkerPool::pettingzoo(&config, 1).unwrap();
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

#[test]
fn mpe_simple_speaker_listener_has_two_groups_of_different_spaces() {
    let kwargs = serde_json::json!({"max_cycles": 25, "continuous_actions": false});
    let (ep, spec) = python_env(python_config("mpe2.simple_speaker_listener_v4", kwargs), 100);
    assert_eq!(spec.agents, ["speaker_0", "listener_0"]);
    assert_eq!(spec.groups, ["speaker", "listener"]);
    let widths: Vec<usize> = spec.observation_spaces.iter().map(Space::width).collect();
    assert_eq!(widths, [3, 11]);
    assert_eq!(spec.action_spaces, [Space::Discrete { n: 3 }, Space::Discrete { n: 5 }]);
    assert_eq!(spec.action_stride(), 1);
    assert!(spec.shared_observation_width().is_err(), "the groups' observation widths differ");
    assert_eq!(ep.steps.len(), 25);
    assert!(last_flags(&ep).iter().all(|f| *f == (false, true)));
}

/// A scripted env of tests/python/macrpo_test_envs.py.
fn scripted(constructor: &str, kwargs: serde_json::Value) -> PettingZooConfig {
    PettingZooConfig {
        constructor: constructor.into(),
        python_path: vec![common::repo().join("tests/python")],
        ..python_config("macrpo_test_envs", kwargs)
    }
}

#[test]
fn scripted_joins_leaves_and_reused_slots_conform() {
    // The masks are random: a masked action would raise in the env, so this also checks that
    // the suite's actions respect them.
    let (ep, spec) = python_env(scripted("joining_env", serde_json::json!({})), 100);
    assert_eq!(spec.agents, ["car_0", "car_1", "car_2", "car_3"]);
    assert_eq!(spec.groups, ["car"; 4]);
    assert_eq!(spec.observation_spaces[0], Space::uniform_box(3, -1.0, 1.0), "the dict's `observation` entry");
    assert_eq!(spec.action_spaces[0], Space::Discrete { n: 4 });
    assert_eq!(ep.steps.len(), 8);
    // car_2 joins at 2 and car_3 at 4; car_1 leaves at 3 and a new life of it joins its slot at 5;
    // car_3's life joins at 4 and leaves at 6; the car_3 that reappears already truncated at 8 is
    // left out (it never acts).
    assert_eq!(
        ep.lives(),
        [vec![(0, Some(8))], vec![(0, Some(3)), (5, Some(8))], vec![(2, Some(8))], vec![(4, Some(6))]]
    );
    assert!(!ep.steps[7].agents[3].active);
    // Every agent that acts next carries its mask, including at its join; done agents none.
    let results = std::iter::once(&ep.reset).chain(&ep.steps);
    for (t, s) in results.enumerate() {
        for (k, a) in s.agents.iter().enumerate() {
            assert_eq!(a.active && !a.done(), a.action_mask.len() == 4, "step {t}: mask of {}", spec.agents[k]);
        }
    }
}

#[test]
fn scripted_masks_in_infos_and_a_box_action_wider_than_the_discrete_ones_conform() {
    // The drone's reward is computed from its two action numbers as delivered: a pilot's action
    // and the drone's at stride 2 (matches_python compares the rewards).
    let (ep, spec) = python_env(scripted("info_masks_env", serde_json::json!({})), 100);
    assert_eq!(spec.agents, ["pilot_0", "pilot_1", "drone_0"]);
    assert_eq!(spec.groups, ["pilot", "pilot", "drone"]);
    assert_eq!(spec.action_stride(), 2);
    assert_eq!(ep.steps.len(), 6);
    assert_eq!(ep.lives(), [vec![(0, Some(6))], vec![(0, Some(3))], vec![(0, Some(6))]]);
    // pilot_1's all-zero mask at its termination is not sent; pilots that go on have theirs.
    assert!(ep.steps[2].agents[1].terminated && ep.steps[2].agents[1].action_mask.is_empty());
    for s in std::iter::once(&ep.reset).chain(&ep.steps[..5]) {
        assert_eq!(s.agents[0].action_mask.len(), 3);
        assert!(s.agents[2].action_mask.is_empty());
    }
    let rewards: Vec<f32> = ep.steps.iter().map(|s| s.agents[2].reward).collect();
    let expected: Vec<f32> = ep
        .actions
        .iter()
        .map(|a| {
            let d = a[2].as_ref().unwrap();
            let (x, y) = (f64::from(d[0]), f64::from(d[1]));
            (-(x - 0.5).powi(2) - (y + 0.5).powi(2)) as f32
        })
        .collect();
    assert_eq!(rewards, expected);
}

/// Resets a scripted env, then steps it once with `actions`; the error of that step.
fn step_error(config: PettingZooConfig, actions: &[f32]) -> macrpo_env::EnvError {
    let pool = WorkerPool::pettingzoo(&config, 1).unwrap();
    let mut env = pool.make(0).unwrap();
    let mut out = Transition::default();
    env.reset(Some(11), &mut out).unwrap();
    env.step(actions, &mut out).unwrap_err()
}

#[test]
fn bad_masks_and_masked_actions_are_errors_naming_the_agent() {
    // An action both reset masks allow (car_1 keeps its mask; car_0's next one is broken).
    let pool = WorkerPool::pettingzoo(&scripted("joining_env", serde_json::json!({})), 1).unwrap();
    let mut env = pool.make(0).unwrap();
    let mut start = Transition::default();
    env.reset(Some(11), &mut start).unwrap();
    let allowed = |k: usize| start.agents[k].action_mask.iter().position(|m| *m).unwrap() as f32;
    let ok = [allowed(0), allowed(1), 0.0, 0.0];
    for (bad, says) in [
        ("short", "action mask of 3 flags, its action space Discrete(4) has 4 actions"),
        ("values", "action mask [2, 0, 1, 0] has values other than 0 and 1"),
        ("none", "action mask allows no action"),
    ] {
        let err = step_error(scripted("joining_env", serde_json::json!({"bad_mask": bad})), &ok);
        match &err {
            macrpo_env::EnvError::Simulator { agent, message, .. } => {
                assert_eq!(agent.as_deref(), Some("car_0"), "{err}");
                assert!(message.contains(says), "{bad}: {err}");
            }
            other => panic!("{bad}: {other}"),
        }
    }
    let masked = start.agents[0].action_mask.iter().position(|m| !*m).expect("seed 11 masks some action of car_0");
    let err = step_error(scripted("joining_env", serde_json::json!({})), &[masked as f32, allowed(1), 0.0, 0.0]);
    match &err {
        macrpo_env::EnvError::Simulator { agent, message, .. } => {
            assert_eq!(agent.as_deref(), Some("car_0"), "{err}");
            assert!(message.contains(&format!("action {masked} is masked out")), "{err}");
        }
        other => panic!("{other}"),
    }
    // The stride is the widest action: 4 agents of width 1 take 4 numbers, not 8.
    let err = env.step(&[0.0; 8], &mut start).unwrap_err().to_string();
    assert!(err.contains("8 action numbers, 4 expected (4 agents, stride 1)"), "{err}");
}

#[test]
fn agents_of_one_prefix_with_different_spaces_are_an_error_naming_both_unless_regrouped() {
    use macrpo_core::groups::{GroupPlan, Grouping, GroupsConfig};
    let pool = WorkerPool::pettingzoo(&scripted("joining_env", serde_json::json!({"odd_spaces": true})), 1).unwrap();
    let env = pool.make(0).unwrap();
    let spec = env.spec();
    assert_eq!(spec.groups[0], "car");
    let err = GroupPlan::resolve(spec, &macrpo_core::AlgorithmConfig::default()).unwrap_err().to_string();
    assert!(err.contains("agents `car_0` and `car_1` of group `car` have different spaces"), "{err}");
    // One actor per agent is a grouping under which they may differ.
    let per_agent = macrpo_core::AlgorithmConfig {
        groups: GroupsConfig { by: Grouping::PerAgent, ..Default::default() },
        ..Default::default()
    };
    GroupPlan::resolve(spec, &per_agent).unwrap();
}

/// The SUMO grid of `scenarios/sumo-grid2x2.toml`, shortened: 4 signals, masks every step,
/// truncated together at the horizon. Each env gets its own worker (libsumo: one simulation
/// per process).
#[test]
fn sumo_signals_conform() {
    let s = common::scenario_with(
        "sumo-grid2x2.toml",
        &["env.sumo.simulation.warmup=30", "env.sumo.simulation.horizon=100", "env.sumo.signals.min_green=10"],
    );
    let config = s.env.config::<macrpo_sumo::SumoKind>().unwrap().clone();
    let hosted = macrpo_sumo::SumoKind::hosted(&config).unwrap();
    let make = || Box::new(WorkerPool::new(hosted.clone(), 1).unwrap().make(0).unwrap()) as Box<dyn MultiAgentEnv>;
    let ep = conformance(&make, 1000);
    assert_eq!(ep.steps.len(), 20, "100 s of 5 s decisions");
    assert!(last_flags(&ep).iter().all(|f| *f == (false, true)), "every signal truncated at the horizon");
    for (t, step) in ep.steps[..19].iter().enumerate() {
        for a in &step.agents {
            assert!(a.active && !a.done(), "step {t}: a signal left early");
            assert_eq!(a.action_mask.len(), 2, "step {t}: two green phases, masked every decision");
        }
    }
}

/// SUMO vehicles (`scenarios/sumo-unsignalised.toml`, shortened): slots that fill as picked
/// vehicles depart (joined, named by the vehicle id), empty again when they arrive or collide,
/// reused; steps with nobody on the road belong to the episode, which the env ends itself at
/// the horizon (`ended`), truncating whoever is still driving.
#[test]
fn sumo_vehicles_conform() {
    let s = common::scenario_with(
        "sumo-unsignalised.toml",
        &[
            "env.sumo.simulation.warmup=0",
            "env.sumo.simulation.horizon=150",
            "env.sumo.vehicles.max_agents=3",
            // Under the shipped shield, random actions keep the three slots busy for all 150 s
            // (the shield holds them at the line), so no step would have nobody on the road;
            // the trait's idle steps are what this test checks, and the shield has its own
            // test (tests/python/test_sumo_vehicles.py, `test_the_shield_stops_an_unsafe_entry`).
            "env.sumo.vehicles.reward={time_loss = 1.0, arrival = 1.0, collision = 100.0}",
            "env.sumo.vehicles.safety=\"junction\"",
            "run.envs=1",
            "run.eval_episodes=0",
        ],
    );
    // The scenario's factory resolves its network files against the scenario's directory; a
    // factory of its own for each env, as each needs its own worker (one simulation each).
    let make = || s.env_factory().unwrap()(0).unwrap();
    let ep = conformance(&make, 1000);
    assert!(make().spec().idle_steps, "vehicles come and go: idle steps");
    assert_eq!(ep.steps.len(), 150, "150 s of 1 s actions");
    assert!(ep.reset.agents.iter().all(|a| !a.active), "no vehicle learns before it departs");
    let (mut joins, mut leaves, mut idle) = (0, 0, 0);
    let mut names = std::collections::BTreeSet::new();
    for (t, step) in ep.steps.iter().enumerate() {
        assert_eq!(step.ended, t == 149, "step {t}: ended");
        if step.agents.iter().all(|a| !a.active) {
            idle += 1;
        }
        for a in &step.agents {
            if a.joined {
                joins += 1;
                let life = a.life.clone().expect("a joining vehicle is named");
                assert!(names.insert(life.clone()), "step {t}: {life} joined twice");
            }
            leaves += usize::from(a.done());
        }
    }
    assert!(joins > 3 && leaves > 3, "{joins} joins and {leaves} leaves: slots were reused");
    assert!(idle > 0, "the episode starts with nobody on the road");
    for a in ep.steps.last().unwrap().agents.iter().filter(|a| a.active) {
        assert!(a.truncated || a.terminated, "still driving after the episode ended");
    }
}

/// highway-env's intersection (`scenarios/highway-intersection.toml`): three vehicles that
/// leave one by one, terminated when they crash or arrive, the rest truncated together at the
/// 20 s limit; nobody joins.
#[test]
fn highway_intersection_conforms() {
    let s = common::scenario_with("highway-intersection.toml", &[]);
    let config = s.env.config::<macrpo_highway::HighwayKind>().unwrap().clone();
    let hosted = macrpo_highway::HighwayKind::hosted(&config).unwrap();
    let make = || Box::new(WorkerPool::new(hosted.clone(), 1).unwrap().make(0).unwrap()) as Box<dyn MultiAgentEnv>;
    let ep = conformance(&make, 100);
    assert!(ep.steps.len() <= 20, "{} decisions in a 20 s episode", ep.steps.len());
    let mut left = [0usize; 3];
    for (t, step) in ep.steps.iter().enumerate() {
        for (k, a) in step.agents.iter().enumerate() {
            assert!(!a.joined, "step {t}: vehicle_{k} joined");
            if a.done() {
                left[k] += 1;
                assert!(a.truncated != a.terminated, "step {t}: vehicle_{k} both terminated and truncated");
                assert!(a.terminated || t + 1 == ep.steps.len(), "step {t}: vehicle_{k} truncated before the end");
            }
        }
    }
    assert_eq!(left, [1, 1, 1], "every vehicle leaves exactly once");
    highway_matches_python(&config, &ep);
}

/// Plays the episode's seed and actions in highway-env directly (tests/python/highway_episode.py)
/// and checks that the kind reported the same observations, rewards (`info["agents_rewards"]`)
/// and leaves (`info["agents_terminated"]`, the time limit) up to and including the step of the
/// first leave; after it, `remove_on_leave` takes the vehicle off the road, which highway-env
/// alone does not.
fn highway_matches_python(config: &macrpo_highway::HighwayConfig, ep: &Episode) {
    let request = serde_json::json!({"adapter_config": config, "seed": 11, "actions": ep.actions});
    let reference = python_reference("highway_episode.py", &request);
    let floats = |v: &serde_json::Value| serde_json::from_value::<Vec<f32>>(v.clone()).unwrap();
    for (k, a) in ep.reset.agents.iter().enumerate() {
        assert_eq!(a.obs, floats(&reference["reset"][k]), "reset: vehicle_{k}");
    }
    let mut compared = 0;
    for (t, (ours, theirs)) in ep.steps.iter().zip(reference["steps"].as_array().unwrap()).enumerate() {
        for (k, a) in ours.agents.iter().enumerate().filter(|(_, a)| a.active) {
            let r = &theirs[k];
            let at = format!("step {}, vehicle_{k}", t + 1);
            assert_eq!(a.obs, floats(&r["obs"]), "{at}: obs");
            assert_eq!(a.reward, r["reward"].as_f64().unwrap() as f32, "{at}: reward");
            let terminated = r["terminated"].as_bool().unwrap();
            assert_eq!(a.terminated, terminated, "{at}: terminated");
            assert_eq!(a.truncated, !terminated && r["truncated"].as_bool().unwrap(), "{at}: truncated");
            compared += 1;
        }
        if ours.agents.iter().any(|a| a.done()) {
            break;
        }
    }
    assert!(compared >= 3, "only {compared} agent-steps compared");
}
