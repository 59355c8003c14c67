"""Decisions per second of SUMO simulations through local env workers and through Ray actors
(`[run.cluster]`), side by side on this machine, and what the learner consumes.

Run from the repository root after `scripts/setup-python.sh --ray` and
`cargo build --release -p macrpo -p macrpo-env-worker`:

    .venv/bin/python scripts/bench_cluster.py [--scenario scenarios/sumo-intersection.toml]
        [--sims 1 2 4] [--rounds 3] [--steps 360]

For each simulation count N and round it trains `--steps` decisions per simulation for two
iterations without evaluation (`macrpo train ... --set run.envs=N`), once with local workers
and once on a two-node Ray cluster on 127.0.0.1 (`scripts/ray_local_cluster.py`, N CPUs per
node), alternating, and reads the second iteration's `rollout_s` (the first includes the
simulators' start). Decisions/s = N x steps / rollout_s, the median over rounds; the
learner's rate is decisions / (advantage_s + update_s) of the same iterations.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import secrets
import statistics
import subprocess
import sys
import tempfile

ROOT = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
MACRPO = os.path.join(ROOT, "target", "release", "macrpo")


def start_cluster(cpus_per_node: int, token: str) -> tuple[subprocess.Popen[str], str]:
    """The two-node cluster and its address."""
    env = dict(os.environ, RAY_AUTH_TOKEN=token)
    proc = subprocess.Popen(
        [sys.executable, os.path.join(ROOT, "scripts", "ray_local_cluster.py"), "--cpus-per-node", str(cpus_per_node)],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env, start_new_session=True)
    assert proc.stdout is not None
    line = proc.stdout.readline()
    return proc, json.loads(line)["address"]


def run_once(scenario: str, sims: int, steps: int, cluster: str | None, token: str) -> tuple[float, float]:
    """(decisions/s of the rollout, decisions/s of the learner) of the second iteration."""
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "run")
        cmd = [MACRPO, "train", scenario, "--out", out, "--set", "run.iterations=2", "--set", f"run.envs={sims}",
               "--set", "run.eval_episodes=0", "--set", f"run.steps_per_iteration={steps}"]
        if cluster:
            cmd += ["--cluster", cluster]
        env = dict(os.environ, RAY_AUTH_TOKEN=token, RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER="0")
        subprocess.run(cmd, check=True, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        row = list(csv.DictReader(open(os.path.join(out, "metrics.csv"))))[-1]
        decisions = sims * steps
        learner = float(row["advantage_s"]) + float(row["update_s"])
        return decisions / float(row["rollout_s"]), decisions / max(learner, 1e-9)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", default=os.path.join(ROOT, "scenarios", "sumo-intersection.toml"))
    p.add_argument("--sims", type=int, nargs="+", default=[1, 2, 4])
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--steps", type=int, default=360)
    args = p.parse_args()
    token = secrets.token_hex(32)
    cluster, address = start_cluster(max(args.sims), token)
    cpu = platform.processor() or "?"
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next((line.split(":", 1)[1].strip() for line in f if line.startswith("model name")), cpu)
    except OSError:
        pass
    print(f"# {os.path.relpath(args.scenario, ROOT)}, {args.steps} decisions per simulation, {os.cpu_count()} CPUs "
          f"({cpu}), median of {args.rounds} rounds")
    print("| simulations | local decisions/s | Ray decisions/s | Ray / local | local / (1 sim local) "
          "| learner decisions/s |")
    print("|---|---|---|---|---|---|")
    one_local = None
    try:
        for sims in args.sims:
            local, remote, learner = [], [], []
            for _ in range(args.rounds):
                rate, learn = run_once(args.scenario, sims, args.steps, None, token)
                local.append(rate)
                learner.append(learn)
                rate, learn = run_once(args.scenario, sims, args.steps, address, token)
                remote.append(rate)
                learner.append(learn)
            lm, rm = statistics.median(local), statistics.median(remote)
            one_local = one_local or lm
            print(f"| {sims} | {lm:.0f} | {rm:.0f} | {rm / lm:.2f} | {lm / one_local:.2f} | "
                  f"{statistics.median(learner):.0f} |", flush=True)
    finally:
        assert cluster.stdin is not None
        cluster.stdin.close()
        cluster.wait(timeout=120)
    return 0


if __name__ == "__main__":
    sys.exit(main())
