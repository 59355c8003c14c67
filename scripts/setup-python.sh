#!/usr/bin/env bash
# Creates .venv in the repository and installs python/requirements.lock into it (the Python
# simulators: PettingZoo, MPE, highway-env, SUMO; and the recording tests' readers), and checks
# the system libraries SUMO needs. Idempotent: when the venv already holds this exact lock it
# returns at once. Training on native envs needs none of this.
#
# --ray also installs python/requirements-ray.lock (Ray, for [run.cluster]: docs/cluster.md).
set -euo pipefail
cd "$(dirname "$0")/.."
lock=python/requirements.lock
locks=("$lock")
for arg in "$@"; do
  case "$arg" in
    --ray) locks+=(python/requirements-ray.lock) ;;
    *) echo "usage: scripts/setup-python.sh [--ray]" >&2; exit 2 ;;
  esac
done
venv=.venv
python="${PYTHON:-python3}"
command -v "$python" >/dev/null || { echo "setup-python: $python not found; install Python 3.11 or newer (Debian: apt install python3 python3-venv)" >&2; exit 1; }
"$python" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else 1)' \
  || { echo "setup-python: $("$python" --version 2>&1) is too old; Python 3.11 or newer is needed (the lock pins numpy 2.4, which needs it)" >&2; exit 1; }
# SUMO (eclipse-sumo's binaries and libsumo) needs these X and GL libraries even headless.
# The cache is read once: `ldconfig -p | grep -q` under pipefail fails when grep quits at its first
# match and ldconfig dies of the closed pipe, and then reported present libraries as missing.
cache="$(ldconfig -p 2>/dev/null || true)"
missing=()
for lib in libX11.so.6 libXext.so.6 libXrender.so.1 libGL.so.1; do
  grep -qF "$lib" <<<"$cache" || missing+=("$lib")
done
if (( ${#missing[@]} )); then
  echo "setup-python: warning: SUMO needs ${missing[*]}, not found; install them (Debian: apt install libx11-6 libxext6 libxrender1 libgl1). Other envs work without." >&2
fi
want="$(cat "${locks[@]}" | sha256sum | cut -d' ' -f1)"
if [[ -x "$venv/bin/python" && -f "$venv/.lock-sha256" && "$(cat "$venv/.lock-sha256")" == "$want" ]]; then
  exit 0
fi
if [[ ! -x "$venv/bin/python" ]]; then
  "$python" -m venv "$venv" || { echo "setup-python: could not create $venv (Debian: apt install python3-venv)" >&2; exit 1; }
fi
requirements=()
for l in "${locks[@]}"; do requirements+=(-r "$l"); done
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check "${requirements[@]}" \
  || { echo "setup-python: installing ${locks[*]} into $venv failed (is PyPI reachable?)" >&2; exit 1; }
echo "$want" > "$venv/.lock-sha256"
echo "setup-python: $venv ready ($("$venv/bin/python" --version))"
