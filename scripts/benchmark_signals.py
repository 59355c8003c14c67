"""Trains every signal-control benchmark network (scenarios/benchmark/*.toml) with several seeds
and writes the report: per run the final and the best checkpoint's mean delay against the
baselines on the same evaluation episodes, the worst evaluation after the first improvement,
gridlocks and minutes.

Run (from the repository root, after scripts/train.sh has built the binaries and the venv):

    .venv/bin/python scripts/benchmark_signals.py [--seeds 1 2 3] [--minutes 60] [--only cross tee]
        [--episodes 4] [--runs runs/benchmark] [--report reports/benchmark/README.md]

Each run trains `macrpo train NET.toml --set run.seed=S --out RUNS/NET-seedS` for at most
`--minutes` of wall clock (then it is stopped as Ctrl-C stops it: the newest checkpoint kept).
A run directory that exists is resumed, or, finished, only evaluated: the script can be stopped
and run again. The report is regenerated from the run directories each time.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import re
import signal
import subprocess
import sys
import tomllib
from dataclasses import dataclass

ROOT = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
MACRPO = os.path.join(ROOT, "target", "release", "macrpo")
BASELINES = ["fixed-time", "actuated", "max-pressure", "max-wave"]


@dataclass
class Run:
    """One trained run and what its evaluations say."""

    network: str
    seed: int
    iterations: int
    minutes: float
    final: dict[str, float]
    best: dict[str, float]
    best_iteration: int
    baselines: dict[str, dict[str, float]]
    worst_after_improvement: float
    evaluations: list[tuple[int, float]]


def train(scenario: str, seed: int, out: str, minutes: float) -> None:
    """Trains (or resumes) one run for at most `minutes` of wall clock."""
    if os.path.isdir(out):
        cmd = [MACRPO, "train", "--resume", out]
    else:
        cmd = [MACRPO, "train", scenario, "--set", f"run.seed={seed}", "--out", out]
    iterations = tomllib.load(open(scenario, "rb"))["run"]["iterations"]
    if os.path.isdir(out) and last_iteration(out) >= iterations:
        return
    print(" ".join(cmd), flush=True)
    proc = subprocess.Popen(cmd, cwd=ROOT)
    try:
        proc.wait(timeout=minutes * 60.0)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGINT)  # stops after the iteration under way, its checkpoint kept
        proc.wait()


def last_iteration(run_dir: str) -> int:
    """The last iteration `metrics.csv` records (0 without one)."""
    path = os.path.join(run_dir, "metrics.csv")
    if not os.path.exists(path):
        return 0
    rows = list(csv.DictReader(open(path)))
    return int(rows[-1]["iteration"]) if rows else 0


def evaluate(target: str, episodes: int, baselines: list[str] | None = None,
             seed: int | None = None) -> dict[str, dict[str, float]]:
    """`macrpo eval` of a checkpoint (or, with `baselines`, of a scenario under each, on the
    evaluation episodes of `run.seed = seed`): per column, its metrics."""
    cmd = [MACRPO, "eval", target, "--episodes", str(episodes)]
    for b in baselines or []:
        cmd += ["--baseline", b]
    if seed is not None:
        cmd += ["--set", f"run.seed={seed}"]
    out = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, check=True).stdout
    lines = [l for l in out.splitlines() if l.strip()]
    if not baselines:
        # One line: "PATH (iteration N): episodes E mean ... | name value name value ..."
        metrics = lines[-1].split(" | ", 1)[1].split()
        return {"policy": {metrics[k]: float(metrics[k + 1]) for k in range(0, len(metrics), 2)}}
    # A table: a header of column names, then one row per metric.
    header = lines[0].split()
    table: dict[str, dict[str, float]] = {h: {} for h in header}
    for line in lines[1:]:
        parts = line.split()
        if len(parts) != len(header) + 1:
            continue
        for h, v in zip(header, parts[1:], strict=True):
            try:
                table[h][parts[0]] = float(v)
            except ValueError:
                pass
    return table


def evaluations(run_dir: str) -> list[tuple[int, float, float]]:
    """(iteration, mean delay, gridlock share) of each evaluation during training."""
    delay: dict[int, float] = {}
    grid: dict[int, float] = {}
    for row in csv.DictReader(open(os.path.join(run_dir, "eval_metrics.csv"))):
        it = int(row["iteration"])
        if row["name"] == "mean_delay_s":
            delay[it] = float(row["mean"])
        elif row["name"] == "gridlock":
            grid[it] = float(row["mean"])
    return [(it, delay[it], grid.get(it, 0.0)) for it in sorted(delay)]


def worst_after_first_improvement(evals: list[tuple[int, float, float]]) -> float:
    """The worst (highest) delay of the evaluations after the first one that beats the first
    evaluation (NaN when none does)."""
    if not evals:
        return math.nan
    first = evals[0][1]
    for k, (_it, d, _g) in enumerate(evals):
        if d < first:
            later = [x[1] for x in evals[k + 1:]]
            return max(later) if later else d
    return math.nan


def minutes_of(run_dir: str) -> float:
    rows = list(csv.DictReader(open(os.path.join(run_dir, "metrics.csv"))))
    cols = ("rollout_s", "advantage_s", "update_s", "eval_s")
    return sum(float(r[c]) for r in rows for c in cols if r.get(c)) / 60.0


def report_run(network: str, seed: int, run_dir: str, episodes: int) -> Run:
    ckpts = sorted(f for f in os.listdir(os.path.join(run_dir, "checkpoints")) if f.startswith("iter-"))
    final_path = os.path.join(run_dir, "checkpoints", ckpts[-1])
    best_path = os.path.join(run_dir, "checkpoints", "best.safetensors")
    final = evaluate(final_path, episodes)["policy"]
    best = evaluate(best_path, episodes)["policy"] if os.path.exists(best_path) else final
    best_out = subprocess.run([MACRPO, "summary", run_dir], cwd=ROOT, capture_output=True, text=True,
                              check=True).stdout
    m = re.search(r"^best .*\(iteration (\d+)\)", best_out, re.M)
    # The run's own evaluation episodes (its run.seed), the baselines on the same ones.
    baselines = evaluate(os.path.join(ROOT, "scenarios", "benchmark", f"{network}.toml"), episodes, BASELINES, seed)
    evals = evaluations(run_dir)
    return Run(network, seed, last_iteration(run_dir), minutes_of(run_dir), final, best,
               int(m.group(1)) if m else -1, baselines, worst_after_first_improvement(evals),
               [(it, d) for it, d, _g in evals])


def write_report(runs: list[Run], path: str, episodes: int, missing: list[str]) -> None:
    lines = [
        "# Signal-control benchmark",
        "",
        "Made by `scripts/benchmark_signals.py` from the run directories; every number is the mean",
        f"delay (s) over the same {episodes} evaluation episodes (`macrpo eval`, seeds from the scenario's",
        "`run.seed`), lower is better; `worst later` is the worst evaluation during training after the",
        "first one that beat the first evaluation. The networks: `scenarios/benchmark/README.md`.",
        "",
        "| network | seed | iterations | minutes | final | best (iteration) | fixed-time | actuated | max-pressure "
        "| max-wave | worst later | final gridlocks |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in runs:
        b = r.baselines
        cell = [f"{b.get(x, {}).get('mean_delay_s', math.nan):.1f}" for x in BASELINES]
        lines.append(f"| {r.network} | {r.seed} | {r.iterations} | {r.minutes:.0f} | {r.final['mean_delay_s']:.1f} | "
                     f"{r.best['mean_delay_s']:.1f} ({r.best_iteration}) | {' | '.join(cell)} | "
                     f"{r.worst_after_improvement:.1f} | {r.final.get('gridlock', 0.0):.2f} |")
    if missing:
        lines += ["", f"Not trained yet: {', '.join(missing)}."]
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")
    print(f"wrote {path}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    parser.add_argument("--minutes", type=float, default=60.0, help="wall-clock limit of each run")
    parser.add_argument("--only", nargs="+", default=None, help="these networks only")
    parser.add_argument("--episodes", type=int, default=4, help="evaluation episodes of the report")
    parser.add_argument("--runs", default=os.path.join(ROOT, "runs", "benchmark"))
    parser.add_argument("--report", default=os.path.join(ROOT, "reports", "benchmark", "README.md"))
    parser.add_argument("--report-only", action="store_true", help="train nothing; report the runs there are")
    args = parser.parse_args()
    bench_dir = os.path.join(ROOT, "scenarios", "benchmark")
    networks = sorted(f[:-5] for f in os.listdir(bench_dir) if f.endswith(".toml"))
    if args.only:
        unknown = set(args.only) - set(networks)
        if unknown:
            sys.exit(f"--only: no benchmark network {sorted(unknown)} (there are {networks})")
        networks = [n for n in networks if n in args.only]
    runs = []
    missing = []
    for n in networks:
        for seed in args.seeds:
            out = os.path.join(args.runs, f"{n}-seed{seed}")
            if not args.report_only:
                train(os.path.join(bench_dir, f"{n}.toml"), seed, out, args.minutes)
            if os.path.isdir(os.path.join(out, "checkpoints")):
                runs.append(report_run(n, seed, out, args.episodes))
            else:
                missing.append(f"{n} seed {seed}")
    write_report(runs, args.report, args.episodes, missing)


if __name__ == "__main__":
    main()
