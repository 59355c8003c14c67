"""Plays one PettingZoo Parallel episode directly, without the worker, for the conformance
suite (tests/conformance.rs) to compare the adapter against.

stdin: JSON {"module", "constructor", "kwargs", "python_path", "seed", "actions": [[per possible
agent: a list of numbers, or null when the agent does not act], one list per step]}.
stdout: JSON {"agents": possible agents, "reset": {agent: {"obs", "mask"}}, "steps": [{agent:
{"obs", "mask", "reward", "terminated", "truncated"}}]} with every agent the env reported at that
step. "obs" is the flat observation (of a `{"observation", "action_mask"}` dict its
`observation`), "mask" the agent's action mask as 0/1 (the dict's `action_mask`, else
`infos[agent]["action_mask"]`) or null.
"""

import importlib
import json
import sys
from typing import Any

import numpy as np


def observation(o: Any) -> list[float]:
    if isinstance(o, dict):
        o = o["observation"]
    values: list[float] = np.asarray(o, dtype=np.float32).ravel().tolist()
    return values


def mask(o: Any, info: Any) -> list[int] | None:
    m = o.get("action_mask") if isinstance(o, dict) else None
    if m is None and isinstance(info, dict):
        m = info.get("action_mask")
    return None if m is None else [int(v) for v in np.asarray(m).ravel()]


def main() -> None:
    request = json.load(sys.stdin)
    sys.path[:0] = request.get("python_path", [])
    module = importlib.import_module(request["module"])
    env = getattr(module, request["constructor"])(**request["kwargs"])
    agents = list(env.possible_agents)
    obs, infos = env.reset(seed=request["seed"])
    reset = {a: {"obs": observation(o), "mask": mask(o, infos.get(a))} for a, o in obs.items()}
    steps: list[dict[str, dict[str, Any]]] = []
    out = {"agents": agents, "reset": reset, "steps": steps}
    for step in request["actions"]:
        actions: dict[str, Any] = {}
        for agent, a in zip(agents, step, strict=True):
            if a is None:
                continue
            space = env.action_space(agent)
            if hasattr(space, "n"):
                actions[agent] = int(a[0])
            else:
                actions[agent] = np.asarray(a, dtype=np.float32).reshape(space.shape)
        obs, rewards, terminations, truncations, infos = env.step(actions)
        record: dict[str, dict[str, Any]] = {}
        for agent in set(obs) | set(rewards) | set(terminations) | set(truncations):
            record[agent] = {
                "obs": observation(obs[agent]) if agent in obs else None,
                "mask": mask(obs.get(agent), infos.get(agent)),
                "reward": float(rewards.get(agent, 0.0)),
                "terminated": bool(terminations.get(agent, False)),
                "truncated": bool(truncations.get(agent, False)),
            }
        steps.append(record)
        if not env.agents:
            break
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()
