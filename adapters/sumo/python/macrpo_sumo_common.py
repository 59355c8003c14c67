"""What the parts of the SUMO adapter share: SUMO's install, its tools run as subprocesses,
libsumo's error messages, the adapter's temp dirs, XML files, and the units and thresholds
every part counts with.

Module order (each imports only those before it, as the env worker runs them): this module,
macrpo_sumo_network, macrpo_sumo_demand, macrpo_sumo_signals, macrpo_sumo_lanes,
macrpo_sumo_observations, macrpo_sumo_rewards, macrpo_sumo_metrics, macrpo_sumo_shield,
macrpo_sumo_collisions, macrpo_sumo_vehicle_observations, macrpo_sumo_vehicles, macrpo_sumo.

Units everywhere: seconds (s), metres (m), metres per second (m/s), vehicles (veh).
"""

from __future__ import annotations

import gzip
import math
import os
import shutil
import subprocess
import sys
import tempfile
import types
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from typing import Any, Final

from macrpo_adapter import ConfigError, ConfigFileError, HookError

Config = Mapping[str, Any]
"""A table of the resolved config (the serde form of the Rust config, every default written)."""

VehicleData = tuple[float, str]
"""A vehicle's (speed m/s, lane id) after a SUMO step (lane "": off the road, teleporting)."""
VehicleMap = dict[str, VehicleData]
"""Every vehicle on the road after a SUMO step, by id."""

# Indices into VehicleData. Per-step vehicle data is read with two getters per vehicle: measured
# on the 2x2 grid (~60 vehicles live), per-vehicle getters cost ~25 % of a bare SUMO step,
# libsumo subscriptions of the same variables ~70 % (on a 1-junction grid with ~42 vehicles live
# too: 9.6k steps/s bare, 6.7k with getters, 5.2k with subscriptions; in libsumo subscriptions
# are the slower path). Acceleration is the speed change over the step (SUMO defines it so),
# which saves a third getter.
SPEED: Final = 0
LANE: Final = 1

HALTING_SPEED = 0.1
"""SUMO's halting threshold (m/s): a vehicle slower than this is halting (queued)."""
VEHICLE_SPACE = 7.5
"""Length (m) one vehicle occupies in a jam (SUMO's default 5 m car + 2.5 m gap)."""
EMERGENCY_MARGIN = 1e-3
"""An acceleration (m/s^2) below -(decel + this) is emergency braking (float noise margin)."""


def _sumo_home() -> str:
    try:
        import sumo  # the eclipse-sumo wheel

        home: str = sumo.SUMO_HOME
        return home
    except ImportError:
        env_home = os.environ.get("SUMO_HOME")
        if not env_home:
            raise RuntimeError("SUMO not found: install eclipse-sumo in the venv or set SUMO_HOME") from None
        return env_home


SUMO_HOME = _sumo_home()
# netconvert/netgenerate/duarouter warn (and skip XML validation) without it.
os.environ.setdefault("SUMO_HOME", SUMO_HOME)


def binary(name: str) -> str:
    """The path of one of SUMO's programs (sumo, netgenerate, netconvert)."""
    path = os.path.join(SUMO_HOME, "bin", name)
    if not os.path.exists(path):
        raise RuntimeError(f"SUMO binary {name} not found at {path}")
    return path


def run_tool(cmd: Sequence[str], field: str, cwd: str) -> subprocess.CompletedProcess[str]:
    """Runs one of SUMO's tools; its failure is a config error naming `field`."""
    env = dict(os.environ, SUMO_HOME=SUMO_HOME)
    proc = subprocess.run(list(cmd), capture_output=True, text=True, env=env, cwd=cwd)
    if proc.returncode != 0:
        tail = " ".join((proc.stderr or proc.stdout).strip().splitlines()[-6:])
        raise ConfigError(field, f"{os.path.basename(cmd[0])} failed: {tail}")
    return proc


def python_tool(script: str) -> list[str]:
    """The command that runs one of SUMO's Python tools (tools/randomTrips.py, ...)."""
    return [sys.executable, os.path.join(SUMO_HOME, "tools", script)]


def steps_of(seconds: float, step: float) -> int:
    """Whole steps in `seconds` (the config's multiples, checked by the trainer)."""
    return round(seconds / step)


def steps_up(seconds: float, step: float) -> int:
    """Whole SUMO steps that cover `seconds` (rounded up)."""
    return math.ceil(seconds / step - 1e-9)


def sumo_seed(seed: int) -> int:
    """The low 32 bits of a 64-bit seed as SUMO's --seed (a signed 32-bit int: 2^31.. map to
    negatives, two's complement, so every 32-bit value stays distinct)."""
    s = int(seed) & 0xFFFFFFFF
    return s - (1 << 32) if s >= (1 << 31) else s


def fmt(x: float) -> str:
    """Seconds for a SUMO option or attribute: `60`, `0.5`."""
    x = float(x)
    return str(int(x)) if x.is_integer() and abs(x) < 1e15 else repr(x)


def user_options(args: Sequence[str]) -> set[str]:
    """Option names in a SUMO argument list (`--foo`, `-b`), to avoid setting them twice (SUMO
    rejects a repeated option)."""
    return {a.split("=", 1)[0] for a in args if a.startswith("-")}


class Stderr:
    """Captures what libsumo (C++) writes to fd 2 during a call, and passes it on afterwards.
    libsumo's exceptions say "Process Error"; SUMO's real message is on stderr."""

    text: str = ""

    def __enter__(self) -> Stderr:
        sys.stderr.flush()
        self._saved = os.dup(2)
        self._file = tempfile.TemporaryFile()
        os.dup2(self._file.fileno(), 2)
        self.text = ""
        return self

    def __exit__(self, *exc: object) -> None:
        os.dup2(self._saved, 2)
        os.close(self._saved)
        self._file.seek(0)
        data = self._file.read()
        self._file.close()
        if data:
            os.write(2, data)
        self.text = data.decode(errors="replace")


def sumo_message(text: str, exc: BaseException | str) -> str:
    """SUMO's error lines (without its "Quitting" noise), else the exception's text."""
    lines = [ln.strip() for ln in text.splitlines()
             if ln.strip() and not ln.startswith("Quitting") and not ln.strip().startswith("Warning")]
    msg = " ".join(ln[len("Error: "):] if ln.startswith("Error: ") else ln for ln in lines)
    return msg or str(exc)


TEMP_PREFIX = "macrpo-sumo-"


def make_temp_dir() -> str:
    """A temp dir for this process's generated network and demand, named by its pid; the temp
    dirs of adapters whose process is gone are removed first (a worker killed with SIGKILL, e.g.
    by the trainer's watchdog, never runs its cleanup)."""
    root = tempfile.gettempdir()
    for name in os.listdir(root):
        if not name.startswith(TEMP_PREFIX):
            continue
        pid = name[len(TEMP_PREFIX):].split("-", 1)[0]
        if not pid.isdigit() or int(pid) == os.getpid():
            continue
        try:
            os.kill(int(pid), 0)
        except ProcessLookupError:
            shutil.rmtree(os.path.join(root, name), ignore_errors=True)
        except PermissionError:
            pass  # another user's live process
    return tempfile.mkdtemp(prefix=f"{TEMP_PREFIX}{os.getpid()}-")


def read_xml(path: str, field: str) -> ET.Element:
    """The root of a SUMO XML file, gzipped (`.gz`, which SUMO reads too) or not; a file that
    cannot be read or parsed is an error naming `field`."""
    try:
        if str(path).endswith(".gz"):
            with gzip.open(path, "rb") as f:
                return ET.parse(f).getroot()
        return ET.parse(path).getroot()
    except ET.ParseError as e:
        raise ConfigError(field, f"{path} is not valid XML: {e}") from None
    except OSError as e:
        raise ConfigFileError(field, f"{path} cannot be read: {e.strerror or e}") from None


def freeze(value: Any) -> Any:
    """Nested dicts -> read-only MappingProxyType views (the state hooks receive)."""
    if isinstance(value, dict):
        return types.MappingProxyType({k: freeze(v) for k, v in value.items()})
    return value


def resolve(value: float | str, params: Mapping[str, float]) -> float:
    """A number-or-parameter field (the trainer checked that a name is a parameter): a number,
    or the parameter's draw of this episode."""
    if isinstance(value, str):
        return float(params[value])
    return float(value)


def per_signal(result: Any, field: str, value: str) -> Mapping[str, Any]:
    """A signal hook's result, which must be a dict {traffic light id: `value`}; anything else is
    a HookError naming the hook's field and what it returned."""
    if not isinstance(result, Mapping):
        shown = repr(result)
        shown = shown if len(shown) <= 60 else shown[:57] + "..."
        raise HookError(f"{field}: returned a {type(result).__name__} ({shown}), not a dict "
                        f"{{traffic light id: {value}}}")
    return result
