#!/usr/bin/env bash
# The learner's minibatch update against PyTorch, same machine, same run: the three cases of
# scripts/torch_reference.py (fixed; not tuned here) and ours (`macrpo bench --torch-cases`),
# at 1 and 2 threads, with the ratio of the two best thread settings. The two alternate for
# ROUNDS rounds (default 3) and each case keeps its best median over the rounds: this VM's cores
# change speed from one minute to the next, and alternating gives both sides the same luck.
# The summary also gives what 2x asks (half of torch's best) and each case's floor: its matrix
# products (`gflops` counts them) timed at this CPU's FMA peak on the most threads, which no
# kernel goes below (BENCHMARKS.md, "How far 2x is").
#
#   scripts/bench-vs-torch.sh            # torch from $TORCH_PYTHON, else ../torch-venv, else python3
#   TORCH_PYTHON=/path/to/python scripts/bench-vs-torch.sh
#   TORCH_REFERENCE=/path/to/reference.py scripts/bench-vs-torch.sh   # another reference script
#   FROM=runs/navigation-... scripts/bench-vs-torch.sh   # on trained weights (below)
#
# FROM (a run directory of scenarios/navigation.toml or navigation-paper.toml, or a checkpoint) compares on
# trained weights: ours with `bench --torch-cases --from`, PyTorch with
# scripts/torch_from_checkpoint.py, which loads the same weights and Adam state into the
# reference's navigation case (its maths unchanged) and times it with subnormals kept and
# flushed (torch.set_flush_denormal); only that case has a navigation checkpoint's shapes.
#
# torch is not a project dependency (not in python/requirements.lock or .venv). Install it in a
# separate venv, for example beside the checkout:
#   python3 -m venv ../torch-venv && ../torch-venv/bin/pip install torch
# Without torch the script says so, with that command, and prints our numbers alone.
set -euo pipefail
# FROM and TORCH_REFERENCE may be relative to where the script was started.
[[ -n "${FROM:-}" ]] && FROM="$(realpath "$FROM")"
[[ -n "${TORCH_REFERENCE:-}" ]] && TORCH_REFERENCE="$(realpath "$TORCH_REFERENCE")"
cd "$(dirname "$0")/.."
threads="${THREADS:-1,2}"
reference="${TORCH_REFERENCE:-scripts/torch_reference.py}"
python="${TORCH_PYTHON:-}"
if [[ -z "$python" ]]; then
  for p in ../torch-venv/bin/python .torch-venv/bin/python python3; do
    if command -v "$p" >/dev/null 2>&1 && "$p" -c 'import torch' >/dev/null 2>&1; then python="$p"; break; fi
  done
fi
rounds="${ROUNDS:-3}"
cargo build --release --locked -q -p macrpo
have_torch=1
if [[ ! -f "$reference" ]]; then
  echo "$reference missing (TORCH_REFERENCE names the reference script): our numbers only."
  have_torch=0
elif [[ -z "$python" ]] || ! "$python" -c 'import torch' >/dev/null 2>&1; then
  echo "torch not found${python:+ by $python}: our numbers only. torch is not a project dependency; install it in a"
  echo "separate venv, which this script then finds by itself:"
  echo "  python3 -m venv ../torch-venv && ../torch-venv/bin/pip install torch"
  echo "(a venv elsewhere: TORCH_PYTHON=/path/to/venv/bin/python scripts/bench-vs-torch.sh)"
  have_torch=0
fi
ours=""
theirs=""
for ((r = 1; r <= rounds; r++)); do
  echo "round $r of $rounds"
  out="$(target/release/macrpo bench --torch-cases --threads "$threads" ${FROM:+--from "$FROM"})"
  echo "$out"
  ours+="$out"$'\n'
  if [[ $have_torch == 1 ]]; then
    if [[ -n "${FROM:-}" ]]; then
      out="$("$python" scripts/torch_from_checkpoint.py "$FROM" --reference "$reference" --threads "$threads")"
    else
      out="$("$python" "$reference" --threads "$threads")"
    fi
    echo "$out"
    theirs+="$out"$'\n'
  fi
done
[[ $have_torch == 1 ]] || exit 0
python3 - "$ours" "$theirs" <<'PY'
import re, sys
def pick(text, field, better):
    # Per case, the (threads, value) of `field` that `better` prefers among the rounds' lines.
    out = {}
    for line in text.splitlines():
        m = re.search(r" (\S+) threads=(\d+) .*?" + field + r"=([\d.]+)", line)
        if m:
            name, th, value = m.group(1), int(m.group(2)), float(m.group(3))
            if name not in out or better((th, value), out[name]):
                out[name] = (th, value)
    return out
fastest = lambda a, b: a[1] < b[1]
ours, theirs = pick(sys.argv[1], "median_ms", fastest), pick(sys.argv[2], "median_ms", fastest)
# Each case's products at the FMA peak on the most threads, at the fastest round's peak: no
# kernel goes below it.
floor = pick(sys.argv[1], "products_at_peak_ms", lambda a, b: (a[0], -a[1]) > (b[0], -b[1]))
print(f"best of the rounds, each side's best thread count" + (" (and torch's best flush_denormal)" if "flush_denormal" in sys.argv[2] else "") + ":")
print(f"{'case':28} {'macrpo best':>16} {'torch best':>16} {'speed-up':>9} {'2x needs':>10} {'products at FMA peak':>22}")
for name, (th, ms) in ours.items():
    if name in theirs:
        tth, tms = theirs[name]
        fl = f"{floor[name][1]:9.2f} ms ({floor[name][0]}t)" if name in floor else ""
        print(f"{name:28} {ms:9.2f} ms ({th}t) {tms:9.2f} ms ({tth}t) {tms / ms:8.2f}x {tms / 2:7.2f} ms {fl:>22}")
PY
