"""PettingZoo Parallel envs made to fail, for the fault tests (tests/python_faults.rs).

`Faulty` counts steps; at `raise_at` it raises ValueError naming `agent_1`; each step sleeps
`sleep_s` (so that a test can kill its worker mid-run); with `created_log`, every instance
appends a line to that file when it is made (so a test can count the envs a command built). The
module lives
outside the venv: scenarios reach it through `env.pettingzoo.python_path`.
"""

import time

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv


class Faulty(ParallelEnv):
    metadata = {"name": "faulty_v0"}

    def __init__(self, raise_at=1_000_000, episode_length=20, sleep_s=0.0, created_log=""):
        if created_log:
            with open(created_log, "a") as f:
                f.write("created\n")
        self.sleep_s = sleep_s
        self.possible_agents = ["agent_0", "agent_1"]
        self.raise_at = raise_at
        self.episode_length = episode_length
        self.steps = 0
        self.t = 0
        self.agents = []

    def observation_space(self, agent):
        return spaces.Box(-10.0, 10.0, shape=(2,), dtype=np.float32)

    def action_space(self, agent):
        return spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)

    def _obs(self):
        return {a: np.array([self.t / self.episode_length, k], dtype=np.float32) for k, a in enumerate(self.agents)}

    def reset(self, seed=None, options=None):
        self.agents = self.possible_agents[:]
        self.t = 0
        return self._obs(), {a: {} for a in self.agents}

    def step(self, actions):
        self.steps += 1
        self.t += 1
        if self.sleep_s:
            time.sleep(self.sleep_s)
        if self.steps >= self.raise_at:
            raise ValueError("the simulator lost track of agent_1's vehicle")
        rewards = {a: -abs(float(actions[a][0]) - 0.5) for a in self.agents}
        truncated = self.t >= self.episode_length
        obs = self._obs()
        terminations = {a: False for a in self.agents}
        truncations = {a: truncated for a in self.agents}
        if truncated:
            self.agents = []
        return obs, rewards, terminations, truncations, {a: {} for a in obs}


def parallel_env(**kwargs):
    return Faulty(**kwargs)
