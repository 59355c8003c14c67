"""Plays one highway-env episode directly, without the worker, for the conformance suite
(tests/conformance.rs) to compare the `highway` kind against.

stdin: JSON {"adapter_config": the serde form of `[env.highway]`, "seed", "actions": [[per
vehicle: a list of numbers, or null when it does not act], one list per step]}.
stdout: JSON {"reset": [flat observation per vehicle], "steps": [[per vehicle {"obs",
"reward", "terminated", "truncated"}]]} from `gymnasium.make(env_id, config)` itself: the
observations, `info["agents_rewards"]`, `info["agents_terminated"]` and the episode's
truncation, stepped for as many steps as there are actions (a vehicle that does not act is
sent IDLE, or zeros). The config is the adapter's (`build_config`: the env's defaults, the
vehicles, meta-action and the scenario's settings merged); tests/python/test_highway.py
checks that one against highway-env's own defaults.
"""

import json
import os
import sys
from typing import Any

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.join(HERE, "..", "..")
sys.path[:0] = [os.path.join(ROOT, "adapters", "python-worker", "src"),
                os.path.join(ROOT, "adapters", "highway", "python")]

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

from macrpo_highway_config import build_config  # noqa: E402


def main() -> None:
    request = json.load(sys.stdin)
    cfg = request["adapter_config"]
    _, config = build_config(cfg)
    env = gym.make(cfg["env_id"], config=config)
    obs, _ = env.reset(seed=request["seed"])
    steps: list[list[dict[str, Any]]] = []
    out = {"reset": [np.asarray(o, np.float32).ravel().tolist() for o in obs], "steps": steps}
    continuous = cfg["action"] == "continuous"
    for step in request["actions"]:
        acts = tuple((np.asarray(a, np.float32) if continuous else int(a[0])) if a is not None
                     else (np.zeros(2, np.float32) if continuous else 1) for a in step)
        obs, _, _, truncated, info = env.step(acts)
        steps.append([{"obs": np.asarray(o, np.float32).ravel().tolist(),
                       "reward": float(info["agents_rewards"][k]),
                       "terminated": bool(info["agents_terminated"][k]), "truncated": bool(truncated)}
                      for k, o in enumerate(obs)])
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()
