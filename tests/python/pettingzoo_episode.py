"""Plays one PettingZoo Parallel episode directly, without the worker, for the conformance
suite (tests/conformance.rs) to compare the adapter against.

stdin: JSON {"module", "constructor", "kwargs", "seed", "actions": [[per possible agent: a list
of numbers, or null when the agent does not act], one list per step]}.
stdout: JSON {"agents": possible agents, "reset": {agent: obs}, "steps": [{agent: {"obs",
"reward", "terminated", "truncated"}}]} with every agent the env reported at that step.
"""

import importlib
import json
import sys

import numpy as np


def main():
    request = json.load(sys.stdin)
    module = importlib.import_module(request["module"])
    env = getattr(module, request["constructor"])(**request["kwargs"])
    agents = list(env.possible_agents)
    obs, _ = env.reset(seed=request["seed"])
    out = {"agents": agents, "reset": {a: np.asarray(o, dtype=np.float32).ravel().tolist() for a, o in obs.items()}, "steps": []}
    for step in request["actions"]:
        actions = {}
        for agent, a in zip(agents, step):
            if a is None:
                continue
            space = env.action_space(agent)
            if hasattr(space, "n"):
                actions[agent] = int(a[0])
            else:
                actions[agent] = np.asarray(a, dtype=np.float32).reshape(space.shape)
        obs, rewards, terminations, truncations, _ = env.step(actions)
        record = {}
        for agent in set(obs) | set(rewards) | set(terminations) | set(truncations):
            record[agent] = {
                "obs": np.asarray(obs[agent], dtype=np.float32).ravel().tolist() if agent in obs else None,
                "reward": float(rewards.get(agent, 0.0)),
                "terminated": bool(terminations.get(agent, False)),
                "truncated": bool(truncations.get(agent, False)),
            }
        out["steps"].append(record)
        if not env.agents:
            break
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()
