#!/usr/bin/env bash
# Builds the release binary and trains the paper's cooperative navigation (no Python needed).
# Extra arguments go to `macrpo train`, e.g. --set run.iterations=20.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --locked -p macrpo
exec target/release/macrpo train scenarios/navigation.toml "$@"
