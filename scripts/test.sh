#!/usr/bin/env bash
# Sets up the Python test venv (.venv, from python/requirements.lock; fast when already done),
# builds everything and runs every check and test: formatting, clippy, unit and integration
# tests (the learning test trains MACRPO for a few seconds; the recording tests read MCAP files
# back with Python's `mcap` and `foxglove-sdk`).
set -euo pipefail
cd "$(dirname "$0")/.."
command -v cargo >/dev/null || { echo "cargo not found: install Rust (https://rustup.rs)" >&2; exit 1; }
scripts/setup-python.sh
cargo fmt --all -- --check
cargo clippy --workspace --all-targets --locked -- -D warnings
# The Python env tests start the env worker binary (target/debug/macrpo-env-worker), which
# `cargo test` alone does not build.
cargo build --workspace --locked
log=$(mktemp)
trap 'rm -f "$log"' EXIT
cargo test --workspace --locked 2>&1 | tee "$log"
# One closing line over all test binaries (cargo prints one per binary).
awk '/^test result:/ { p += $4; f += $6; s += $8 } END { printf "%d passed, %d failed, %d skipped\n", p, f, s }' "$log"
