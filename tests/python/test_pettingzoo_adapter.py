"""The PettingZoo adapter (adapters/python/python/macrpo_pettingzoo.py) on the scripted envs of
macrpo_test_envs.py and on one of PettingZoo's MPE envs, against the same envs stepped directly."""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest

import macrpo_config
from macrpo_adapter import (
    ACTIVE,
    EMPTY,
    JOINED,
    TERMINATED,
    TRUNCATED,
    AgentError,
    ConfigError,
    ConfigFileError,
    HookError,
    Step,
)
from macrpo_pettingzoo import PettingZooAdapter
from macrpo_test_envs import InfoMasks, Joining

SEED = 11


def adapter(constructor: str, **settings: Any) -> PettingZooAdapter:
    return PettingZooAdapter(macrpo_config.resolved("pettingzoo", {
        "module": "macrpo_test_envs", "constructor": constructor, **settings}))


def actions(values: list[list[float]]) -> npt.NDArray[np.float32]:
    return np.asarray(values, dtype=np.float32).ravel()


def allowed(mask: npt.NDArray[Any] | None) -> int:
    """The first action a mask allows."""
    assert mask is not None
    return int(np.flatnonzero(mask)[0])


def test_the_spec_has_every_possible_agent_and_the_spaces_of_their_observations() -> None:
    ad = adapter("joining_env", kwargs={"odd_spaces": True})
    spec = ad.spec()
    assert spec["name"] == "macrpo_test_envs"
    assert spec["agents"] == ["car_0", "car_1", "car_2", "car_3"]
    # A Dict observation's space is its `observation` entry's.
    assert [s["shape"] for s in spec["observation_spaces"]] == [[3], [4], [3], [3]]
    assert spec["observation_spaces"][0] == {"kind": "box", "shape": [3], "low": [-1.0] * 3, "high": [1.0] * 3}
    assert spec["action_spaces"] == [{"kind": "discrete", "n": 4}] * 4
    assert "groups" not in spec
    assert adapter("joining_env", name="cars").spec()["name"] == "cars"


def test_the_agent_index_is_appended_to_every_observation() -> None:
    ad = adapter("info_masks_env", append_agent_index=True)
    space = ad.spec()["observation_spaces"][2]
    assert space["shape"] == [4] and space["low"][-1] == 0.0 and space["high"][-1] == 1.0
    step = ad.reset(SEED)
    env = InfoMasks()
    obs, _ = env.reset(seed=SEED)
    for k, name in enumerate(["pilot_0", "pilot_1", "drone_0"]):
        agent_obs = step.agents[k].obs
        assert agent_obs is not None
        assert agent_obs.tolist() == [*obs[name].tolist(), np.float32(k / 3)]


def test_an_episode_with_joins_and_leaves_is_the_envs_own() -> None:
    """Joining's script (see macrpo_test_envs.py) through the adapter, against the env stepped
    directly with the same seed and actions: a join is flagged JOINED with reward 0, a slot is
    reused by a new life, masks are those of the observation dicts, and an agent that appears
    already truncated stays an empty slot."""
    ad, env = adapter("joining_env"), Joining()
    step = ad.reset(SEED)
    obs, _ = env.reset(seed=SEED)
    assert [a.flags for a in step.agents] == [ACTIVE, ACTIVE, 0, 0]
    assert step.agents[2] == EMPTY and step.agents[3] == EMPTY
    for k in (0, 1):
        agent = step.agents[k]
        assert agent.obs is not None and agent.mask is not None
        assert np.array_equal(agent.obs, obs[f"car_{k}"]["observation"])
        assert agent.mask.dtype == np.bool_
        assert agent.mask.tolist() == obs[f"car_{k}"]["action_mask"].astype(bool).tolist()
    flags_seen = []
    for t in range(1, 9):
        chosen = {f"car_{k}": allowed(a.mask) for k, a in enumerate(step.agents) if a.flags & ACTIVE
                  and not a.flags & (TERMINATED | TRUNCATED)}
        step = ad.step(actions([[chosen.get(f"car_{k}", 0)] for k in range(4)]))
        obs, rewards, terminations, truncations, _ = env.step(chosen)
        flags_seen.append([a.flags for a in step.agents])
        for k, agent in enumerate(step.agents):
            name = f"car_{k}"
            if agent.flags == 0:
                assert agent == EMPTY
                continue
            assert agent.obs is not None and np.array_equal(agent.obs, obs[name]["observation"]), (t, name)
            if agent.flags & JOINED:
                assert agent.reward == 0.0, "a join's reward is for no action of its own"
            else:
                assert agent.reward == pytest.approx(rewards[name]), (t, name)
            assert bool(agent.flags & TERMINATED) == terminations[name]
            assert bool(agent.flags & TRUNCATED) == truncations[name]
            if agent.flags & (TERMINATED | TRUNCATED):
                assert agent.mask is None, "no mask for an agent that does not act again"
            else:
                assert agent.mask is not None and agent.mask.tolist() == obs[name]["action_mask"].astype(bool).tolist()
        assert step.metrics == {} and not step.ended
    A, J, TE, TR = ACTIVE, ACTIVE | JOINED, ACTIVE | TERMINATED, ACTIVE | TRUNCATED
    assert flags_seen == [
        [A, A, 0, 0],
        [A, A, J, 0],  # car_2 joins
        [A, TE, A, 0],  # car_1 terminates
        [A, 0, A, J],  # car_3 joins
        [A, J, A, A],  # car_1 comes back: a new life in its slot
        [A, A, A, TE],  # car_3 terminates
        [A, A, A, 0],
        [TR, TR, TR, 0],  # everyone is truncated; car_3 reappears already truncated: left out
    ]
    assert ad.active == []


def test_masks_in_the_infos_and_a_wider_action_than_a_pilots() -> None:
    """InfoMasks: the pilots' masks come from `infos`, the drone's Box action of two numbers
    makes the stride 2, and its action is clipped to its space before the env gets it."""
    ad, env = adapter("info_masks_env"), InfoMasks()
    assert ad.stride == 2
    step = ad.reset(SEED)
    _, infos = env.reset(seed=SEED)
    assert [a.mask.tolist() if a.mask is not None else None for a in step.agents] == [
        infos["pilot_0"]["action_mask"].astype(bool).tolist(), infos["pilot_1"]["action_mask"].astype(bool).tolist(),
        None]
    a0, a1 = allowed(step.agents[0].mask), allowed(step.agents[1].mask)
    step = ad.step(actions([[a0, 0], [a1, 0], [5.0, -3.0]]))
    _, rewards, _, _, _ = env.step({"pilot_0": a0, "pilot_1": a1, "drone_0": np.array([1.0, -1.0], np.float32)})
    assert [a.reward for a in step.agents] == [rewards["pilot_0"], rewards["pilot_1"], rewards["drone_0"]]
    assert step.agents[2].reward == pytest.approx(-(1.0 - 0.5) ** 2 - (-1.0 + 0.5) ** 2)


def test_a_masked_action_is_an_error_of_its_agent() -> None:
    ad = adapter("joining_env")
    step = ad.reset(SEED)
    mask = step.agents[0].mask
    assert mask is not None and not mask.all(), "seed 11 should mask some action of car_0"
    masked = int(np.flatnonzero(~mask)[0])
    with pytest.raises(AgentError) as caught:
        ad.step(actions([[masked], [allowed(step.agents[1].mask)], [0], [0]]))
    assert caught.value.agent == "car_0"
    assert str(caught.value) == f"action {masked} is masked out (allowed: {np.flatnonzero(mask).tolist()})"


@pytest.mark.parametrize(("action", "words"), [([4], "action 4.0 is not in Discrete(4)"),
                                               ([0.5], "action 0.5 is not in Discrete(4)"),
                                               ([np.nan], "action [nan] is not finite")])
def test_an_action_outside_the_space_is_an_error_of_its_agent(action: list[float], words: str) -> None:
    ad = adapter("joining_env")
    step = ad.reset(SEED)
    with pytest.raises(AgentError) as caught:
        ad.step(actions([[allowed(step.agents[0].mask)], action, [0], [0]]))
    assert (caught.value.agent, str(caught.value)) == ("car_1", words)


@pytest.mark.parametrize(("bad_mask", "words"), [
    ("short", "action mask of 3 flags, its action space Discrete(4) has 4 actions"),
    ("values", "action mask [2, 0, 1, 0] has values other than 0 and 1"),
    ("none", "action mask allows no action"),
])
def test_a_bad_mask_is_an_error_of_its_agent(bad_mask: str, words: str) -> None:
    ad = adapter("joining_env", kwargs={"bad_mask": bad_mask})
    step = ad.reset(SEED)
    with pytest.raises(AgentError) as caught:
        ad.step(actions([[allowed(a.mask)] if a.mask is not None else [0] for a in step.agents]))
    assert (caught.value.agent, str(caught.value)) == ("car_0", words)


def test_a_missing_constructor_is_an_error_of_the_constructor_setting() -> None:
    with pytest.raises(ConfigError) as caught:
        adapter("no_such_env")
    assert (caught.value.field, str(caught.value)) == ("constructor", "module macrpo_test_envs has no `no_such_env`")


def test_a_constructor_that_makes_no_parallel_env_is_an_error_of_the_module_setting() -> None:
    with pytest.raises(ConfigError) as caught:
        PettingZooAdapter(macrpo_config.resolved("pettingzoo", {
            "module": "macrpo_config", "constructor": "resolved", "kwargs": {"table": "highway"}}))
    assert caught.value.field == "module"
    assert str(caught.value) == "macrpo_config.resolved(...) is not a PettingZoo Parallel env (no `possible_agents`)"


def _episode(ad: PettingZooAdapter) -> Step:
    step = ad.reset(SEED)
    while ad.active:
        step = ad.step(actions([[allowed(a.mask) if a.mask is not None else 0, 0.0] for a in step.agents]))
    return step


def test_the_episode_metrics_hook_reports_when_the_episode_ends(tmp_path: Path) -> None:
    hook = tmp_path / "metrics.py"
    hook.write_text("def done(env):\n    return {'steps': float(env.t)}\n\ndef broken(env):\n    return 1 / 0\n")
    assert _episode(adapter("info_masks_env", episode_metrics=f"{hook}:done")).metrics == {"steps": 6.0}
    assert _episode(adapter("info_masks_env")).metrics == {}
    with pytest.raises(HookError, match=r"^episode_metrics \(.*metrics.py:broken\) raised ZeroDivisionError"):
        _episode(adapter("info_masks_env", episode_metrics=f"{hook}:broken"))


def test_a_hook_file_that_is_missing_is_an_error_of_its_setting(tmp_path: Path) -> None:
    with pytest.raises(ConfigFileError) as caught:
        adapter("info_masks_env", scene=f"{tmp_path}/scene.py:scene")
    assert caught.value.field == "scene"
    assert adapter("info_masks_env").scene() is None


def test_an_mpe_env_matches_pettingzoo() -> None:
    """mpe2's simple_spread with continuous actions: Box spaces, and the observations and
    rewards of the env stepped directly."""
    simple_spread = importlib.import_module("mpe2.simple_spread_v4")
    kwargs = {"N": 2, "max_cycles": 5, "continuous_actions": True}
    ad = PettingZooAdapter(macrpo_config.resolved("pettingzoo", {"module": "mpe2.simple_spread_v4",
                                                                 "kwargs": kwargs}))
    env = simple_spread.parallel_env(**kwargs)
    spec = ad.spec()
    assert spec["name"] == "simple_spread_v4" and spec["agents"] == ["agent_0", "agent_1"]
    assert spec["action_spaces"][0] == {"kind": "box", "shape": [5], "low": [0.0] * 5, "high": [1.0] * 5}
    step = ad.reset(SEED)
    obs, _ = env.reset(seed=SEED)
    rng = np.random.default_rng(0)
    for t in range(5):
        for k, name in enumerate(spec["agents"]):
            agent_obs = step.agents[k].obs
            assert agent_obs is not None and np.array_equal(agent_obs, obs[name]), (t, name)
        chosen = rng.uniform(0.0, 1.0, size=(2, 5)).astype(np.float32)
        step = ad.step(chosen.ravel())
        obs, rewards, _, truncations, _ = env.step({name: chosen[k] for k, name in enumerate(spec["agents"])})
        assert [a.reward for a in step.agents] == [float(rewards[n]) for n in spec["agents"]]
        assert [bool(a.flags & TRUNCATED) for a in step.agents] == [truncations[n] for n in spec["agents"]]
    assert all(a.flags == ACTIVE | TRUNCATED for a in step.agents) and ad.active == []

