#!/usr/bin/env bash
# Builds the release binary and trains the paper's cooperative navigation (no Python needed).
# Extra arguments go to `macrpo train`, e.g. --set run.iterations=20.
set -euo pipefail
cd "$(dirname "$0")/.."
exec cargo run --release --locked -q -p macrpo -- train scenarios/navigation.toml "$@"
