#!/usr/bin/env bash
# Builds the release binary and trains a scenario: the paper's cooperative navigation by
# default (no Python needed). A first argument ending in .toml picks another scenario; for a
# simulator hosted by the env workers (`macrpo scenario needs` says `env-worker`: PettingZoo,
# SUMO, highway-env, e.g. scenarios/multiwalker.toml, scenarios/sumo-grid2x2.toml) this also
# sets up .venv and builds the env worker. Further arguments go to `macrpo train`, e.g.
# --set run.iterations=20.
set -euo pipefail
cd "$(dirname "$0")/.."
scenario=scenarios/navigation.toml
if [[ "${1:-}" == *.toml ]]; then
  scenario=$1
  shift
fi
cargo build --release --locked -q -p macrpo
# A scenario that does not parse is left to `train`, which says where it is wrong.
if target/release/macrpo scenario needs "$scenario" 2>/dev/null | grep -qx env-worker; then
  scripts/setup-python.sh
  cargo build --release --locked -q -p macrpo-env-worker
fi
exec target/release/macrpo train "$scenario" "$@"
