"""Seconds per simulated hour of the SUMO adapter against a bare libsumo loop and the `sumo`
binary on the same load arguments, for a SUMO scenario with learning signals (default:
scenarios/sumo-grid2x2.toml).

Run: .venv/bin/python scripts/bench_sumo_overhead.py [SCENARIO.toml] [--horizon SECONDS]

With control fixed-time both run the same traffic (the network's programs), so the difference
is the adapter's own cost (bookkeeping, observations, rewards); with agents (random allowed
actions) the traffic differs (more queues: SUMO itself is slower). The scenario's [env.sumo]
is resolved with the Rust defaults from the committed JSON Schema (tests/python/macrpo_config.py).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
import tomllib
from typing import Any

import numpy as np

ROOT = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
sys.path[:0] = [os.path.join(ROOT, "adapters", "sumo", "python"),
                os.path.join(ROOT, "adapters", "python-worker", "src"),
                os.path.join(ROOT, "tests", "python")]

import libsumo  # noqa: E402

import macrpo_config  # noqa: E402
import macrpo_sumo  # noqa: E402
from macrpo_sumo_common import SUMO_HOME, binary  # noqa: E402


def scenario_config(path: str, horizon: float | None) -> dict[str, Any]:
    """The scenario's [env.sumo] with its file paths absolute (relative to the scenario)."""
    with open(path, "rb") as f:
        table: dict[str, Any] = tomllib.load(f)["env"]["sumo"]
    base = os.path.dirname(os.path.abspath(path))

    def absolute(p: str) -> str:
        return p if not p or os.path.isabs(p) else os.path.normpath(os.path.join(base, p))

    network = table.setdefault("network", {})
    for key in ("net_file", "sumocfg", "nodes", "edges", "connections"):
        if key in network:
            network[key] = absolute(network[key])
    demand = table.setdefault("demand", {})
    demand["route_files"] = [absolute(p) for p in demand.get("route_files", [])]
    for key, hook in table.get("hooks", {}).items():
        if isinstance(hook, str) and ":" in hook:
            file, _, function = hook.rpartition(":")
            table["hooks"][key] = f"{absolute(file)}:{function}"
    if horizon is not None:
        table.setdefault("simulation", {})["horizon"] = horizon
    return macrpo_config.resolved("sumo", table)


def bench(cfg: dict[str, Any], control: str) -> str:
    """One episode (warm-up and horizon) three ways on the same load arguments: the adapter
    (its reset and every step), a bare libsumo loop, and the `sumo` binary in a process of
    its own (start-up included); in seconds per simulated hour."""
    cfg = dict(cfg, signals=dict(cfg["signals"], control=control))
    ad = macrpo_sumo.SumoAdapter(cfg)
    try:
        rng = np.random.default_rng(0)
        t = time.perf_counter()
        step = ad.reset(1)
        n = 0
        while not step.ended:
            step = ad.step(np.array([rng.choice(np.flatnonzero(a.mask)) if a.mask is not None else 0.0
                                     for a in step.agents], dtype=np.float32))
            n += 1
        adapter_s = time.perf_counter() - t
        args = list(ad._last_args)
        steps = round((ad.warmup + ad.horizon) / ad.step_length)
        t = time.perf_counter()
        libsumo.simulation.load(args)
        for _ in range(steps):
            libsumo.simulationStep()
        bare_s = time.perf_counter() - t
        t = time.perf_counter()
        subprocess.run([binary("sumo"), *args], check=True, capture_output=True,
                       env=dict(os.environ, SUMO_HOME=SUMO_HOME))
        binary_s = time.perf_counter() - t
        hours = (ad.warmup + ad.horizon) / 3600.0
        m = step.metrics
        return (f"control {control:<10}: s per simulated hour: adapter {adapter_s / hours:6.2f} ({n} env steps), "
                f"bare libsumo {bare_s / hours:6.2f}, sumo binary {binary_s / hours:6.2f} (the network's "
                f"programs; start-up included); {m['departed']:.0f} departed, {m['mean_queue']:.1f} halting")
    finally:
        ad.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("scenario", nargs="?", default=os.path.join(ROOT, "scenarios", "sumo-grid2x2.toml"))
    parser.add_argument("--horizon", type=float, default=None, help="seconds the agents act (default: the scenario's)")
    args = parser.parse_args()
    cfg = scenario_config(args.scenario, args.horizon)
    if not cfg["signals"]["learn"] or cfg["vehicles"]["max_agents"] > 0:
        sys.exit(f"{args.scenario}: a scenario whose agents are signals alone is needed")
    print(f"bench {args.scenario} ({cfg['simulation']['horizon']:g} s)")
    for control in ("fixed-time", "agents"):
        print("  " + bench(cfg, control), flush=True)


if __name__ == "__main__":
    main()
