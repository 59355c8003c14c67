#!/usr/bin/env bash
# Regenerates a benchmark's report in reports/<benchmark>/ from nothing: builds the release
# binary, trains the shipped scenario for a wall-clock budget, evaluates the newest and the best
# checkpoint (100 episodes each, beside a uniformly random policy and the env's own controllers
# on the same episodes; navigation also over 2000 of the evaluation's episodes), plots
# the evaluation curve and writes README.md with the table, the exact scenario, package versions,
# the machine and the budget. The discussion (reports/<benchmark>/discussion.md) is written by
# hand and kept; the script puts it into the README under the numbers.
#
#   scripts/report.sh navigation            # 60 minutes
#   scripts/report.sh unprotected-left      # 90 minutes
#   scripts/report.sh multiwalker           # 90 minutes (sets up .venv for PettingZoo)
#   MINUTES=30 scripts/report.sh navigation # another budget
#   RUN=runs/report-navigation scripts/report.sh navigation   # report an existing run: no training
#   scripts/report.sh ablations             # the ablation grid and beta sweep (scripts/report-ablations.sh)
#
# Nothing else should run on the machine while it trains: the budget is wall-clock time.
set -euo pipefail
cd "$(dirname "$0")/.."
bench=${1:?usage: scripts/report.sh navigation|unprotected-left|multiwalker|ablations}
[[ $bench == ablations ]] && exec scripts/report-ablations.sh
scenario=scenarios/$bench.toml
[[ -f $scenario ]] || { echo "no scenario $scenario" >&2; exit 2; }
# The env's own controllers played beside the policy (`macrpo eval --baseline`), and how many
# episodes the wider evaluation plays (0: none).
case $bench in
  navigation) minutes=${MINUTES:-60}; baselines=(--baseline planner --baseline avoiding-planner); wide=${WIDE_EPISODES:-2000} ;;
  *) minutes=${MINUTES:-90}; baselines=(); wide=0 ;;
esac
episodes=${EPISODES:-100}
out=reports/$bench
mkdir -p "$out"
cargo build --release --locked -q -p macrpo
macrpo=target/release/macrpo
if "$macrpo" scenario needs "$scenario" 2>/dev/null | grep -qx env-worker; then
  scripts/setup-python.sh
  cargo build --release --locked -q -p macrpo-env-worker
fi

run=${RUN:-}
if [[ -z $run ]]; then
  run=runs/report-$bench
  if [[ -e $run ]]; then
    echo "$run exists: move it away, or report it with RUN=$run" >&2
    exit 2
  fi
  started=$(date -u +%Y-%m-%dT%H:%MZ)
  # SIGINT stops the run cleanly after the iteration in progress (its checkpoint is written).
  rc=0
  timeout -s INT "$((minutes * 60))" "$macrpo" train "$scenario" --set run.iterations=100000 --out "$run" || rc=$?
  # 124: the budget ran out (the expected end); 130: the run stopped on that signal itself.
  if [[ $rc -ne 0 && $rc -ne 124 && $rc -ne 130 ]]; then
    echo "training failed (exit $rc)" >&2
    exit "$rc"
  fi
  echo "trained $run for $minutes minutes from $started" >"$out/budget.txt"
fi

cp "$run/scenario.toml" "$out/scenario.toml"
cp "$run/metrics.csv" "$out/metrics.csv"
[[ -f $run/eval_metrics.csv ]] && cp "$run/eval_metrics.csv" "$out/eval_metrics.csv"
# The same env metrics over the training episodes, where the run has them.
train_file=""
if [[ -f $run/train_metrics.csv ]]; then
  cp "$run/train_metrics.csv" "$out/train_metrics.csv"
  train_file=", \`train_metrics.csv\`"
fi
"$macrpo" plot "$run" --out "$out/curve.png"
"$macrpo" eval "$run" --episodes "$episodes" --random-baseline "${baselines[@]}" >"$out/eval-final.txt" 2>&1
if ((wide > 0)); then
  "$macrpo" eval "$run" --episodes "$wide" "${baselines[@]}" >"$out/eval-wide.txt" 2>&1
else
  rm -f "$out/eval-wide.txt"
fi
best=$run/checkpoints/best.safetensors
if [[ -f $best ]]; then
  "$macrpo" eval "$best" --episodes "$episodes" >"$out/eval-best.txt" 2>&1
fi

wide_file="" controllers=""
[[ -f $out/eval-wide.txt ]] && wide_file=', `eval-wide.txt`'
((${#baselines[@]} > 0)) && controllers=" and the env's own controllers (\`${baselines[*]}\`)"

# The learning curve's summary from metrics.csv; its best evaluation is the one
# `checkpoints/best` keeps (with a curriculum, the newest stage's from the end of its ramp on).
summary=$("$macrpo" summary "$run" --markdown)
stages=$(grep -c '^\[\[curriculum\]\]' "$out/scenario.toml" || true)

{
  echo "# $bench: the report"
  echo
  echo "Regenerate from nothing: \`MINUTES=$minutes scripts/report.sh $bench\` (trains \`$scenario\` as shipped;"
  echo "\`RUN=DIR scripts/report.sh $bench\` reports an existing run instead). Files: \`scenario.toml\` (the"
  echo "run's resolved scenario, every default written out), \`metrics.csv\`, \`eval_metrics.csv\`$train_file, \`curve.png\`,"
  echo "\`eval-final.txt\`, \`eval-best.txt\`$wide_file (the evaluations below, in full)."
  echo
  [[ -f $out/budget.txt ]] && { echo "Budget: $(cat "$out/budget.txt")."; echo; }
  echo "## Learning curve (evaluation after each iteration, as the run logged it)"
  echo
  best_of="best evaluation"
  ((stages > 0)) && best_of="best evaluation (newest stage, from its ramp's end)"
  echo "| iterations | env steps | mean of the last 10 evaluations | $best_of | final evaluation | compute minutes |"
  echo "|---|---|---|---|---|---|"
  echo "$summary"
  echo
  echo "Compute minutes: the sum of the iterations' rollout, advantage, update and evaluation times"
  echo "(checkpoint writes and start-up excluded)."
  echo
  echo "![evaluation curve](curve.png)"
  echo
  echo "## Evaluation of the trained weights ($episodes episodes)"
  echo
  echo "The newest checkpoint, with a uniformly random policy$controllers on the same episodes:"
  echo
  echo '```'
  grep -v '^\s*$' "$out/eval-final.txt" | grep -vi 'warning' || true
  echo '```'
  if [[ -f $out/eval-best.txt ]]; then
    echo
    echo "The best checkpoint by evaluation score (\`checkpoints/best.safetensors\`):"
    echo
    echo '```'
    grep -v '^\s*$' "$out/eval-best.txt" | grep -vi 'warning' || true
    echo '```'
  fi
  if [[ -f $out/eval-wide.txt ]]; then
    echo
    echo "The newest checkpoint and the env's controllers over $wide of the evaluation's episodes (the $episodes"
    echo "above and the next ones of each evaluation env): a mean to within about 0.2 (standard error)."
    echo
    echo '```'
    grep -v '^\s*$' "$out/eval-wide.txt" | grep -vi 'warning' || true
    echo '```'
  fi
  echo
  py=
  grep -qE '^kind *= *"pettingzoo"' "$scenario" && py=pettingzoo
  scripts/report-versions.sh "$out" $py
} >"$out/README.md"
echo "wrote $out/README.md"
