#!/usr/bin/env bash
# The long fuzzing run of the scenario parser (whole files, and the [env.sumo] and [env.highway]
# tables alone) and the checkpoint loader (tests/fuzz.rs): CASES mutated inputs each (default
# 20,000; the test suite runs 2,000). Prints how many were errors;
# a panic or an error that names no file part fails with the minimal input.
set -euo pipefail
cd "$(dirname "$0")/.."
MACRPO_FUZZ_CASES="${1:-20000}" cargo test --locked -p macrpo-tests --test fuzz -- --nocapture --test-threads 2
