#!/usr/bin/env bash
# Regenerates reports/ablations/ from nothing: the paper's navigation ablation grid (the five
# variants at beta 0 and 1, SEEDS seeds each) with `macrpo ablate`, then the beta sweep of
# LSTM-ICF (0, 0.25, 0.5, 0.75, 1) in both delta forms, each with the paper's return target
# (eq. 3 bootstrapped from eq. 4's weighted values) and with `discounted-own` (bootstrapped
# from the agent's own value), and writes README.md with the tables,
# the curves, the exact settings, the versions and the machine. The discussion
# (reports/ablations/discussion.md) is written by hand and kept.
#
#   scripts/report-ablations.sh                 # 3 seeds, 100 iterations per run
#   SEEDS=10 ITERATIONS=300 scripts/report-ablations.sh
#   SWEEP=0 scripts/report-ablations.sh         # the grid only
#   JOBS=1 scripts/report-ablations.sh          # one run at a time (each with both cores)
#
# Resumable: `macrpo ablate` skips finished runs and resumes stopped ones, so running this again
# (same SEEDS and ITERATIONS) continues a stopped report where it stopped; with every run
# finished it only rewrites the report.
#
# The budget: navigation-quick.toml (hidden 64, 20 envs x 250 steps, 4 epochs) with the paper's
# observation plus the agent's own landmark listed first (as navigation.toml ships), because the
# paper-sized grid (24 runs of about 35 s an iteration here) does not fit a working day on 2 cores.
set -euo pipefail
cd "$(dirname "$0")/.."
seeds=${SEEDS:-3}
iterations=${ITERATIONS:-100}
sweep=${SWEEP:-1}
jobs=${JOBS:-0} # runs at once (0: one per core); a resumed report needs the first one's
out=reports/ablations
mkdir -p "$out"
cargo build --release --locked -q -p macrpo
macrpo=target/release/macrpo
scenario=scenarios/navigation-quick.toml
sets=(--set env.navigation.observe_agent_id=false --set env.navigation.own_landmark_first=true
  --set "run.iterations=$iterations")

grid=runs/report-ablations-grid
"$macrpo" ablate "$scenario" --variants ff-nic,ff-ica,lstm-nic,lstm-ica,lstm-icf --betas 0,1 \
  --seeds "$seeds" --jobs "$jobs" "${sets[@]}" --out "$grid"
cp "$grid/results.md" "$out/grid.md"
cp "$grid/results.csv" "$out/grid.csv"
cp "$grid/curves.png" "$out/grid-curves.png"
# The same grid with the consistent forms of eq. 6 and eq. 3 (normalised delta, returns
# bootstrapped from each agent's own value), which differ from the paper's only at beta < 1.
consistent=(--set 'algorithm.delta_form="normalised"' --set 'algorithm.return_target="discounted-own"')
grid2=runs/report-ablations-grid-consistent
"$macrpo" ablate "$scenario" --variants ff-nic,ff-ica,lstm-nic,lstm-ica,lstm-icf --betas 0,1 \
  --seeds "$seeds" --jobs "$jobs" "${sets[@]}" "${consistent[@]}" --out "$grid2"
cp "$grid2/results.md" "$out/grid-consistent.md"
cp "$grid2/results.csv" "$out/grid-consistent.csv"
cp "$grid2/curves.png" "$out/grid-consistent-curves.png"
# The sweeps: name, delta form, return target.
sweeps=("paper paper discounted" "normalised normalised discounted" "paper-own paper discounted-own"
  "normalised-own normalised discounted-own")
if [[ $sweep == 1 ]]; then
  for row in "${sweeps[@]}"; do
    read -r name form target <<<"$row"
    "$macrpo" ablate "$scenario" --variants lstm-icf --betas 0,0.25,0.5,0.75,1 --seeds "$seeds" \
      --jobs "$jobs" "${sets[@]}" --set "algorithm.delta_form=\"$form\"" \
      $([[ $target == discounted ]] || echo --set "algorithm.return_target=\"$target\"") \
      --out "runs/report-ablations-beta-$name"
    cp "runs/report-ablations-beta-$name/results.md" "$out/beta-$name.md"
    cp "runs/report-ablations-beta-$name/results.csv" "$out/beta-$name.csv"
    cp "runs/report-ablations-beta-$name/curves.png" "$out/beta-$name-curves.png"
  done
fi
# The resolved scenario of one run (every default written out; the variant, beta and seed vary).
cp "$grid/lstm-icf-beta1-seed1/scenario.toml" "$out/scenario.toml"

{
  echo "# Ablations on cooperative navigation: the report"
  echo
  echo "Regenerate from nothing: \`SEEDS=$seeds ITERATIONS=$iterations SWEEP=$sweep JOBS=$jobs scripts/report-ablations.sh\`"
  echo "(\`scripts/report.sh ablations\` runs the same script)."
  echo "Every run: \`$scenario\` with \`${sets[*]}\` (\`scenario.toml\` here), one"
  echo "evaluation of 100 episodes (argmax actions) after each iteration. Files: \`grid.md\`/\`grid.csv\`"
  echo "and \`grid-curves.png\` (five variants x beta 0 and 1)."
  if [[ $sweep == 1 ]]; then
    echo "\`beta-paper.*\` and \`beta-normalised.*\`: LSTM-ICF's beta sweep with the paper's eq. 6 and"
    echo "with \`algorithm.delta_form = \"normalised\"\`; \`beta-paper-own.*\` and \`beta-normalised-own.*\`:"
    echo "the same with \`algorithm.return_target = \"discounted-own\"\` (eq. 3 bootstrapped from the"
    echo "agent's own value instead of eq. 4's weighted mean of all agents' values)."
  fi
  echo "The NIC variants ignore beta and run once. Compute time is per run, $jobs at a time (0: one"
  echo "per core)."
  echo
  echo "## The grid"
  echo
  sed 1d "$out/grid.md"
  echo
  echo "![the grid's evaluation curves, mean over seeds with a one-std band](grid-curves.png)"
  echo
  echo "## The grid with the consistent eq. 6 and eq. 3"
  echo
  echo "\`${consistent[*]}\` added to every run (\`grid-consistent.*\`)."
  echo
  sed 1d "$out/grid-consistent.md"
  echo
  echo "![the consistent grid's evaluation curves](grid-consistent-curves.png)"
  if [[ $sweep == 1 ]]; then
    for row in "${sweeps[@]}"; do
      read -r name form target <<<"$row"
      echo
      echo "## Beta sweep, $form delta, return target $target"
      echo
      sed 1d "$out/beta-$name.md"
      echo
      echo "![beta sweep, $form delta, $target returns](beta-$name-curves.png)"
    done
  fi
  echo
  scripts/report-versions.sh "$out"
} >"$out/README.md"
echo "wrote $out/README.md"
