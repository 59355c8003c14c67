"""Decisions per second of the SUMO adapter (adapters/sumo/python/macrpo_sumo.py) in a plain
Python loop, with random allowed phases and resets: the baseline `macrpo bench --bridge` of a
SUMO scenario compares the env worker with (the same adapter code, without the worker).

stdin: JSON {"adapter": path of macrpo_sumo.py, "config": [env.sumo] settings (absolute paths),
"steps", "seed"}; stdout: JSON {"steps_per_s"}.
"""

import importlib.util
import json
import sys
import time

import numpy as np


def main():
    cfg = json.load(sys.stdin)
    spec = importlib.util.spec_from_file_location("macrpo_sumo", cfg["adapter"])
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    adapter = module.SumoAdapter(cfg["config"])
    n = len(adapter.spec()["agents"])
    rng = np.random.default_rng(cfg["seed"])
    actions = np.zeros(n, dtype=np.float32)
    agents, _ = adapter.reset(cfg["seed"])
    start = time.perf_counter()
    for _ in range(cfg["steps"]):
        for k, (_, _, _, mask) in enumerate(agents):
            allowed = np.flatnonzero(mask) if mask is not None else np.arange(2)
            actions[k] = float(rng.choice(allowed))
        agents, _, _ = adapter.step(actions)
        if all(flags & 6 for flags, _, _, _ in agents):
            agents, _ = adapter.reset(None)
    elapsed = time.perf_counter() - start
    adapter.close()
    json.dump({"steps_per_s": cfg["steps"] / elapsed}, sys.stdout)


if __name__ == "__main__":
    main()
