"""Seconds per simulated hour of the SUMO adapter against a bare libsumo loop and the `sumo`
binary on the same load arguments, for a SUMO scenario with learning signals (default:
scenarios/sumo-grid2x2.toml).

Run: .venv/bin/python scripts/bench_sumo_overhead.py [SCENARIO.toml] [--horizon SECONDS]
        [--side-by-side N]

With control fixed-time both run the same traffic (the network's programs), so the difference
is the adapter's own cost (bookkeeping, observations, rewards); with agents (random allowed
actions) the traffic differs (more queues: SUMO itself is slower). The scenario's [env.sumo]
is resolved with the Rust defaults from the committed JSON Schema (tests/python/macrpo_config.py).
"""

from __future__ import annotations

import argparse
import os
import resource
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


class Clock:
    """Wall and CPU seconds (this process and its finished children: SUMO's tools, the `sumo`
    binary) since it was made. CPU time leaves out what a busy host steals from this machine."""

    def __init__(self) -> None:
        self.wall = time.perf_counter()
        self.cpu = self._cpu()

    @staticmethod
    def _cpu() -> float:
        me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
        return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime

    def lap(self) -> tuple[float, float]:
        """(wall s, CPU s) since the last lap, or since it was made."""
        wall, cpu = time.perf_counter(), self._cpu()
        out = (wall - self.wall, cpu - self.cpu)
        self.wall, self.cpu = wall, cpu
        return out


def bench(cfg: dict[str, Any], control: str) -> str:
    """One episode (warm-up and horizon) three ways on the same load arguments: the adapter
    (the episode's demand, its reset and every step), a bare libsumo loop, and the `sumo`
    binary in a process of its own (start-up included); in CPU seconds per simulated hour."""
    cfg = dict(cfg, signals=dict(cfg["signals"], control=control))
    ad = macrpo_sumo.SumoAdapter(cfg)
    try:
        demand_cpu = [0.0]
        files = ad.demand.files

        def timed_files(*args: Any) -> list[str]:
            c = Clock()
            out = files(*args)
            demand_cpu[0] += c.lap()[1]
            return out

        ad.demand.files = timed_files  # type: ignore[method-assign,assignment]
        rng = np.random.default_rng(0)
        clock = Clock()
        step = ad.reset(1)
        reset_cpu = clock.lap()[1] - demand_cpu[0]
        n = 0
        while not step.ended:
            step = ad.step(np.array([rng.choice(np.flatnonzero(a.mask)) if a.mask is not None else 0.0
                                     for a in step.agents], dtype=np.float32))
            n += 1
        steps_wall, steps_cpu = clock.lap()
        args = list(ad._last_args)
        steps = round((ad.warmup + ad.horizon) / ad.step_length)
        libsumo.simulation.load(args)
        for _ in range(steps):
            libsumo.simulationStep()
        bare_cpu = clock.lap()[1]
        subprocess.run([binary("sumo"), *args], check=True, capture_output=True,
                       env=dict(os.environ, SUMO_HOME=SUMO_HOME))
        binary_cpu = clock.lap()[1]
        hours = (ad.warmup + ad.horizon) / 3600.0
        m = step.metrics
        adapter = (demand_cpu[0] + reset_cpu + steps_cpu) / hours
        return (f"control {control:<10}: CPU s per simulated hour: adapter {adapter:6.2f} = demand "
                f"{demand_cpu[0] / hours:.2f} + load and warm-up {reset_cpu / hours:.2f} + {n} env steps "
                f"{steps_cpu / hours:.2f} (wall {steps_wall / hours:.2f}); bare libsumo {bare_cpu / hours:6.2f}, "
                f"sumo binary {binary_cpu / hours:6.2f} (the network's programs, the adapter's demand; "
                f"load included); adapter / binary {adapter / binary_cpu * hours:.2f}, without the demand "
                f"{(adapter - demand_cpu[0] / hours) / binary_cpu * hours:.2f}; {m['departed']:.0f} departed, "
                f"{m['mean_queue']:.1f} halting")
    finally:
        ad.close()


def binary_scaling(cfg: dict[str, Any], processes: int, rounds: int = 7) -> str:
    """The `sumo` binary's own scaling on this machine: one episode (the network's programs)
    alone, then `processes` copies at once, alternating `rounds` times; the wall-clock
    throughput ratio. Below `processes` x, the machine (shared caches, memory bandwidth, a
    hypervisor's siblings) is the limit, not the env workers."""
    cfg = dict(cfg, signals=dict(cfg["signals"], control="fixed-time"))
    ad = macrpo_sumo.SumoAdapter(cfg)
    try:
        ad.reset(1)  # the episode's demand files live until the adapter closes
        return _side_by_side([binary("sumo"), *ad._last_args], processes, rounds)
    finally:
        ad.close()


def _side_by_side(command: list[str], processes: int, rounds: int) -> str:
    env = dict(os.environ, SUMO_HOME=SUMO_HOME)

    def wall(n: int) -> float:
        start = time.perf_counter()
        procs = [subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
                 for _ in range(n)]
        for p in procs:
            p.wait()
        return time.perf_counter() - start

    alone, together = [], []
    for _ in range(rounds):
        alone.append(wall(1))
        together.append(wall(processes))
    one, many = float(np.median(alone)), float(np.median(together))
    return (f"sumo binary, one episode alone {one:.2f} s, {processes} at once {many:.2f} s: "
            f"{processes * one / many:.2f}x the throughput of one (median of {rounds})")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("scenario", nargs="?", default=os.path.join(ROOT, "scenarios", "sumo-grid2x2.toml"))
    parser.add_argument("--horizon", type=float, default=None, help="seconds the agents act (default: the scenario's)")
    parser.add_argument("--side-by-side", type=int, default=0, metavar="N",
                        help="instead, the sumo binary alone against N copies at once")
    args = parser.parse_args()
    cfg = scenario_config(args.scenario, args.horizon)
    if args.side_by_side:
        print(binary_scaling(cfg, args.side_by_side), flush=True)
        return
    if not cfg["signals"]["learn"] or cfg["vehicles"]["max_agents"] > 0:
        sys.exit(f"{args.scenario}: a scenario whose agents are signals alone is needed")
    print(f"bench {args.scenario} ({cfg['simulation']['horizon']:g} s)")
    for control in ("fixed-time", "agents"):
        print("  " + bench(cfg, control), flush=True)


if __name__ == "__main__":
    main()
