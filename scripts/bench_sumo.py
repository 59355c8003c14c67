"""Decisions per second of the SUMO adapter (adapters/sumo/python/macrpo_sumo.py and the
modules beside it) in a plain Python loop, with random allowed phases and resets: the baseline
`macrpo bench --bridge` of a SUMO scenario compares the env worker with (the same adapter code,
without the worker).

stdin: JSON {"adapter": path of macrpo_sumo.py, "config": the resolved [env.sumo] (absolute
paths), "steps", "seed"}; stdout: JSON {"steps_per_s"}.
"""

from __future__ import annotations

import json
import os
import sys
import time

import numpy as np


def main() -> None:
    cfg = json.load(sys.stdin)
    # The adapter's modules import each other and the adapter contract by name, as the env
    # worker runs them: the adapter's directory and the worker's source on the path.
    here = os.path.dirname(os.path.abspath(cfg["adapter"]))
    root = os.path.normpath(os.path.join(here, "..", "..", ".."))
    sys.path[:0] = [here, os.path.join(root, "adapters", "python-worker", "src")]
    import macrpo_sumo
    from macrpo_adapter import TERMINATED, TRUNCATED

    adapter = macrpo_sumo.SumoAdapter(cfg["config"])
    spaces = adapter.spec()["action_spaces"]
    rng = np.random.default_rng(cfg["seed"])
    actions = np.zeros(len(spaces), dtype=np.float32)
    step = adapter.reset(cfg["seed"])
    start = time.perf_counter()
    for _ in range(cfg["steps"]):
        for k, agent in enumerate(step.agents):
            if agent.mask is not None:
                actions[k] = float(rng.choice(np.flatnonzero(agent.mask)))
            elif spaces[k]["kind"] == "discrete":
                actions[k] = float(rng.integers(spaces[k]["n"]))
            else:
                actions[k] = float(rng.uniform(-1.0, 1.0))
        step = adapter.step(actions)
        if step.ended or all(a.flags & (TERMINATED | TRUNCATED) for a in step.agents):
            step = adapter.reset(None)
    elapsed = time.perf_counter() - start
    adapter.close()
    json.dump({"steps_per_s": cfg["steps"] / elapsed}, sys.stdout)


if __name__ == "__main__":
    main()
