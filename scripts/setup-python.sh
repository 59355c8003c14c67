#!/usr/bin/env bash
# Creates .venv in the repository and installs python/requirements.lock into it. Idempotent:
# when the venv already holds this exact lock it returns at once. Training on native envs needs
# none of this; the tests that read recordings back with Python do.
set -euo pipefail
cd "$(dirname "$0")/.."
lock=python/requirements.lock
venv=.venv
python="${PYTHON:-python3}"
command -v "$python" >/dev/null || { echo "setup-python: $python not found; install Python 3.10 or newer (Debian: apt install python3 python3-venv)" >&2; exit 1; }
"$python" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 10) else 1)' \
  || { echo "setup-python: $("$python" --version 2>&1) is too old; Python 3.10 or newer is needed" >&2; exit 1; }
want="$(sha256sum "$lock" | cut -d' ' -f1)"
if [[ -x "$venv/bin/python" && -f "$venv/.lock-sha256" && "$(cat "$venv/.lock-sha256")" == "$want" ]]; then
  exit 0
fi
if [[ ! -x "$venv/bin/python" ]]; then
  "$python" -m venv "$venv" || { echo "setup-python: could not create $venv (Debian: apt install python3-venv)" >&2; exit 1; }
fi
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r "$lock" \
  || { echo "setup-python: installing $lock into $venv failed (is PyPI reachable?)" >&2; exit 1; }
echo "$want" > "$venv/.lock-sha256"
echo "setup-python: $venv ready ($("$venv/bin/python" --version))"
