"""Joint steps per second of a PettingZoo Parallel env in a plain Python loop, with uniform
random actions and resets: the baseline `macrpo bench --bridge` compares the env worker with.

stdin: JSON {"module", "constructor", "kwargs", "steps", "seed"}; stdout: JSON {"steps_per_s"}.
"""

import importlib
import json
import os
import sys
import time

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import numpy as np


def main() -> None:
    cfg = json.load(sys.stdin)
    module = importlib.import_module(cfg["module"])
    env = getattr(module, cfg["constructor"])(**cfg["kwargs"])
    rng = np.random.default_rng(cfg["seed"])
    spaces = {a: env.action_space(a) for a in env.possible_agents}
    env.reset(seed=cfg["seed"])
    start = time.perf_counter()
    for _ in range(cfg["steps"]):
        actions = {}
        for agent in env.agents:
            space = spaces[agent]
            if hasattr(space, "n"):
                actions[agent] = int(rng.integers(space.n))
            else:
                actions[agent] = rng.uniform(-1.0, 1.0, size=space.shape).astype(np.float32)
        env.step(actions)
        if not env.agents:
            env.reset()
    elapsed = time.perf_counter() - start
    json.dump({"steps_per_s": cfg["steps"] / elapsed}, sys.stdout)


if __name__ == "__main__":
    main()
