#!/usr/bin/env bash
# Does the update keep its speed as the networks train? (Kept, the subnormal floats of trained
# weights can make a navigation update 2.5x slower than a fresh one; the trainer flushes them
# to zero.) Trains a scenario from scratch in a temporary directory and prints the median
# update time of its first and last 5 iterations, their ratio, and the subnormal census of its
# last checkpoint (counted with subnormals kept, so it shows what flushing them saves). A
# benchmark, not a test: nothing asserts a time.
#
#   scripts/bench-trained.sh                                 # the quick scenario, 150 iterations (~1 min)
#   ITERATIONS=60 scripts/bench-trained.sh scenarios/navigation-paper.toml   # the paper's sizes (~20 min)
#   KEEP_SUBNORMALS=1 scripts/bench-trained.sh               # also a second run with subnormals kept
#
# Further arguments go to `macrpo train` (e.g. --set algorithm.epochs=10). Run it on a quiet
# machine: the ratio is only as good as the machine's steadiness over the run.
set -euo pipefail
scenario=""
if [[ "${1:-}" == *.toml ]]; then
  scenario="$(realpath "$1")"
  shift
fi
cd "$(dirname "$0")/.."
scenario="${scenario:-scenarios/navigation-quick.toml}"
iterations="${ITERATIONS:-150}"
if (( iterations < 2 )); then
  echo "ITERATIONS must be at least 2 (a start and an end to compare)" >&2
  exit 2
fi
cargo build --release --locked -q -p macrpo
out="$(mktemp -d)"
trap 'rm -rf "$out"' EXIT
modes=(0)
[[ "${KEEP_SUBNORMALS:-0}" == 1 ]] && modes+=(1)
for keep in "${modes[@]}"; do
  name=$([[ $keep == 1 ]] && echo kept || echo flushed)
  echo "training $scenario for $iterations iterations, subnormals $name"
  MACRPO_KEEP_SUBNORMALS=$keep target/release/macrpo train "$scenario" --out "$out/$name" \
    --set run.iterations="$iterations" "$@" > "$out/$name.log" 2>&1 || { cat "$out/$name.log"; exit 1; }
  python3 - "$out/$name/metrics.csv" "$name" <<'PY'
import csv, statistics, sys
rows = list(csv.DictReader(open(sys.argv[1])))
u = [float(r["update_s"]) for r in rows]
k = min(5, len(u) // 2)
start, end = statistics.median(u[:k]), statistics.median(u[-k:])
print(f"subnormals {sys.argv[2]}: update {start:.3f} s at iterations 1-{k}, {end:.3f} s at {len(u) - k + 1}-{len(u)}: "
      f"end/start {end / start:.2f} (eval_mean {float(rows[0]['eval_mean']):.1f} -> {float(rows[-1]['eval_mean']):.1f})")
print("update_s by iteration: " + " ".join(f"{x:.2f}" for x in u))
PY
  MACRPO_KEEP_SUBNORMALS=1 target/release/macrpo bench --from "$out/$name" --subnormals | sed -n '/minibatch/,$p'
done
