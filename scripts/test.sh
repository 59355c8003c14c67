#!/usr/bin/env bash
# Builds everything and runs every check and test: formatting, clippy, unit and integration
# tests (the learning test trains MACRPO for about two minutes). No Python needed.
set -euo pipefail
cd "$(dirname "$0")/.."
command -v cargo >/dev/null || { echo "cargo not found: install Rust (https://rustup.rs)" >&2; exit 1; }
cargo fmt --all -- --check
cargo clippy --workspace --all-targets --locked -- -D warnings
cargo test --workspace --locked
