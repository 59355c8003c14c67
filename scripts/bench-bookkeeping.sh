#!/usr/bin/env bash
# What a run's own files cost per iteration, beside its learning: copies a run directory (its
# checkpoints, metrics and records as long as they have grown), resumes the copy for N more
# iterations, and prints the wall-clock time against the iterations' own compute (the sum of
# metrics.csv's rollout_s, advantage_s, update_s and eval_s). The difference is the checkpoint,
# its read-back, the synced CSV rows, metrics.mcap and the best checkpoint: what grows with a
# run of many short iterations (BENCHMARKS.md, "Run bookkeeping"). A benchmark, not a
# test. The original run is not touched.
#
#   scripts/bench-bookkeeping.sh RUN_DIR [N]        # N iterations past the run's last (default 60)
#   MACRPO=/path/to/macrpo scripts/bench-bookkeeping.sh RUN_DIR    # another binary, to compare
set -euo pipefail
run="${1:?usage: scripts/bench-bookkeeping.sh RUN_DIR [N]}"
n="${2:-60}"
run="$(realpath "$run")"
cd "$(dirname "$0")/.."
if [[ -z "${MACRPO:-}" ]]; then
  cargo build --release --locked -q -p macrpo
  MACRPO=target/release/macrpo
fi
[[ -f "$run/metrics.csv" ]] || { echo "$run has no metrics.csv: not a run directory" >&2; exit 2; }
last=$(tail -n 1 "$run/metrics.csv" | cut -d, -f1)
[[ "$last" =~ ^[0-9]+$ ]] || { echo "$run/metrics.csv: its last row has no iteration" >&2; exit 2; }
copy="$(mktemp -d)"
trap 'rm -rf "$copy"' EXIT
cp -r "$run" "$copy/run"
start=$(date +%s.%N)
"$MACRPO" train --resume "$copy/run" --set "run.iterations=$((last + n))" >"$copy/log" 2>&1 \
  || { cat "$copy/log" >&2; exit 1; }
end=$(date +%s.%N)
awk -F, -v last="$last" -v start="$start" -v end="$end" '
  NR == 1 { for (i = 1; i <= NF; i++) c[$i] = i; next }
  $1 > last { k++; s += $c["rollout_s"] + $c["advantage_s"] + $c["update_s"] + $c["eval_s"] }
  END {
    w = end - start
    printf "%d iterations after iteration %d: wall %.1f s, compute %.1f s, wall / compute %.2f, bookkeeping %.0f ms an iteration\n",
      k, last, w, s, w / s, (w - s) / k * 1000
  }' "$copy/run/metrics.csv"
