"""The highway-env adapter (adapters/highway/python/macrpo_highway.py) against highway-env itself.

The reference in every comparison is highway-env made with `gymnasium.make` as its users make it;
the adapters are made from configs as the trainer sends them (`macrpo_config.resolved`).
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Iterator, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import numpy.typing as npt
import pytest

import macrpo_config
from macrpo_adapter import ACTIVE, EMPTY, TERMINATED, TRUNCATED, Agent, AgentError, ConfigError, Observation, Step
from macrpo_highway import HighwayAdapter

ENV_ID = "intersection-multi-agent-v2"
IDLE, FASTER = 1, 2


def adapter(n: int = 3, action: str = "discrete", remove_on_leave: bool = True,
            config: dict[str, Any] | None = None, env_id: str = ENV_ID) -> HighwayAdapter:
    return HighwayAdapter(macrpo_config.resolved("highway", {
        "env_id": env_id, "vehicles": n, "action": action, "remove_on_leave": remove_on_leave, "config": config or {}}))


def flat(actions: Sequence[Any] | npt.NDArray[Any]) -> npt.NDArray[np.float32]:
    return np.asarray(actions, dtype=np.float32).ravel()


def observation(agent: Agent) -> Observation:
    assert agent.obs is not None, "no observation"
    return agent.obs


@pytest.fixture
def opened() -> Iterator[list[HighwayAdapter]]:
    """Adapters a test makes, closed after it whether it passes or not."""
    made: list[HighwayAdapter] = []
    yield made
    for ad in made:
        ad.close()


@pytest.mark.parametrize("remove", [False, True], ids=["highway-road", "remove-on-leave"])
def test_episodes_equal_highway_env(remove: bool, opened: list[HighwayAdapter]) -> None:
    """With `remove_on_leave = false` a whole episode equals highway-env's own env (made as its
    users make it, stepped past its own end with the same actions: IDLE for a vehicle that
    left): observations, per-agent rewards (info["agents_rewards"]) and leaves
    (info["agents_terminated"], truncation at `duration`). With the default `remove_on_leave`
    it is equal up to and including the step of the first leave. Two, three and four vehicles."""
    compared = leaves = truncations = 0
    for n in (2, 3, 4):
        for seed in range(2):
            ad = adapter(n, remove_on_leave=remove)
            opened.append(ad)
            ref = gym.make(ENV_ID, config={"controlled_vehicles": n})
            assert ad.u.config == ref.unwrapped.config  # type: ignore[attr-defined]
            rng = np.random.default_rng(seed)
            step = ad.reset(seed)
            obs, info = ref.reset(seed=seed)
            for k in range(n):
                assert np.array_equal(observation(step.agents[k]), np.asarray(obs[k], np.float32).ravel()), (seed, k)
            driving = [True] * n
            first_leave = None
            for t in range(1, 40):
                acts = [int(rng.integers(3)) if driving[k] else IDLE for k in range(n)]
                step = ad.step(flat(acts))
                obs, _, _, truncated, info = ref.step(tuple(acts))
                for k in range(n):
                    if not driving[k]:
                        assert step.agents[k] == EMPTY, f"seed {seed} step {t}: vehicle_{k} acts after leaving"
                        continue
                    agent = step.agents[k]
                    if first_leave is None or not remove:
                        assert agent.reward == float(info["agents_rewards"][k]), (seed, t, k)
                        assert np.array_equal(observation(agent), np.asarray(obs[k], np.float32).ravel()), (seed, t, k)
                        done = bool(info["agents_terminated"][k])
                        assert agent.flags == ACTIVE | (TERMINATED if done else TRUNCATED if truncated else 0), \
                            (seed, t, k)
                        assert agent.mask is None and agent.life is None
                        compared += 1
                    if agent.flags & (TERMINATED | TRUNCATED):
                        driving[k] = False
                        leaves += bool(agent.flags & TERMINATED)
                        truncations += bool(agent.flags & TRUNCATED)
                if first_leave is None and not all(driving):
                    first_leave = t
                assert not step.ended
                if step.metrics:
                    assert not any(driving), "metrics before the episode ended"
                    break
            assert not any(driving), f"seed {seed}: the episode did not end"
    assert leaves > 0 and truncations > 0, (leaves, truncations)
    assert compared > 100


def _crash_first(n: int, opened: list[HighwayAdapter]) -> tuple[int, list[Any], tuple[int, int], list[int],
                                                                 HighwayAdapter]:
    """The first seed (of 0..199) whose all-FASTER episode has a vehicle crash while another
    drives on: (seed, steps, (step, vehicle) of the crash, the vehicles driving on, the adapter).
    A step is (Step, which vehicles had crashed, which were on the road, the time)."""
    for seed in range(200):
        ad = adapter(n)
        opened.append(ad)
        ad.reset(seed)
        steps = []
        for _ in range(40):
            vehicles = list(ad.u.controlled_vehicles)
            step = ad.step(flat([FASTER] * n))
            road = list(ad.u.road.vehicles)
            assert not any(v.crashed for v in road), f"seed {seed}: a crashed vehicle is still on the road"
            steps.append((step, [v.crashed for v in vehicles], [any(v is w for w in road) for v in vehicles],
                          float(ad.u.time)))
            if step.metrics:
                break
        crash = next(((t, k) for t, s in enumerate(steps) for k in range(n)
                      if s[0].agents[k].flags & TERMINATED and s[1][k]), None)
        if crash is not None:
            t, k = crash
            others = [j for j in range(n) if j != k and steps[t][0].agents[j].flags == ACTIVE]
            if others and t + 1 < len(steps):
                return seed, steps, crash, others, ad
        ad.close()
    raise AssertionError("no seed of 0..199 has a crash while another vehicle drives on")


def test_a_crash_leaves_the_others_driving(opened: list[HighwayAdapter]) -> None:
    """A scripted episode (every vehicle always FASTER, the first seed where one crashes first):
    the crashed vehicle is terminated at that step with highway-env's collision reward and
    leaves (off the road, no more steps), while the others drive on and are rewarded until
    they arrive or are truncated; the episode metrics count it."""
    n = 3
    seed, steps, (t, k), others, ad = _crash_first(n, opened)
    cfg = ad.u.config
    crashed_agent = steps[t][0].agents[k]
    assert crashed_agent.flags == ACTIVE | TERMINATED
    assert crashed_agent.obs is not None, "a terminated vehicle's last observation is sent"
    assert not steps[t][2][k], "the crashed vehicle is still on the road"
    for s in steps[t + 1:]:
        assert s[0].agents[k] == EMPTY, "the crashed vehicle acts after leaving"
    for j in others:
        assert steps[t + 1][0].agents[j].flags & ACTIVE, f"vehicle_{j} stopped with the crash"
    for u, s in enumerate(steps):
        for j in range(n):
            if s[0].agents[j].flags & TERMINATED and not s[1][j]:
                assert not s[2][j], f"vehicle_{j} arrived at step {u + 1} and is still on the road"
    # highway-env alone ends everyone's episode at the crash.
    ref = gym.make(ENV_ID, config={"controlled_vehicles": n})
    ref.reset(seed=seed)
    for _ in range(t + 1):
        _, _, terminated, _, info = ref.step(tuple([FASTER] * n))
    assert terminated and info["agents_terminated"][k], f"seed {seed}: highway-env did not end at the crash"
    # Its reward there is highway-env's for it: the collision penalty plus the speed term.
    assert crashed_agent.reward == float(info["agents_rewards"][k])
    assert crashed_agent.reward <= cfg["collision_reward"] + cfg["high_speed_reward"]
    metrics = steps[-1][0].metrics
    crashed = sum(1 for j in range(n) if any(s[0].agents[j].flags & TERMINATED and s[1][j] for s in steps))
    arrived = [s[3] for j in range(n) for s in steps if s[0].agents[j].flags & TERMINATED and not s[1][j]]
    assert set(metrics) == {"arrival_rate", "crash_rate", "offroad_rate", "time_to_arrive_s"}
    assert math.isclose(metrics["crash_rate"], crashed / n)
    assert math.isclose(metrics["arrival_rate"], len(arrived) / n)
    assert metrics["offroad_rate"] == 0.0
    if arrived:
        assert math.isclose(metrics["time_to_arrive_s"], float(np.mean(arrived)))
    else:
        assert math.isnan(metrics["time_to_arrive_s"])


def test_a_scene_marks_the_learning_vehicles(opened: list[HighwayAdapter]) -> None:
    """A scene has the lanes, every vehicle on the road as a box, the learning ones labelled by
    agent and the reward terms of each agent's last step."""
    ad = adapter(3)
    opened.append(ad)
    ad.reset(4)
    ad.step(flat([IDLE] * 3))
    s = ad.scene()
    assert s is not None
    ids = [o["id"] for o in s["objects"]]
    lanes = sum(len(ls) for tos in ad.u.road.network.graph.values() for ls in tos.values())
    assert sum(i.startswith("lane/") for i in ids) == lanes
    boxes = [o for o in s["objects"] if "Box" in o["shape"]]
    assert len(boxes) == len(ad.u.road.vehicles)
    assert sorted(o["label"] for o in boxes if o["label"]) == ["vehicle_0", "vehicle_1", "vehicle_2"]
    assert len(s["reward_terms"]) == 3
    assert all(dict(t).keys() >= {"collision_reward", "high_speed_reward", "arrived_reward"} for t in s["reward_terms"])
    assert math.isclose(s["time_s"], 1.0)
    for k, v in enumerate(ad.u.controlled_vehicles):
        box = next(o for o in boxes if o["label"] == f"vehicle_{k}")
        assert np.allclose(box["position"][:2], [v.position[0], -v.position[1]])
        assert math.isclose(box["yaw"], -v.heading)
    before = {o["id"]: o["position"] for o in boxes}
    ad.step(flat([IDLE] * 3))
    after_scene = ad.scene()
    assert after_scene is not None
    after = {o["id"]: o["position"] for o in after_scene["objects"] if "Box" in o["shape"]}
    kept = [i for i in before if i in after]
    assert len(kept) >= len(before) - 2, (sorted(before), sorted(after))
    assert all(before[i] != after[i] for i in kept if i.startswith("agent/"))


def test_the_shipped_settings_reach_highway_env(opened: list[HighwayAdapter]) -> None:
    """The shipped scenario's `[env.highway]` reaches highway-env as written: every setting of
    its `config` table has its value in the env's config, and every other setting is
    highway-env's default."""
    with open(f"{macrpo_config.ROOT}/scenarios/highway-intersection.toml", "rb") as f:
        table = tomllib.load(f)["env"]["highway"]
    ad = HighwayAdapter(macrpo_config.resolved("highway", table))
    opened.append(ad)
    ref = gym.make(table["env_id"], config={"controlled_vehicles": table["vehicles"]}).unwrapped.config  # type: ignore[attr-defined]

    def walk(given: dict[str, Any], got: dict[str, Any], default: dict[str, Any], path: str) -> None:
        for k, v in given.items():
            if isinstance(v, dict):
                walk(v, got[k], default.get(k, {}), f"{path}.{k}")
            else:
                assert got[k] == v, f"{path}.{k}: {got[k]!r}, the scenario says {v!r}"
        for k in set(got) - set(given):
            if k in default:
                assert got[k] == default[k], f"{path}.{k}: {got[k]!r}, highway-env's default {default[k]!r}"

    walk(table["config"], ad.u.config, ref, "config")
    assert ad.u.config["duration"] == 20 and ad.u.config["controlled_vehicles"] == 3
    assert ad.spec()["name"] == "highway intersection-multi-agent-v2"
    assert ad.spec()["groups"] == ["vehicle"] * 3


def test_another_observation_type_starts_from_its_own_defaults(opened: list[HighwayAdapter]) -> None:
    grid = adapter(2, config={"observation": {"observation_config": {"type": "OccupancyGrid"}}})
    opened.append(grid)
    assert grid.u.config["observation"]["observation_config"] == {"type": "OccupancyGrid"}
    step = grid.reset(1)
    width = grid.spec()["observation_spaces"][0]["shape"][0]
    assert step.agents[0].obs is not None and step.agents[0].obs.size == width
    assert width != adapter(2).spec()["observation_spaces"][0]["shape"][0]


def test_the_same_seed_and_actions_give_the_same_episode(opened: list[HighwayAdapter]) -> None:
    """The same seed and actions give the same transitions, in a new env and in the same one."""

    def episode(ad: HighwayAdapter, seed: int) -> str:
        rng = np.random.default_rng(seed)
        out: list[Step] = [ad.reset(seed)]
        while True:
            step = ad.step(flat(rng.integers(0, 3, size=3)))
            out.append(step)
            if step.metrics:
                return repr(out)

    a, b = adapter(3), adapter(3)
    opened += [a, b]
    first = episode(a, 7)
    assert first == episode(b, 7), "a new env gave another episode"
    assert first == episode(a, 7), "the same env gave another episode"
    assert first != episode(a, 8), "seeds 7 and 8 gave the same episode"


def test_continuous_actions_are_clipped_to_their_bounds(opened: list[HighwayAdapter]) -> None:
    """`action = "continuous"`: acceleration and steering in [-1, 1]; out-of-range actions are
    clipped to the bounds (the policy is an unbounded Gaussian)."""
    a, b = adapter(2, action="continuous"), adapter(2, action="continuous")
    opened += [a, b]
    assert a.spec()["action_spaces"] == [{"kind": "box", "shape": [2], "low": [-1.0, -1.0], "high": [1.0, 1.0]}] * 2
    a.reset(3)
    b.reset(3)
    clipped = a._actions(flat([[5.0, -3.0], [0.5, 0.1]]))
    assert np.array_equal(np.stack(clipped), np.array([[1.0, -1.0], [0.5, 0.1]], dtype=np.float32))
    for _ in range(3):
        x = a.step(flat([[5.0, -3.0], [0.5, 0.1]]))
        y = b.step(flat([[1.0, -1.0], [0.5, 0.1]]))
        assert repr(x) == repr(y), "clipped and in-range actions differ"


def test_offroad_ends_only_that_vehicle(opened: list[HighwayAdapter]) -> None:
    """With highway-env's `offroad_terminal`, a vehicle that leaves the road (here: steering
    hard left from the start) is terminated alone; the others drive on and the episode's
    `offroad_rate` counts it."""
    for seed in range(20):
        ad = adapter(2, action="continuous", config={"offroad_terminal": True})
        opened.append(ad)
        ad.reset(seed)
        for _ in range(1, 30):
            step = ad.step(flat([[1.0, 1.0], [0.0, 0.0]]))
            v0 = ad.u.controlled_vehicles[0]
            if step.agents[0].flags & TERMINATED:
                break
        if step.agents[0].flags & TERMINATED and not v0.crashed and not v0.on_road and step.agents[1].flags == ACTIVE:
            while not step.metrics:
                step = ad.step(flat([[0.0, 0.0], [0.0, 0.0]]))
            assert step.metrics["offroad_rate"] == 0.5, f"seed {seed}: {step.metrics}"
            return
        ad.close()
    raise AssertionError("no seed of 0..19 sent vehicle_0 off the road alone")


@pytest.mark.parametrize(("settings", "field", "words"), [
    ({"env_id": "intersection-v9"}, "env_id", "not a highway-env env"),
    ({"env_id": "CartPole-v1"}, "env_id", "not one of highway-env's envs"),
    ({"env_id": "highway-v0"}, "env_id", "does not report per-agent rewards"),
    ({"config": {"duraton": 13}}, "config.duraton", "has no setting `duraton`"),
    ({"config": {"observation": {"observation_config": {"type": "Nope"}}}},
     "config.observation.observation_config.type", "no observation type `Nope`"),
    ({"config": {"observation": {"observation_config": {"vehicle_count": 5}}}},
     "config.observation.observation_config.vehicle_count", "KinematicObservation has no setting `vehicle_count`"),
    ({"config": {"action": {"action_config": {"target_speed": [0, 5]}}}},
     "config.action.action_config.target_speed", "DiscreteMetaAction has no setting"),
    ({"config": {"policy_frequency": 30}}, "config.policy_frequency", "more than simulation_frequency (15 Hz)"),
], ids=["unknown-env", "not-highway-env", "not-multi-agent", "env-setting", "observation-type",
        "observation-setting", "action-setting", "policy-frequency"])
def test_what_only_highway_env_knows_is_a_config_error_naming_its_field(
        settings: dict[str, Any], field: str, words: str) -> None:
    with pytest.raises(ConfigError) as caught:
        adapter(2, **settings).close()
    assert caught.value.field == field and caught.value.agent is None
    assert words in str(caught.value)


@pytest.mark.parametrize(("action", "words"), [([3, 1], "action 3.0 is not in Discrete(3)"),
                                               ([math.nan, 1], "action [nan] is not finite")])
def test_a_bad_action_is_an_error_of_its_vehicle(action: list[float], words: str,
                                                 opened: list[HighwayAdapter]) -> None:
    ad = adapter(2)
    opened.append(ad)
    ad.reset(0)
    with pytest.raises(AgentError) as caught:
        ad.step(flat(action))
    assert caught.value.agent == "vehicle_0" and str(caught.value) == words
