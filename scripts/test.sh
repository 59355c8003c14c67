#!/usr/bin/env bash
# Sets up the Python test venv (.venv, from python/requirements.lock; fast when already done),
# builds everything and runs every check and test: formatting, clippy, ruff and mypy (the Python
# code; settings in pyproject.toml), the Rust unit and integration tests (the learning test
# trains MACRPO for a few seconds; the recording tests read MCAP files back with Python's `mcap`
# and `foxglove-sdk`) and the Python tests (pytest: the adapters against their simulators, the
# worker's contract). Then the tests whose numbers go through the
# kernels' vector passes run again under every other instruction set this CPU runs
# (MACRPO_ISA=avx2, portable, ...; see core/src/fused/isa.rs), so one machine checks each path.
set -euo pipefail
cd "$(dirname "$0")/.."
command -v cargo >/dev/null || { echo "cargo not found: install Rust (https://rustup.rs)" >&2; exit 1; }
scripts/setup-python.sh --ray
cargo fmt --all -- --check
cargo clippy --workspace --all-targets --locked -- -D warnings
.venv/bin/ruff check --no-cache .
.venv/bin/mypy --no-incremental
# The Python env tests start the env worker binary (target/debug/macrpo-env-worker), which
# `cargo test` alone does not build.
cargo build --workspace --locked
log=$(mktemp)
isa_log=$(mktemp)
py_log=$(mktemp)
trap 'rm -f "$log" "$isa_log" "$py_log"' EXIT
# `test result:` lines of a log: passed, failed and skipped summed over its test binaries.
count() { awk '/^test result:/ { p += $4; f += $6; s += $8 } END { printf "%d passed, %d failed, %d skipped\n", p, f, s }' "$1"; }

# The ISA-dependent tests: the core's (kernels, fused against stock candle, the PyTorch
# fixture, finite differences, the learner) and a short learning run.
isa_tests() {
  cargo test --locked -p macrpo-core && cargo test --locked -p macrpo-tests --test learning
}

isas=$(target/debug/macrpo doctor --isas)
widest=$(head -n 1 <<<"$isas")
echo "instruction sets this CPU runs: $(tr '\n' ' ' <<<"$isas")(the full run takes $widest)"
status=0
cargo test --workspace --locked 2>&1 | tee "$log" || status=1
summary="$(count "$log")"
echo "== the Python tests (pytest)"
.venv/bin/python -m pytest -q -p no:cacheprovider 2>&1 | tee "$py_log" || status=1
# pytest's last line, e.g. `90 passed, 2 skipped in 31.2s`, as `passed, failed, skipped`.
py_count() {
  tail -n 1 "$1" | awk '{ for (i = 2; i <= NF; i++) { n = $(i - 1) + 0; w = $i; sub(/[,]$/, "", w)
      if (w == "passed") p += n; else if (w == "failed" || w == "error" || w == "errors") f += n; else if (w == "skipped") s += n } }
    END { printf "%d passed, %d failed, %d skipped\n", p, f, s }'
}
py_summary="$(py_count "$py_log")"
per_isa="$widest: the full run, $summary"
for isa in $(tail -n +2 <<<"$isas"); do
  echo "== the ISA-dependent tests with MACRPO_ISA=$isa"
  : >"$isa_log"
  MACRPO_ISA=$isa isa_tests 2>&1 | tee "$isa_log" || status=1
  cat "$isa_log" >>"$log"
  per_isa+="; $isa: $(count "$isa_log")"
done
echo "per instruction set: $per_isa"
echo "Python tests (pytest): $py_summary"
# One closing line over every Rust test binary and instruction set (cargo prints one per
# binary) and the Python tests.
rust_total="$(count "$log")"
echo "$rust_total $py_summary" | awk '{ printf "%d passed, %d failed, %d skipped (Rust %d passed, Python %d passed)\n", $1 + $7, $3 + $9, $5 + $11, $1, $7 }'
[[ $status -eq 0 ]] || { echo "tests failed (full run: $summary; Python: $py_summary)" >&2; exit 1; }
