"""Scripted PettingZoo Parallel envs for the tests; the module lives outside the venv:
scenarios and tests reach it through `env.pettingzoo.python_path`.

`Faulty` (`parallel_env`), made to fail, for the fault tests (cli/tests/python_envs.rs): it
counts steps; at `raise_at` it raises ValueError naming `agent_1`; each step sleeps `sleep_s` (so
that a test can kill its worker mid-run); with `created_log`, every instance appends a line to
that file when it is made (so a test can count the envs a command built); with `hang_flag`, the
first instance of any process to reach step `hang_at` creates that file and then hangs (sleeps
an hour), standing in for a simulator stuck in a loop; `create_sleep_s` makes each instance
sleep that long while it is made (a simulator stuck loading its network). With `nan_at`, the step with that
count gives agent_0 a NaN reward; with `corrupt_flag`, the first instance of any process to
reach step `corrupt_at` creates that file and answers that step with a corrupt frame (bytes
that are no frame of the worker protocol, as a simulator writing to the wrong descriptor would).

`Joining` (`joining_env`) and `InfoMasks` (`info_masks_env`), for the conformance suite
(tests/conformance.rs): agents that join mid-episode, slots reused by new lives, action masks in
the observation dict and in the infos. Both are deterministic from the reset's seed.
"""

import os
import sys
import time
from typing import Any, ClassVar, cast

import numpy as np
import numpy.typing as npt
from gymnasium import spaces
from pettingzoo import ParallelEnv

Obs = dict[str, Any]
Infos = dict[str, dict[str, Any]]
StepResult = tuple[Obs, dict[str, float], dict[str, bool], dict[str, bool], Infos]


class Faulty(ParallelEnv):  # type: ignore[misc] # pettingzoo has no type information
    metadata: ClassVar[dict[str, Any]] = {"name": "faulty_v0"}

    def __init__(
        self,
        raise_at: int = 1_000_000,
        episode_length: int = 20,
        sleep_s: float = 0.0,
        created_log: str = "",
        hang_at: int = 0,
        hang_flag: str = "",
        nan_at: int = 0,
        corrupt_at: int = 0,
        corrupt_flag: str = "",
        create_sleep_s: float = 0.0,
        obs_width: int = 2,
        action_high: float | str = 1.0,  # a string for what JSON cannot carry ("inf")
    ) -> None:
        self.obs_width = obs_width
        self.action_high = float(action_high)
        if create_sleep_s:
            time.sleep(create_sleep_s)
        self.nan_at = nan_at
        self.corrupt_at = corrupt_at
        self.corrupt_flag = corrupt_flag
        if created_log:
            with open(created_log, "a") as f:
                f.write("created\n")
        self.sleep_s = sleep_s
        self.hang_at = hang_at
        self.hang_flag = hang_flag
        self.possible_agents = ["agent_0", "agent_1"]
        self.raise_at = raise_at
        self.episode_length = episode_length
        self.steps = 0
        self.t = 0
        self.agents: list[str] = []

    def observation_space(self, agent: str) -> spaces.Box:
        return spaces.Box(-10.0, 10.0, shape=(self.obs_width,), dtype=np.float32)

    def action_space(self, agent: str) -> spaces.Box:
        return spaces.Box(-1.0, self.action_high, shape=(1,), dtype=np.float32)

    def _obs(self) -> Obs:
        return {
            a: np.array([self.t / self.episode_length, k][: self.obs_width], dtype=np.float32)
            for k, a in enumerate(self.agents)
        }

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Obs, Infos]:
        self.agents = self.possible_agents[:]
        self.t = 0
        return self._obs(), {a: {} for a in self.agents}

    def step(self, actions: dict[str, npt.NDArray[np.float32]]) -> StepResult:
        self.steps += 1
        self.t += 1
        if self.sleep_s:
            time.sleep(self.sleep_s)
        if self.steps >= self.raise_at:
            raise ValueError("the simulator lost track of agent_1's vehicle")
        if self.hang_flag and self.steps == self.hang_at:
            try:
                fd = os.open(self.hang_flag, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            except FileExistsError:
                fd = None
            if fd is not None:
                os.close(fd)
                time.sleep(3600)
        if self.corrupt_flag and self.steps == self.corrupt_at and _first(self.corrupt_flag):
            _corrupt_next_frame()
        rewards = {a: -abs(float(actions[a][0]) - 0.5) for a in self.agents}
        if self.steps == self.nan_at:
            rewards["agent_0"] = float("nan")
        truncated = self.t >= self.episode_length
        obs = self._obs()
        terminations = {a: False for a in self.agents}
        truncations = {a: truncated for a in self.agents}
        if truncated:
            self.agents = []
        return obs, rewards, terminations, truncations, {a: {} for a in obs}


def _first(flag: str) -> bool:
    """True for the first caller, in any process, to create the file `flag`."""
    try:
        os.close(os.open(flag, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
        return True
    except FileExistsError:
        return False


def _corrupt_next_frame() -> None:
    """Makes the worker's next frame garbage (a length no frame can have), once."""
    worker = cast(Any, sys.modules["macrpo_env_worker"])
    real = worker._write_frame

    def garbage(fd: int, tag: int, body: bytes) -> None:
        worker._write_frame = real
        os.write(fd, b"\xff\xff\xff\xff" + bytes([tag]) + b"not a frame")

    worker._write_frame = garbage


def parallel_env(**kwargs: Any) -> Faulty:
    return Faulty(**kwargs)


class Joining(ParallelEnv):  # type: ignore[misc] # pettingzoo has no type information
    """Agents come and go on a fixed script; discrete actions with masks in the observations.

    possible_agents are fixed (PettingZoo's rule), so a slot reused by a new life is the same
    agent name reappearing after it left. Step t is the t-th call of `step`:

    - reset: car_0 and car_1; car_2 and car_3 are not there yet;
    - step 2: car_2 joins;  step 3: car_1 terminates;  step 4: car_3 joins;
    - step 5: car_1 comes back (a new life in its old slot);
    - step 6: car_3 terminates (a life that joined and left within the episode);
    - step `episode_length` (8): everyone is truncated, and car_3 reappears already truncated.

    Observations are `{"observation": [t / episode_length, k / 4, noise], "action_mask": 4
    flags}`; masks and noise come from the reset's seed, and a masked action raises ValueError.
    An agent that acted earns `0.5 * action - 0.1 * k`; every agent present after a step, a
    joining one too, pays 0.1 (so a join reports a reward that no action earned).

    `bad_mask` breaks car_0's mask at step 1: "short" (3 flags), "values" (a 2), "none" (all 0).
    `odd_spaces` gives car_1 a wider observation than the other cars.
    """

    metadata: ClassVar[dict[str, Any]] = {"name": "joining_v0"}
    joins: ClassVar[dict[int, list[str]]] = {2: ["car_2"], 4: ["car_3"], 5: ["car_1"]}
    leaves: ClassVar[dict[int, list[str]]] = {3: ["car_1"], 6: ["car_3"]}

    def __init__(self, episode_length: int = 8, bad_mask: str = "", odd_spaces: bool = False) -> None:
        self.possible_agents = ["car_0", "car_1", "car_2", "car_3"]
        self.episode_length = episode_length
        self.bad_mask = bad_mask
        self.odd_spaces = odd_spaces
        self.observation_spaces = {
            a: spaces.Dict({
                "observation": spaces.Box(-1.0, 1.0, shape=(4 if odd_spaces and a == "car_1" else 3,),
                                          dtype=np.float32),
                "action_mask": spaces.Box(0, 1, shape=(4,), dtype=np.int8),
            })
            for a in self.possible_agents
        }
        self.action_spaces = {a: spaces.Discrete(4) for a in self.possible_agents}
        self.rng = np.random.default_rng(0)
        self.agents: list[str] = []
        self.masks: dict[str, npt.NDArray[Any]] = {}
        self.t = 0

    def observation_space(self, agent: str) -> spaces.Dict:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Discrete:
        return self.action_spaces[agent]

    def _observe(self, agent: str) -> dict[str, npt.NDArray[Any]]:
        k = self.possible_agents.index(agent)
        mask = self.rng.integers(0, 2, size=4).astype(np.int8)
        if not mask.any():
            mask[(self.t + k) % 4] = 1
        if self.bad_mask and agent == "car_0" and self.t == 1:
            mask = {"short": mask[:3], "values": np.array([2, 0, 1, 0]), "none": np.zeros(4, np.int8)}[self.bad_mask]
        self.masks[agent] = mask
        values = [self.t / self.episode_length, k / 4, self.rng.uniform(-1.0, 1.0)]
        if self.odd_spaces and agent == "car_1":
            values.append(0.0)
        return {"observation": np.array(values, dtype=np.float32), "action_mask": mask}

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Obs, Infos]:
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self.t = 0
        self.agents = ["car_0", "car_1"]
        return {a: self._observe(a) for a in self.agents}, {a: {} for a in self.agents}

    def step(self, actions: dict[str, int]) -> StepResult:
        if set(actions) != set(self.agents):
            raise ValueError(f"actions for {sorted(actions)}, the agents are {self.agents}")
        rewards: dict[str, float] = {}
        for agent, action in actions.items():
            if not self.masks[agent][int(action)]:
                raise ValueError(f"{agent} took the masked action {action}")
            rewards[agent] = 0.5 * int(action) - 0.1 * self.possible_agents.index(agent)
        self.t += 1
        last = self.t >= self.episode_length
        leaving = self.leaves.get(self.t, [])
        joining = self.joins.get(self.t, []) + (["car_3"] if last else [])
        present = self.agents + [a for a in joining if a not in self.agents]
        obs = {a: self._observe(a) for a in present}
        for agent in present:
            rewards[agent] = rewards.get(agent, 0.0) - 0.1
        terminations = {a: a in leaving for a in present}
        truncations = {a: last for a in present}
        self.agents = [a for a in self.possible_agents if a in present and not (last or a in leaving)]
        return obs, rewards, terminations, truncations, {a: {} for a in present}


class InfoMasks(ParallelEnv):  # type: ignore[misc] # pettingzoo has no type information
    """Two discrete pilots with masks in `infos[agent]["action_mask"]` and a drone with a Box
    action of two numbers (so the trainer's action stride, 2, is wider than a pilot's action).

    pilot_1 terminates at step 3 with an all-zero mask (as board games mark a finished player);
    everyone else is truncated at step `episode_length` (6). Observations: a pilot's
    `[t / episode_length, noise]`, the drone's `[t / episode_length, noise, noise]`. A pilot earns
    `0.5 * action`, the drone `-(a0 - 0.5)^2 - (a1 + 0.5)^2`, from its action as sent.
    """

    metadata: ClassVar[dict[str, Any]] = {"name": "info_masks_v0"}

    def __init__(self, episode_length: int = 6) -> None:
        self.possible_agents = ["pilot_0", "pilot_1", "drone_0"]
        self.episode_length = episode_length
        self.observation_spaces = {
            a: spaces.Box(-1.0, 1.0, shape=(3 if a == "drone_0" else 2,), dtype=np.float32)
            for a in self.possible_agents
        }
        self.action_spaces: dict[str, spaces.Space[Any]] = {
            "pilot_0": spaces.Discrete(3),
            "pilot_1": spaces.Discrete(3),
            "drone_0": spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32),
        }
        self.rng = np.random.default_rng(0)
        self.agents: list[str] = []
        self.masks: dict[str, npt.NDArray[np.int8]] = {}
        self.t = 0

    def observation_space(self, agent: str) -> spaces.Box:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space[Any]:
        return self.action_spaces[agent]

    def _observe(self, agent: str) -> npt.NDArray[np.float32]:
        values = [self.t / self.episode_length, *self.rng.uniform(-1.0, 1.0, size=2 if agent == "drone_0" else 1)]
        return np.array(values, dtype=np.float32)

    def _info(self, agent: str, finished: bool) -> dict[str, Any]:
        if agent == "drone_0":
            return {}
        mask = np.zeros(3, np.int8) if finished else self.rng.integers(0, 2, size=3).astype(np.int8)
        if not finished and not mask.any():
            mask[self.t % 3] = 1
        self.masks[agent] = mask
        return {"action_mask": mask}

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Obs, Infos]:
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self.t = 0
        self.agents = self.possible_agents[:]
        return {a: self._observe(a) for a in self.agents}, {a: self._info(a, False) for a in self.agents}

    def step(self, actions: dict[str, Any]) -> StepResult:
        rewards: dict[str, float] = {}
        for agent, action in actions.items():
            if agent == "drone_0":
                a = np.asarray(action, dtype=np.float64).ravel()
                rewards[agent] = float(-(a[0] - 0.5) ** 2 - (a[1] + 0.5) ** 2)
            else:
                if not self.masks[agent][int(action)]:
                    raise ValueError(f"{agent} took the masked action {action}")
                rewards[agent] = 0.5 * int(action)
        self.t += 1
        last = self.t >= self.episode_length
        present = self.agents
        terminations = {a: a == "pilot_1" and self.t == 3 for a in present}
        truncations = {a: last for a in present}
        obs = {a: self._observe(a) for a in present}
        infos = {a: self._info(a, terminations[a] or last) for a in present}
        self.agents = [a for a in present if not (terminations[a] or truncations[a])]
        return obs, rewards, terminations, truncations, infos


def joining_env(**kwargs: Any) -> Joining:
    return Joining(**kwargs)


def info_masks_env(**kwargs: Any) -> InfoMasks:
    return InfoMasks(**kwargs)
