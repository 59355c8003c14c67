#!/usr/bin/env bash
# Builds the release binary and trains a scenario: the paper's cooperative navigation by
# default (no Python needed). A first argument ending in .toml picks another scenario; for a
# simulator hosted by the env workers (kind = "pettingzoo", "sumo" or "highway", e.g.
# scenarios/multiwalker.toml, scenarios/sumo-grid2x2.toml) this also sets up .venv and builds
# the env worker. Further arguments go to `macrpo train`, e.g. --set run.iterations=20.
set -euo pipefail
cd "$(dirname "$0")/.."
scenario=scenarios/navigation.toml
if [[ "${1:-}" == *.toml ]]; then
  scenario=$1
  shift
fi
if grep -qE '^kind *= *"(pettingzoo|sumo|highway)"' "$scenario"; then
  scripts/setup-python.sh
  cargo build --release --locked -q -p macrpo-env-worker
fi
exec cargo run --release --locked -q -p macrpo -- train "$scenario" "$@"
