"""SUMO traffic signals (and, with macrpo_sumo_vehicles, vehicles) as macrpo agents: the Python
half of the SUMO adapter (libsumo).

The env worker execs this module's source as module `macrpo_sumo` (after
`macrpo_sumo_vehicles`, which it imports), builds one `SumoAdapter(cfg)` per process (libsumo
runs one simulation per process) and calls `spec`, `reset`, `step`, `scene` and `close`; it
packs the results into the wire protocol itself. `step` returns `(agents, metrics, ended)`.

Agents: the learning signals first (sorted by id), then the vehicle slots `vehicle_<k>` of
`[env.sumo.vehicles]` (see macrpo_sumo_vehicles). An env step is one signal decision interval,
or with learning vehicles one vehicle action interval, the signals then deciding every
`decision_interval / action_interval`-th step (their mask allows only the green they show or
go to in between).

Units everywhere: seconds (s), metres (m), metres per second (m/s), vehicles (veh).

Time lines:
- the *simulation clock* is SUMO's time (s), starting at the run's begin time (0 unless a
  sumocfg or `--begin` says otherwise);
- *agent time* (s) starts after the warm-up: agent time 0 = begin + `simulation.warmup`; the
  episode is truncated when agent time reaches `simulation.horizon`;
- flow `begin`/`end` are on the simulation clock (they include the warm-up).

Signal control (control = "agents" / "max-pressure"): the adapter shows states with
`trafficlight.setRedYellowGreenState`. Why not an own program logic: the states to show depend on
the action (which green follows which) and on the durations we insert, so a program would have
to be rebuilt or re-indexed at every switch; setting the state each time it changes is exact
(SUMO shows precisely the string we set until we set another) and costs one call per change.
With control = "fixed-time" nothing is set: the network's own programs run.

Choices the adapter makes where SUMO leaves the behaviour open (each also said where it is made):
- A switch in which no link loses its green (protected left -> through with permissive left)
  needs nothing cleared: the target green starts at once, with no yellow or all-red.
- Yellow keeps links that are green in both phases green; so does the all-red (the other
  links red), so no link ever goes green -> red without yellow. A yellow the program gives as
  4.5 s with 1 s steps is shown for 5 steps (rounded up to whole steps).
- If the warm-up ends inside a yellow/all-red of the program, the rest of that transition is
  shown as the program would, the green it leads to is the current one (time in green 0, so
  the first mask allows it alone); if it ends in a green, its time in green counts from the
  program's own start of it (trafficlight.getSpentDuration).
- fixed-time: masks allow every phase (nothing is decided); max-pressure: the rule mask, the
  current phase kept on a tie, else the lowest index. In both, actions are checked for range
  only. Green phases also exclude states with `u` (red-yellow).
- simulation.horizon must be a multiple of signals.decision_interval, warm-up and yellow_time
  multiples of the step length.
- The adapter's simulation fields override the same options of a sumocfg; sumo_args may not
  set the options the adapter owns (--step-length, --seed, ...; error naming the field).
- SUMO's --waiting-time-memory is set to the episode length (unless sumo_args set it), so the
  accumulated waiting time is the whole episode's (SUMO forgets after 100 s by default).
- Emergency braking: a speed drop over one step beyond the vType's decel (SUMO defines the
  acceleration so; its getAcceleration reports 0 for an instant "emergency stop" at a red
  light, which this counts). The metric counts onsets (a vehicle entering hard braking), the
  reward term distinct vehicles per interval.
- Metrics: mean_waiting_s averages over the inserted vehicles of the window;
  throughput_per_h = arrived window vehicles per hour of horizon; vehicles SUMO drops after
  --max-depart-delay are not counted (SUMO gives no list of them).
- Hook state `time_s` is agent time (plus `sim_time_s`, the clock); the reset hook's
  `time_s` is the clock after the warm-up (plus `warmup_s`).
- 64-bit seeds: SUMO's --seed is a signed 32-bit option, so the low 32 bits are passed in
  two's complement; reset(None) draws SUMO's seed from the adapter's RNG.
"""

import atexit
import gzip
import importlib.util
import math
import os
import shutil
import subprocess
import sys
import tempfile
import types
import xml.etree.ElementTree as ET
from xml.sax.saxutils import quoteattr

import libsumo
import numpy as np

import macrpo_sumo_vehicles as vehicles_mod

ACTIVE, TERMINATED, TRUNCATED, JOINED = 1, 2, 4, 8

OBS_TERMS = ("phase", "min_green", "time_in_phase", "density", "queue", "approaching", "waiting_time")
REWARD_TERMS = ("diff_waiting_time", "queue", "pressure", "average_speed", "throughput", "emergency_stops")
CONTROLS = ("agents", "fixed-time", "max-pressure")
COLLISION_ACTIONS = ("teleport", "warn", "none", "remove")

#: SUMO's halting threshold (m/s): a vehicle slower than this is halting (queued).
HALTING_SPEED = 0.1
#: Length (m) one vehicle occupies in a jam (SUMO's default 5 m car + 2.5 m gap).
VEHICLE_SPACE = 7.5
#: An acceleration (m/s^2) below -(decel + this) is emergency braking (float noise margin).
EMERGENCY_MARGIN = 1e-3

# Per-step vehicle data: (speed m/s, lane id) read with two getters per vehicle. Measured on the
# 2x2 grid (~60 vehicles live): per-vehicle getters cost ~25 % of a bare SUMO step, libsumo
# subscriptions of the same variables ~70 % (on a 1-junction grid with ~42 vehicles live too:
# 9.6k steps/s bare, 6.7k with getters, 5.2k with subscriptions; in libsumo subscriptions are
# the slower path). Acceleration is the speed change over the step (SUMO defines
# it so), which saves a third getter.
_SPEED, _LANE = 0, 1

DEFAULTS = {
    "name": "sumo",
    "network": {"net_file": "", "sumocfg": "", "netgenerate": [], "nodes": "", "edges": "", "connections": "",
                "netconvert": []},
    "demand": {"route_files": [], "flows": [], "random_trips": None, "scale": 1.0},
    "simulation": {"step_length": 1.0, "warmup": 0.0, "horizon": 3600.0, "time_to_teleport": -1.0,
                   "collision_action": "teleport", "collision_check_junctions": False, "max_depart_delay": -1.0,
                   "sumo_args": []},
    "signals": {"ids": [], "control": "agents", "decision_interval": 5.0, "yellow_time": 0.0, "min_green": 5.0,
                "max_green": 50.0, "observation": ["phase", "min_green", "density", "queue"],
                "approach_distance": 100.0, "reward": {"diff_waiting_time": 1.0}, "grouping": "layout",
                "learn": True},
    "vehicles": vehicles_mod.DEFAULTS,
    "parameters": {},
    "hooks": {"reward": "", "observation": "", "observation_width": 0, "reset": ""},
}
FLOW_DEFAULTS = {"id": "", "from": "", "to": "", "via": [], "route": [], "vehicles_per_hour": 0.0,
                 "vehicle_type": "", "begin": 0.0, "end": 0.0, "depart_lane": "best", "depart_speed": "max"}
RANDOM_TRIPS_DEFAULTS = {"period": 2.0, "fringe_factor": 5.0, "min_distance": 100.0, "args": []}
_IGNORED_KEYS = {"workers", "pin_cpus", "max_restarts", "reply_timeout_s", "create_timeout_s"}
# SUMO options the adapter sets itself, and the field that says them instead.
_OWNED_OPTIONS = {
    "-n": "network", "--net-file": "network", "-c": "network", "--configuration-file": "network",
    "-r": "demand.route_files", "--route-files": "demand.route_files", "--scale": "demand.scale",
    "--step-length": "simulation.step_length", "--time-to-teleport": "simulation.time_to_teleport",
    "--collision.action": "simulation.collision_action",
    "--collision.check-junctions": "simulation.collision_check_junctions",
    "--max-depart-delay": "simulation.max_depart_delay",
    "--seed": "the episode seed", "--random": "the episode seed",
    "--keep-after-arrival": "the adapter (exact time loss of arrived vehicles)",
}


# ----------------------------------------------------------------------------------------------
# Errors


def _split_field(message):
    """`("signals.ids", "no traffic light ...")` from `"signals.ids: no traffic light ..."`; the
    worker reports `field` so the trainer names it under the scenario's `[env.sumo]`."""
    head, sep, rest = message.partition(": ")
    if sep and head and " " not in head:
        return head, rest
    return None, message


class SumoConfigError(ValueError):
    """A bad config value; the message starts with the field (`signals.ids: ...`), kept in
    `field` (relative to `[env.sumo]`) with the rest as the message. `agent` names the signal
    it concerns, or is None."""

    def __init__(self, message, agent=None):
        self.field, rest = _split_field(message)
        super().__init__(rest if self.field else message)
        self.agent = agent


class SumoFileError(FileNotFoundError):
    """A config field names a file that does not exist or cannot be used (`field` as for
    SumoConfigError)."""

    def __init__(self, message, agent=None):
        self.field, rest = _split_field(message)
        super().__init__(rest if self.field else message)
        self.agent = agent


class AgentError(Exception):
    """A problem one agent (signal) caused at run time, e.g. an action its mask forbids."""

    def __init__(self, agent, message):
        super().__init__(message)
        self.agent = agent


# ----------------------------------------------------------------------------------------------
# Helpers


def _sumo_home():
    try:
        import sumo  # the eclipse-sumo wheel

        return sumo.SUMO_HOME
    except ImportError:
        home = os.environ.get("SUMO_HOME")
        if not home:
            raise RuntimeError("SUMO not found: install eclipse-sumo in the venv or set SUMO_HOME") from None
        return home


SUMO_HOME = _sumo_home()
# netconvert/netgenerate/duarouter warn (and skip XML validation) without it.
os.environ.setdefault("SUMO_HOME", SUMO_HOME)


def _binary(name):
    path = os.path.join(SUMO_HOME, "bin", name)
    if not os.path.exists(path):
        raise RuntimeError(f"SUMO binary {name} not found at {path}")
    return path


def _merge(defaults, given, where):
    """`given` over `defaults` (one level); unknown keys are errors naming `where.key`."""
    if given is None:
        return dict(defaults)
    if not isinstance(given, dict):
        raise SumoConfigError(f"{where}: expected a table, got {given!r}")
    unknown = sorted(set(given) - set(defaults) - _IGNORED_KEYS)
    if unknown:
        raise SumoConfigError(f"{where}.{unknown[0]}: unknown field (fields: {', '.join(sorted(defaults))})")
    out = dict(defaults)
    out.update({k: v for k, v in given.items() if k in defaults})
    return out


def _number(value, field, *, positive=False, nonnegative=False):
    """A finite JSON number as float; errors name `field`."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise SumoConfigError(f"{field}: expected a number, got {value!r}")
    value = float(value)
    if positive and value <= 0:
        raise SumoConfigError(f"{field}: must be > 0, got {value:g}")
    if nonnegative and value < 0:
        raise SumoConfigError(f"{field}: must be >= 0, got {value:g}")
    return value


def _check_ref(value, params, field):
    """At construction: a number-or-param field is a number >= 0 or names a parameter."""
    if isinstance(value, str):
        if value not in params:
            raise SumoConfigError(f"{field}: `{value}` is not a number nor a parameter (parameters: "
                                  f"{', '.join(sorted(params)) or 'none'})")
    else:
        _number(value, field, nonnegative=True)


def _resolve(value, params, field):
    """A number-or-param: a JSON number, or a string naming a parameter (its episode's draw)."""
    if isinstance(value, str):
        if value not in params:
            raise SumoConfigError(f"{field}: `{value}` is not a number nor a parameter (parameters: "
                                  f"{', '.join(sorted(params)) or 'none'})")
        return float(params[value])
    return _number(value, field)


def _multiple(value, step, field, unit_field="simulation.step_length"):
    """value / step as an int, or an error naming `field` when it is not a whole number."""
    n = round(value / step)
    if abs(n * step - value) > 1e-6 * max(1.0, abs(value)):
        raise SumoConfigError(f"{field}: {value:g} s is not a multiple of {unit_field} ({step:g} s)")
    return n


def _steps_up(seconds, step):
    """Whole SUMO steps that cover `seconds` (rounded up)."""
    return int(math.ceil(seconds / step - 1e-9))


def _sumo_seed(seed):
    """The low 32 bits of a 64-bit seed as SUMO's --seed (a signed 32-bit int: 2^31.. map to
    negatives, two's complement, so every 32-bit value stays distinct)."""
    s = int(seed) & 0xFFFFFFFF
    return s - (1 << 32) if s >= (1 << 31) else s


def _fmt(x):
    """Seconds for a SUMO option or attribute: `60`, `0.5`."""
    x = float(x)
    return str(int(x)) if x.is_integer() and abs(x) < 1e15 else repr(x)


def _bound(x):
    """A space bound for JSON: infinities as the strings "inf"/"-inf" (as the worker writes them)."""
    x = float(x)
    if x == math.inf:
        return "inf"
    if x == -math.inf:
        return "-inf"
    return x


class _Stderr:
    """Captures what libsumo (C++) writes to fd 2 during a call, and passes it on afterwards.
    libsumo's exceptions say "Process Error"; SUMO's real message is on stderr."""

    def __enter__(self):
        sys.stderr.flush()
        self._saved = os.dup(2)
        self._file = tempfile.TemporaryFile()
        os.dup2(self._file.fileno(), 2)
        self.text = ""
        return self

    def __exit__(self, *exc):
        os.dup2(self._saved, 2)
        os.close(self._saved)
        self._file.seek(0)
        data = self._file.read()
        self._file.close()
        if data:
            os.write(2, data)
        self.text = data.decode(errors="replace")
        return False


def _sumo_message(text, exc):
    """SUMO's error lines (without its "Quitting" noise), else the exception's text."""
    lines = [ln.strip() for ln in text.splitlines()
             if ln.strip() and not ln.startswith("Quitting") and not ln.strip().startswith("Warning")]
    msg = " ".join(ln[len("Error: "):] if ln.startswith("Error: ") else ln for ln in lines)
    return msg or str(exc)


def _remove_stale_temp_dirs():
    """Removes the temp dirs (generated networks and demand) of adapters whose process is gone
    (a worker killed with SIGKILL, e.g. by the trainer's watchdog, never runs its cleanup)."""
    root = tempfile.gettempdir()
    for name in os.listdir(root):
        if not name.startswith("macrpo-sumo-"):
            continue
        pid = name[len("macrpo-sumo-"):].split("-", 1)[0]
        if not pid.isdigit() or int(pid) == os.getpid():
            continue
        try:
            os.kill(int(pid), 0)
        except ProcessLookupError:
            shutil.rmtree(os.path.join(root, name), ignore_errors=True)
        except PermissionError:
            pass  # another user's live process


def _parse_xml(path):
    """ElementTree of a SUMO XML file, gzipped (`.gz`, which SUMO reads too) or not."""
    if str(path).endswith(".gz"):
        with gzip.open(path, "rb") as f:
            return ET.parse(f)
    return ET.parse(path)


def _load_hook(spec, field):
    """`/abs/file.py:function` -> the function; errors name `field`."""
    path, sep, name = spec.rpartition(":")
    if not sep or not path or not name:
        raise SumoConfigError(f"{field}: `{spec}` is not FILE.py:FUNCTION")
    if not os.path.isfile(path):
        raise SumoFileError(f"{field}: no file {path}")
    module_spec = importlib.util.spec_from_file_location(f"macrpo_sumo_hook_{abs(hash(path))}", path)
    if module_spec is None or module_spec.loader is None:
        raise SumoFileError(f"{field}: {path} cannot be loaded as a Python file")
    module = _HOOK_MODULES.get(path)
    if module is None:
        module = importlib.util.module_from_spec(module_spec)
        try:
            module_spec.loader.exec_module(module)
        except Exception as e:  # noqa: BLE001 - a hook file that does not run is a config error
            raise SumoConfigError(f"{field}: {path} failed to load: {type(e).__name__}: {e}") from e
        _HOOK_MODULES[path] = module  # one module per file: hooks of one file share its state
    function = getattr(module, name, None)
    if not callable(function):
        raise SumoConfigError(f"{field}: {path} has no function `{name}`")

    def call(*args):
        try:
            return function(*args)
        except Exception as e:
            raise HookError(f"{field} ({path}:{name}) raised {type(e).__name__}: {e}") from e

    return call


class HookError(RuntimeError):
    """A hook raised: the message names the hook's field and function; the hook's own traceback
    is chained."""


_HOOK_MODULES = {}


def _freeze(value):
    """Nested dicts -> read-only MappingProxyType views."""
    if isinstance(value, dict):
        return types.MappingProxyType({k: _freeze(v) for k, v in value.items()})
    return value


def _split_files(value, base):
    return [p if os.path.isabs(p) else os.path.normpath(os.path.join(base, p))
            for p in value.replace(",", " ").split() if p]


def _user_options(args):
    """Option names in a SUMO argument list (`--foo`, `-b`), to avoid setting them twice (SUMO
    rejects a repeated option)."""
    return {a.split("=", 1)[0] for a in args if isinstance(a, str) and a.startswith("-")}


# ----------------------------------------------------------------------------------------------
# Flows


def flows_to_routes(flows, params, horizon_end):
    """The SUMO route-file XML (str) of `flows` (the config's `demand.flows` entries).

    params: {parameter name: value} of the episode, for number-or-param fields.
    horizon_end: the simulation clock (s) where the episode ends; a flow `end` of 0 means it.
    Flows are sorted by `begin` (SUMO needs sorted route files); a flow with
    vehicles_per_hour <= 0 or an empty [begin, end) is left out. A flow with `route` gets an
    embedded `<route edges=...>`; one with from/to (and `via`) is routed by SUMO at insertion.
    """
    items = []
    for i, raw in enumerate(flows):
        f = dict(FLOW_DEFAULTS)
        f.update(raw)
        where = f"demand.flows[{i}]"
        vph = _resolve(f["vehicles_per_hour"], params, f"{where}.vehicles_per_hour")
        begin = _resolve(f["begin"], params, f"{where}.begin")
        end = _resolve(f["end"], params, f"{where}.end") or float(horizon_end)
        if vph <= 0 or end <= begin:
            continue
        attrs = [("id", f["id"] or f"flow{i}"), ("begin", _fmt(begin)), ("end", _fmt(end)),
                 ("vehsPerHour", repr(float(vph)))]
        if f["vehicle_type"]:
            attrs.append(("type", f["vehicle_type"]))
        attrs += [("departLane", str(f["depart_lane"] or "best")), ("departSpeed", str(f["depart_speed"] or "max"))]
        if f["route"]:
            body = f'        <route edges={quoteattr(" ".join(f["route"]))}/>\n'
        else:
            attrs += [("from", f["from"]), ("to", f["to"])]
            if f["via"]:
                attrs.append(("via", " ".join(f["via"])))
            body = None
        head = "    <flow " + " ".join(f"{k}={quoteattr(str(v))}" for k, v in attrs)
        text = head + (">\n" + body + "    </flow>\n" if body else "/>\n")
        items.append((begin, i, text))
    items.sort(key=lambda x: (x[0], x[1]))
    return ('<?xml version="1.0" encoding="UTF-8"?>\n<routes>\n' + "".join(t for _, _, t in items) + "</routes>\n")


# ----------------------------------------------------------------------------------------------
# Signals


class _Signal:
    """One controlled traffic light: its program's green phases and per-episode state."""

    def __init__(self, tls):
        self.id = tls
        # Green phases: distinct program states with G/g and no y (program order).
        self.greens = []
        self.yellow_steps = []   # per green: SUMO steps of yellow after it
        self.allred_steps = []   # per green: SUMO steps of all-red after its yellow (0: none)
        self.phase_green = []    # per program phase: its green index or None
        self.phase_next = []     # per program phase: index of the next green phase in program order
        self.phase_states = []
        self.phase_durations = []
        self.lanes_in = []       # controlled incoming lanes (deduplicated, in order)
        self.lanes_out = []      # outgoing lanes of the controlled links
        self.links = []          # per link index: [(in lane, out lane, via lane)]
        # Per episode.
        self.current = 0         # the green shown (or the one a transition leads to)
        self.time_in_green = 0.0  # s the current green has been shown
        self.pending = []        # states still to show before `current` (transition at reset)
        self.shown = None        # last state set with setRedYellowGreenState
        self.mask = None
        self.prev_wait = 0.0     # s, total accumulated waiting on incoming lanes at the last decision
        self.throughput = 0      # veh left the incoming lanes into the junction this interval
        self.emergency = set()   # vehicles braking hard on incoming lanes this interval
        self.terms = []          # [(term, value)] of the last reward (unweighted)
        self.sums = {}           # term -> episode sum
        self.plan = None         # (states of the decision interval, steps of its green) or None
        self.plan_at = 0         # SUMO steps of the plan shown so far


def _is_green(state):
    return ("G" in state or "g" in state) and "y" not in state and "u" not in state


def _is_allred(state):
    return not any(c in "Gg" + "yYu" for c in state)


# ----------------------------------------------------------------------------------------------
# The adapter


class SumoAdapter:
    """One SUMO simulation (libsumo) whose traffic lights are the agents; see the module doc.

    Attributes the worker reads: `active` (agent ids now acting), plus the methods.
    `sumo_step_listener`: None, or a callable(adapter) called after every SUMO step of agent
    time (instrumentation for tests; it may read libsumo).
    """

    def __init__(self, cfg):
        _remove_stale_temp_dirs()
        self._tmp = tempfile.mkdtemp(prefix=f"macrpo-sumo-{os.getpid()}-")
        self._started = False
        self.active = []
        self.sumo_step_listener = None
        # The worker may exit without close() (the trainer closed the pipe): still end SUMO
        # (it writes its outputs) and remove the temp dir.
        atexit.register(self.close)
        try:
            self._setup(cfg)
        except BaseException:
            self.close()
            raise

    # -- construction ------------------------------------------------------------------------

    def _setup(self, cfg):
        if not isinstance(cfg, dict):
            raise SumoConfigError(f"config: expected a table, got {type(cfg).__name__}")
        cfg = _merge(DEFAULTS, cfg, "config").copy()
        self.name = str(cfg["name"] or "sumo")
        self._net_cfg = _merge(DEFAULTS["network"], cfg["network"], "network")
        self._dem = _merge(DEFAULTS["demand"], cfg["demand"], "demand")
        self._sim = _merge(DEFAULTS["simulation"], cfg["simulation"], "simulation")
        self._sig = _merge(DEFAULTS["signals"], cfg["signals"], "signals")
        self._hooks_cfg = _merge(DEFAULTS["hooks"], cfg["hooks"], "hooks")
        self._check_parameters(cfg["parameters"] or {})
        self._check_simulation()
        veh = vehicles_mod.Vehicles(cfg["vehicles"], self.step_length)
        self._veh = veh if veh.max_agents > 0 else None
        self._check_signals_cfg()
        self._check_demand_cfg()
        self._load_hooks()
        if libsumo.isLoaded():
            raise RuntimeError("libsumo already runs a simulation in this process (one per process): "
                               "close the other SumoAdapter first")
        self._build_network()
        self._start_probe()
        self._check_demand_against_network()
        self._setup_signals()
        self._setup_timing()
        self._setup_spaces()
        # Trial load with episode-0 inputs (its own RNG), so bad route files, flows and
        # sumo_args fail here, not at the first reset.
        self._rng = np.random.default_rng(0)
        # The trial load reads every route at once (--route-steps 0: SUMO otherwise reads them
        # 200 s ahead, and a bad vehicle late in a file would fail in the middle of training).
        self._load_episode(np.random.default_rng(0), 0, extra=["--route-steps", "0"])
        # The run's begin time (s): the sumocfg's, or sumo_args' --begin.
        self.begin = libsumo.simulation.getTime()
        self._episode_open = False

    def _check_parameters(self, params):
        if not isinstance(params, dict):
            raise SumoConfigError("parameters: expected a table of {name: {range, choice}}")
        self._params = {}
        for name, p in params.items():
            where = f"parameters.{name}"
            if not isinstance(p, dict):
                raise SumoConfigError(f"{where}: expected {{range = [lo, hi]}} or {{choice = [...]}}")
            rng, choice = p.get("range"), list(p.get("choice") or [])
            if (rng is None) == (not choice):
                raise SumoConfigError(f"{where}: give exactly one of `range` and `choice`")
            if rng is not None:
                if not isinstance(rng, (list, tuple)) or len(rng) != 2:
                    raise SumoConfigError(f"{where}.range: expected [lo, hi]")
                lo, hi = (_number(v, f"{where}.range") for v in rng)
                if lo > hi:
                    raise SumoConfigError(f"{where}.range: lo {lo:g} > hi {hi:g}")
                self._params[name] = ("range", lo, hi)
            else:
                self._params[name] = ("choice", [_number(v, f"{where}.choice") for v in choice])

    def _check_simulation(self):
        s = self._sim
        self.step_length = _number(s["step_length"], "simulation.step_length", positive=True)
        self.warmup = _number(s["warmup"], "simulation.warmup", nonnegative=True)
        self.horizon = _number(s["horizon"], "simulation.horizon", positive=True)
        _number(s["time_to_teleport"], "simulation.time_to_teleport")
        _number(s["max_depart_delay"], "simulation.max_depart_delay")
        if s["collision_action"] not in COLLISION_ACTIONS:
            raise SumoConfigError(f"simulation.collision_action: `{s['collision_action']}` is not one of "
                                  f"{', '.join(COLLISION_ACTIONS)}")
        if not isinstance(s["sumo_args"], list) or not all(isinstance(a, str) for a in s["sumo_args"]):
            raise SumoConfigError("simulation.sumo_args: expected a list of strings")
        for opt in sorted(_user_options(s["sumo_args"])):
            if opt in _OWNED_OPTIONS:
                raise SumoConfigError(f"simulation.sumo_args: {opt} is set by {_OWNED_OPTIONS[opt]}; leave it out here")
        self._warmup_steps = _multiple(self.warmup, self.step_length, "simulation.warmup")

    def _check_signals_cfg(self):
        g = self._sig
        if g["control"] not in CONTROLS:
            raise SumoConfigError(f"signals.control: `{g['control']}` is not one of {', '.join(CONTROLS)}")
        if g["grouping"] not in ("layout", "shared"):
            raise SumoConfigError(f"signals.grouping: `{g['grouping']}` is not layout or shared")
        self.decision_interval = _number(g["decision_interval"], "signals.decision_interval", positive=True)
        self._n_sub = _multiple(self.decision_interval, self.step_length, "signals.decision_interval")
        self._yellow_cfg = _number(g["yellow_time"], "signals.yellow_time", nonnegative=True)
        if self._yellow_cfg > 0:
            _multiple(self._yellow_cfg, self.step_length, "signals.yellow_time")
        self.min_green = _number(g["min_green"], "signals.min_green", nonnegative=True)
        self.max_green = _number(g["max_green"], "signals.max_green", positive=True)
        if self.max_green < self.min_green + self.decision_interval - 1e-9:
            # Else a green could reach a decision where it may neither end (min) nor go on (max).
            raise SumoConfigError(f"signals.max_green: {self.max_green:g} s is below signals.min_green "
                                  f"+ signals.decision_interval ({self.min_green + self.decision_interval:g} s)")
        self.approach_distance = _number(g["approach_distance"], "signals.approach_distance", positive=True)
        obs = list(g["observation"])
        for t in obs:
            if t not in OBS_TERMS:
                raise SumoConfigError(f"signals.observation: unknown term `{t}` (terms: {', '.join(OBS_TERMS)})")
        if len(set(obs)) != len(obs):
            raise SumoConfigError("signals.observation: a term is listed twice")
        self._obs_terms = obs
        if not isinstance(g["reward"], dict):
            raise SumoConfigError("signals.reward: expected a table {term: weight}")
        self._weights = {}
        for t, w in g["reward"].items():
            if t not in REWARD_TERMS:
                raise SumoConfigError(f"signals.reward: unknown term `{t}` (terms: {', '.join(REWARD_TERMS)})")
            self._weights[t] = _number(w, f"signals.reward.{t}")
        if not isinstance(g["learn"], bool):
            raise SumoConfigError(f"signals.learn: expected true or false, got {g['learn']!r}")
        if self._veh is None:
            # An env step is one signal decision.
            self._episode_decisions = _multiple(self.horizon, self.decision_interval, "simulation.horizon",
                                                "signals.decision_interval")
        else:
            # An env step is one vehicle action interval.
            self._episode_decisions = _multiple(self.horizon, self._veh.action_interval, "simulation.horizon",
                                                "vehicles.action_interval")

    def _check_demand_cfg(self):
        d = self._dem
        if not isinstance(d["route_files"], list):
            raise SumoConfigError("demand.route_files: expected a list of paths")
        for i, p in enumerate(d["route_files"]):
            if not isinstance(p, str) or not os.path.isfile(p):
                raise SumoFileError(f"demand.route_files[{i}]: no file {p}")
        if not isinstance(d["flows"], list):
            raise SumoConfigError("demand.flows: expected a list of flows")
        self._flows = []
        ids = set()
        for i, raw in enumerate(d["flows"]):
            f = _merge(FLOW_DEFAULTS, raw, f"demand.flows[{i}]")
            where = f"demand.flows[{i}]"
            fid = f["id"] or f"flow{i}"
            if fid in ids:
                raise SumoConfigError(f"{where}.id: `{fid}` is used by another flow")
            ids.add(fid)
            if f["route"] and (f["from"] or f["to"] or f["via"]):
                raise SumoConfigError(f"{where}: give `route` or `from`/`to`, not both")
            if not f["route"] and not (f["from"] and f["to"]):
                raise SumoConfigError(f"{where}: needs `from` and `to` (or `route`)")
            for key in ("vehicles_per_hour", "begin", "end"):
                _check_ref(f[key], self._params, f"{where}.{key}")
            self._flows.append(f)
        rt = d["random_trips"]
        self._random_trips = None
        if rt:
            rt = _merge(RANDOM_TRIPS_DEFAULTS, rt, "demand.random_trips")
            for key in ("period", "fringe_factor", "min_distance"):
                _check_ref(rt[key], self._params, f"demand.random_trips.{key}")
            if not isinstance(rt["args"], list):
                raise SumoConfigError("demand.random_trips.args: expected a list of strings")
            self._random_trips = rt
        if isinstance(d["scale"], str):
            _check_ref(d["scale"], self._params, "demand.scale")
        else:
            _number(d["scale"], "demand.scale", positive=True)

    def _load_hooks(self):
        h = self._hooks_cfg
        self._hook_reward = _load_hook(h["reward"], "hooks.reward") if h["reward"] else None
        self._hook_obs = _load_hook(h["observation"], "hooks.observation") if h["observation"] else None
        self._hook_reset = _load_hook(h["reset"], "hooks.reset") if h["reset"] else None
        width = h["observation_width"]
        if isinstance(width, bool) or not isinstance(width, int) or width < 0:
            raise SumoConfigError(f"hooks.observation_width: expected a whole number >= 0, got {width!r}")
        if self._hook_obs is not None and width == 0:
            raise SumoConfigError("hooks.observation_width: must be > 0 with an observation hook")
        self._hook_obs_width = width if self._hook_obs is not None else 0

    def _build_network(self):
        n = self._net_cfg
        sources = [k for k in ("net_file", "sumocfg", "netgenerate", "nodes") if n[k]]
        if n["edges"] and "nodes" not in sources:
            raise SumoConfigError("network.nodes: network.edges needs network.nodes too")
        if len(sources) != 1:
            raise SumoConfigError("network: give exactly one of net_file, sumocfg, netgenerate, nodes+edges "
                                  f"(given: {', '.join(sources) or 'none'})")
        src = sources[0]
        self._sumocfg = None
        self._cfg_begin = 0.0
        self._cfg_routes = []
        self._cfg_additionals = []
        if src == "net_file":
            if not os.path.isfile(n["net_file"]):
                raise SumoFileError(f"network.net_file: no file {n['net_file']}")
            self.net_file = n["net_file"]
            self._net_field = "network.net_file"
        elif src == "sumocfg":
            path = n["sumocfg"]
            if not os.path.isfile(path):
                raise SumoFileError(f"network.sumocfg: no file {path}")
            try:
                root = _parse_xml(path).getroot()
            except ET.ParseError as e:
                raise SumoConfigError(f"network.sumocfg: {path} is not valid XML: {e}") from None
            base = os.path.dirname(os.path.abspath(path))
            values = {}
            for el in root.iter():
                if "value" in el.attrib:
                    values[el.tag] = el.get("value")
            net = _split_files(values.get("net-file", ""), base)
            if len(net) != 1:
                raise SumoConfigError(f"network.sumocfg: {path} names no net-file (or several)")
            if not os.path.isfile(net[0]):
                raise SumoFileError(f"network.sumocfg: its net-file {net[0]} does not exist")
            self.net_file = net[0]
            self._cfg_routes = _split_files(values.get("route-files", ""), base)
            self._cfg_additionals = _split_files(values.get("additional-files", ""), base)
            self._sumocfg = path
            self._net_field = "network.sumocfg"
            try:
                self._cfg_begin = float(values.get("begin", 0) or 0)
            except ValueError:
                raise SumoConfigError(f"network.sumocfg: begin `{values.get('begin')}` is not seconds") from None
        elif src == "netgenerate":
            args = list(n["netgenerate"])
            if not all(isinstance(a, str) for a in args):
                raise SumoConfigError("network.netgenerate: expected a list of strings")
            if _user_options(args) & {"-o", "--output-file", "--output"}:
                raise SumoConfigError("network.netgenerate: leave out the output file; the adapter writes it")
            out = os.path.join(self._tmp, "net.net.xml")
            self._run_tool([_binary("netgenerate")] + args + ["-o", out], "network.netgenerate")
            self.net_file = out
            self._net_field = "network.netgenerate"
        else:
            if not n["edges"]:
                raise SumoConfigError("network.edges: network.nodes needs network.edges too")
            for key in ("nodes", "edges", "connections"):
                if n[key] and not os.path.isfile(n[key]):
                    raise SumoFileError(f"network.{key}: no file {n[key]}")
            extra = list(n["netconvert"])
            if _user_options(extra) & {"-o", "--output-file", "--output"}:
                raise SumoConfigError("network.netconvert: leave out the output file; the adapter writes it")
            out = os.path.join(self._tmp, "net.net.xml")
            cmd = [_binary("netconvert"), "-n", n["nodes"], "-e", n["edges"]]
            if n["connections"]:
                cmd += ["-x", n["connections"]]
            self._run_tool(cmd + extra + ["-o", out], "network.nodes")
            self.net_file = out
            self._net_field = "network.nodes"

    def _run_tool(self, cmd, field):
        env = dict(os.environ, SUMO_HOME=SUMO_HOME)
        proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=self._tmp)
        if proc.returncode != 0:
            tail = " ".join((proc.stderr or proc.stdout).strip().splitlines()[-6:])
            raise SumoConfigError(f"{field}: {os.path.basename(cmd[0])} failed: {tail}")
        return proc

    def _base_args(self):
        return ["-c", self._sumocfg] if self._sumocfg else ["-n", self.net_file]

    def _check_net_xml(self, path, field):
        """A user's network file is well-formed XML with a <net> root (SUMO crashes on some
        broken networks instead of reporting them)."""
        try:
            root = _parse_xml(path).getroot()
        except ET.ParseError as e:
            raise SumoConfigError(f"{field}: {path} is not valid XML: {e}") from None
        if root.tag != "net":
            raise SumoConfigError(f"{field}: {path} is not a SUMO network (its root is <{root.tag}>, not <net>)")

    def _start_probe(self):
        """Checks the network with the sumo binary in a subprocess (a network SUMO cannot read
        may crash the process that loads it), then libsumo.start on the network alone (a
        sumocfg with its own inputs): the network's facts (edges, lanes, signals, begin time)
        are read from it."""
        what = self._sumocfg or self.net_file
        if self._net_field in ("network.net_file", "network.sumocfg"):
            self._check_net_xml(self.net_file, self._net_field)
        cmd = [_binary("sumo")] + self._base_args() + ["--no-step-log", "true", "--end", _fmt(self._cfg_begin)]
        proc = subprocess.run(cmd, capture_output=True, text=True, env=dict(os.environ, SUMO_HOME=SUMO_HOME),
                              cwd=self._tmp)
        if proc.returncode != 0:
            text = proc.stderr or proc.stdout
            msg = _sumo_message(text, "") or (f"SUMO crashed (signal {-proc.returncode})" if proc.returncode < 0
                                             else f"exit status {proc.returncode}")
            raise SumoConfigError(f"{self._net_field}: SUMO cannot load {what}: {msg}")
        args = ["sumo"] + self._base_args() + ["--no-step-log", "true"]
        with _Stderr() as err:
            try:
                libsumo.start(args)
                exc = None
            except Exception as e:  # noqa: BLE001 - reported with SUMO's own message
                exc = e
        if exc is not None:
            raise SumoConfigError(f"{self._net_field}: SUMO cannot load {what}: {_sumo_message(err.text, exc)}")
        self._started = True
        self.begin = libsumo.simulation.getTime()
        self._edges = set(e for e in libsumo.edge.getIDList() if not e.startswith(":"))
        self._succ = {}

    def _successors(self, edge):
        s = self._succ.get(edge)
        if s is None:
            s = set()
            for k in range(libsumo.edge.getLaneNumber(edge)):
                for link in libsumo.lane.getLinks(f"{edge}_{k}"):
                    s.add(libsumo.lane.getEdgeID(link[0]))
            self._succ[edge] = s
        return s

    def _route_file_facts(self, path, field):
        """(vType ids, edges used) of a route/additional file; errors name `field`."""
        try:
            root = _parse_xml(path).getroot()
        except ET.ParseError as e:
            raise SumoConfigError(f"{field}: {path} is not valid XML: {e}") from None
        vtypes, used = set(), []
        # SUMO reads route files in one pass and drops a vehicle that departs before the one
        # above it (with a warning at run time): an unsorted file is an error here.
        last = None
        for el in root:
            if el.tag not in ("vehicle", "trip", "flow", "person", "container"):
                continue
            depart = el.get("depart") if el.tag != "flow" else el.get("begin")
            try:
                t = float(depart) if depart is not None else None
            except ValueError:
                t = None  # "triggered" and the like: not ordered by time
            if t is not None:
                if last is not None and t < last[0]:
                    raise SumoConfigError(
                        f"{field}: {path} is not sorted by departure time: {el.tag} `{el.get('id')}` "
                        f"departs at {t:g} s after {last[1]} at {last[0]:g} s (SUMO would drop it); "
                        "sort it, e.g. with SUMO's tools/route/sort_routes.py")
                last = (t, f"{el.tag} `{el.get('id')}`")
        for el in root.iter():
            if el.tag == "vType" and el.get("id"):
                vtypes.add(el.get("id"))
            if el.tag == "vTypeDistribution" and el.get("id"):
                vtypes.add(el.get("id"))
            if el.tag == "route" and el.get("edges"):
                used += [(e, f"route `{el.get('id') or '(embedded)'}`") for e in el.get("edges").split()]
            if el.tag in ("trip", "flow", "vehicle"):
                for key in ("from", "to"):
                    if el.get(key):
                        used.append((el.get(key), f"{el.tag} `{el.get('id')}` {key}"))
                for e in (el.get("via") or "").split():
                    used.append((e, f"{el.tag} `{el.get('id')}` via"))
        return vtypes, used

    def _check_demand_against_network(self):
        self._vtypes = {"DEFAULT_VEHTYPE", "DEFAULT_PEDTYPE", "DEFAULT_BIKETYPE", "DEFAULT_TAXITYPE",
                        "DEFAULT_RAILTYPE", "DEFAULT_CONTAINERTYPE"}
        files = [(p, f"demand.route_files[{i}]") for i, p in enumerate(self._dem["route_files"])]
        for p, field in files:
            vt, used = self._route_file_facts(p, field)
            self._vtypes |= vt
            for e, what in used:
                if e not in self._edges:
                    raise SumoConfigError(f"{field}: {os.path.basename(p)}: {what} uses edge `{e}`, which the "
                                          "network does not have")
        for p in self._cfg_routes + self._cfg_additionals:
            if os.path.isfile(p):
                self._vtypes |= self._route_file_facts(p, "network.sumocfg")[0]
        for i, f in enumerate(self._flows):
            where = f"demand.flows[{i}]"
            if f["vehicle_type"] and f["vehicle_type"] not in self._vtypes:
                raise SumoConfigError(f"{where}.vehicle_type: no vType `{f['vehicle_type']}` in the route files")
            if f["route"]:
                for e in f["route"]:
                    if e not in self._edges:
                        raise SumoConfigError(f"{where}.route: no edge `{e}` in the network")
                for a, b in zip(f["route"], f["route"][1:]):
                    if b not in self._successors(a):
                        raise SumoConfigError(f"{where}.route: edge `{a}` does not lead to `{b}`")
                continue
            chain = [("from", f["from"])] + [(f"via[{k}]", e) for k, e in enumerate(f["via"])] + [("to", f["to"])]
            for key, e in chain:
                if e not in self._edges:
                    raise SumoConfigError(f"{where}.{key}: no edge `{e}` in the network")
            for (_, a), (kb, b) in zip(chain, chain[1:]):
                if not libsumo.simulation.findRoute(a, b).edges:
                    raise SumoConfigError(f"{where}.{kb}: no route from `{a}` to `{b}` in the network")

    def _setup_signals(self):
        all_tls = sorted(libsumo.trafficlight.getIDList())
        # Signals learn unless `signals.learn = false`; with learning vehicles, a network
        # without traffic lights simply has no signal agents.
        learn = self._sig["learn"] and (bool(all_tls) or self._veh is None)
        if not learn and self._veh is None:
            raise SumoConfigError("signals.learn: is false and no vehicles learn ([env.sumo.vehicles] "
                                  "max_agents = 0): the env would have no agents")
        if self._sig["ids"] and not learn:
            raise SumoConfigError("signals.ids: names signals, but signals do not learn (signals.learn = false, "
                                  "or the network has no traffic lights)")
        ids = list(self._sig["ids"] or all_tls) if learn else []
        if not all_tls and learn:
            raise SumoConfigError(f"{self._net_field}: the network has no traffic lights")
        for t in ids:
            if t not in all_tls:
                raise SumoConfigError(f"signals.ids: no traffic light `{t}` in the network (it has: "
                                      f"{', '.join(all_tls)})", agent=t)
        if len(set(ids)) != len(ids):
            raise SumoConfigError("signals.ids: a signal is listed twice")
        self._signal_ids = sorted(ids)
        self._signals = []
        lane_ids = []
        for t in self._signal_ids:
            s = _Signal(t)
            program = libsumo.trafficlight.getProgram(t)
            logic = next((l for l in libsumo.trafficlight.getAllProgramLogics(t) if l.programID == program), None)
            if logic is None or not logic.phases:
                raise SumoConfigError(f"signals.ids: traffic light `{t}` has no program with phases", agent=t)
            s.phase_states = [p.state for p in logic.phases]
            s.phase_durations = [float(p.duration) for p in logic.phases]
            for st in s.phase_states:
                if _is_green(st) and st not in s.greens:
                    s.greens.append(st)
            if len(s.greens) < 2:
                raise SumoConfigError(f"signals.ids: traffic light `{t}` has {len(s.greens)} green phase(s) in "
                                      f"program `{program}`; an agent needs at least 2", agent=t)
            n_ph = len(s.phase_states)
            s.phase_green = [s.greens.index(st) if _is_green(st) else None for st in s.phase_states]
            for p in range(n_ph):
                q = (p + 1) % n_ph
                while s.phase_green[q] is None:
                    q = (q + 1) % n_ph
                s.phase_next.append(q)
            # Yellow and all-red after each green, from the first program phase showing it.
            for k, st in enumerate(s.greens):
                p = s.phase_states.index(st)
                nxt = (p + 1) % n_ph
                prog_yellow = s.phase_durations[nxt] if "y" in s.phase_states[nxt] else None
                yellow = self._yellow_cfg if self._yellow_cfg > 0 else (prog_yellow if prog_yellow else 3.0)
                allred = 0.0
                if prog_yellow is not None:
                    after = (nxt + 1) % n_ph
                    if _is_allred(s.phase_states[after]):
                        allred = s.phase_durations[after]
                s.yellow_steps.append(_steps_up(yellow, self.step_length))
                s.allred_steps.append(_steps_up(allred, self.step_length))
                if s.yellow_steps[k] + s.allred_steps[k] >= self._n_sub:
                    raise SumoConfigError(
                        f"signals.decision_interval: {self.decision_interval:g} s must exceed the yellow "
                        f"({s.yellow_steps[k] * self.step_length:g} s) + all-red "
                        f"({s.allred_steps[k] * self.step_length:g} s) of traffic light `{t}`", agent=t)
            lanes = libsumo.trafficlight.getControlledLanes(t)
            s.lanes_in = list(dict.fromkeys(lanes))
            s.links = [list(l) for l in libsumo.trafficlight.getControlledLinks(t)]
            outs = []
            for link in s.links:
                for _in, out, _via in link:
                    if out:
                        outs.append(out)
            s.lanes_out = list(dict.fromkeys(outs))
            if not s.lanes_in:
                raise SumoConfigError(f"signals.ids: traffic light `{t}` controls no lanes", agent=t)
            self._signals.append(s)
            lane_ids += s.lanes_in + s.lanes_out
        # Every lane an observation or reward reads, indexed once.
        self._lanes = list(dict.fromkeys(lane_ids))
        self._lane_index = {l: i for i, l in enumerate(self._lanes)}
        self._lane_length = np.array([libsumo.lane.getLength(l) for l in self._lanes])
        self._lane_is_in = np.zeros(len(self._lanes), dtype=bool)
        self._in_owner = {}
        for a, s in enumerate(self._signals):
            s.in_idx = np.array([self._lane_index[l] for l in s.lanes_in])
            s.out_idx = np.array([self._lane_index[l] for l in s.lanes_out])
            s.capacity = np.maximum(self._lane_length[s.in_idx] / VEHICLE_SPACE, 1e-9)
            for l in s.lanes_in:
                self._in_owner[l] = a
                self._lane_is_in[self._lane_index[l]] = True
            # Pressure: per green, +1 per green link on its incoming lane, -1 on its outgoing lane.
            m = np.zeros((len(s.greens), len(self._lanes)))
            for k, st in enumerate(s.greens):
                for i, c in enumerate(st):
                    if c in "Gg" and i < len(s.links):
                        for lin, lout, _via in s.links[i]:
                            m[k, self._lane_index[lin]] += 1
                            if lout:
                                m[k, self._lane_index[lout]] -= 1
            s.pressure_matrix = m
        # Static geometry for scene().
        self._scene_lanes = []
        for l in libsumo.lane.getIDList():
            shape = libsumo.lane.getShape(l)
            if len(shape) >= 2:
                self._scene_lanes.append((l, [[float(x), float(y), 0.0] for x, y in shape],
                                          float(libsumo.lane.getWidth(l))))
        self._scene_links = []
        for s in self._signals:
            pts = []
            for i, link in enumerate(s.links):
                if not link:
                    pts.append(None)
                    continue
                lin, _out, via = link[0]
                shape = libsumo.lane.getShape(via) if via else libsumo.lane.getShape(lin)
                if via and len(shape) >= 2:
                    (x0, y0), (x1, y1) = shape[0], shape[1]
                    d = math.hypot(x1 - x0, y1 - y0) or 1.0
                    f = min(1.5, d) / d
                    pts.append([x0 + (x1 - x0) * f, y0 + (y1 - y0) * f, 0.5])
                else:
                    x, y = shape[-1]
                    pts.append([float(x), float(y), 0.5])
            self._scene_links.append(pts)
        self._need_pos = "approaching" in self._obs_terms
        self._need_wait = ("waiting_time" in self._obs_terms or "diff_waiting_time" in self._weights
                           or self._hook_reward is not None or self._hook_obs is not None)

    def _setup_timing(self):
        """SUMO steps per env step: one signal decision, or with learning vehicles one vehicle
        action interval; signals then decide every `_per_decision`-th env step (between, their
        mask allows only the green they show or go to)."""
        if self._veh is None:
            self._env_sub = self._n_sub
            self._per_decision = 1
            return
        self._env_sub = self._veh.n_sub
        self._per_decision = 1
        if self._signals:
            m = _multiple(self.decision_interval, self._veh.action_interval, "signals.decision_interval",
                          "vehicles.action_interval")
            self._per_decision = max(1, m)

    def _setup_spaces(self):
        P = [len(s.greens) for s in self._signals]
        L = [len(s.lanes_in) for s in self._signals]
        shared = self._sig["grouping"] == "shared"
        # Shared: every block padded to the widest signal's (the phase one-hot to the most
        # greens, each lane term to the most lanes), so one index means one thing to the
        # shared actor.
        self._block_pad = (max(P), max(L)) if shared and P else None
        lows, highs = [], []
        for s, p, l in zip(self._signals, P, L):
            if shared:
                p, l = max(P), max(L)
            lo, hi = [], []
            for t in self._obs_terms:
                n = {"phase": p, "min_green": 1, "time_in_phase": 1}.get(t, l)
                lo += [0.0] * n
                hi += [10.0 if t == "waiting_time" else 1.0] * n
            lo += [-math.inf] * self._hook_obs_width
            hi += [math.inf] * self._hook_obs_width
            lows.append(lo)
            highs.append(hi)
        self._obs_width_own = [len(lo) for lo in lows]
        if shared:
            self._n_actions = [max(P)] * len(P)
            self._groups = ["signals"] * len(P)
        else:
            self._n_actions = P
            layouts = sorted(set(zip(P, L)))
            self._groups = ["signals" if len(layouts) == 1 else f"signals-{p}p{l}l" for p, l in zip(P, L)]
        self._obs_width = [len(lo) for lo in lows]
        self._obs_spaces = [{"kind": "box", "shape": [len(lo)], "low": [_bound(v) for v in lo],
                             "high": [_bound(v) for v in hi]} for lo, hi in zip(lows, highs)]
        self._act_spaces = [{"kind": "discrete", "n": int(n)} for n in self._n_actions]
        self._n_signals = len(self._signals)
        self.agents = list(self._signal_ids)
        if self._veh is not None:
            # Vehicle slots follow the signals: one group `vehicles`.
            obs, act = self._veh.spaces(_bound)
            self.agents += self._veh.slots
            self._obs_spaces += obs
            self._act_spaces += act
            self._groups += ["vehicles"] * len(self._veh.slots)

    # -- episodes ----------------------------------------------------------------------------

    def spec(self):
        """The agents, their spaces and groups (JSON form; infinite bounds as "inf"/"-inf")."""
        return {"name": self.name, "agents": list(self.agents), "observation_spaces": self._obs_spaces,
                "action_spaces": self._act_spaces, "groups": list(self._groups),
                # Vehicles come and go: steps with no vehicle on the road belong to the episode.
                "idle_steps": self._veh is not None}

    def _draw_parameters(self, rng):
        out = {}
        for name in sorted(self._params):
            p = self._params[name]
            if p[0] == "range":
                out[name] = float(rng.uniform(p[1], p[2]))
            else:
                out[name] = p[1][int(rng.integers(len(p[1])))]
        return out

    def _episode_args(self, sumo_seed, params, rt_seed):
        """SUMO's load arguments of one episode (writes its demand files into the temp dir)."""
        horizon_end = self.begin + self.warmup + self.horizon
        routes = list(self._cfg_routes) + list(self._dem["route_files"])
        if self._flows:
            path = os.path.join(self._tmp, "flows.rou.xml")
            with open(path, "w") as fh:
                fh.write(flows_to_routes(self._flows, params, horizon_end))
            routes.append(path)
        if self._random_trips:
            routes.append(self._random_trips_file(params, rt_seed, horizon_end))
        user = list(self._sim["sumo_args"])
        have = _user_options(user)
        s = self._sim
        opts = [("--seed", str(sumo_seed)), ("--step-length", repr(self.step_length)),
                ("--time-to-teleport", repr(float(s["time_to_teleport"]))),
                ("--collision.action", s["collision_action"]),
                ("--collision.check-junctions", "true" if s["collision_check_junctions"] else "false"),
                ("--max-depart-delay", repr(float(s["max_depart_delay"]))),
                ("--no-step-log", "true"),
                # Arrived vehicles stay queryable for one step: their final time loss is exact.
                ("--keep-after-arrival", repr(self.step_length)),
                # Accumulated waiting time over the whole episode (SUMO's default forgets after 100 s).
                ("--waiting-time-memory", repr(max(100.0, self.warmup + self.horizon + self.step_length)))]
        if self._veh is not None:
            # Learning vehicles collide and brake hard by design (the metrics count both): SUMO's
            # warning for each would flood the training log. `--no-warnings false` in sumo_args
            # brings them back.
            opts.append(("--no-warnings", "true"))
        scale = self._dem["scale"]
        scale = _resolve(scale, params, "demand.scale")
        if scale != 1.0:
            opts.append(("--scale", repr(scale)))
        args = self._base_args()
        if routes:
            args += ["--route-files", ",".join(routes)]
        for k, v in opts:
            if k not in have:
                args += [k, v]
        return args + user

    def _random_trips_file(self, params, seed, horizon_end):
        rt = self._random_trips
        out = os.path.join(self._tmp, "random.trips.xml")
        script = os.path.join(SUMO_HOME, "tools", "randomTrips.py")
        period = _resolve(rt["period"], params, "demand.random_trips.period")
        if period <= 0:
            raise SumoConfigError(f"demand.random_trips.period: must be > 0, got {period:g}")
        cmd = [sys.executable, script, "-n", self.net_file, "-o", out, "--seed", str(seed),
               "-b", _fmt(self.begin), "-e", _fmt(horizon_end), "-p", repr(period),
               "--fringe-factor", repr(_resolve(rt["fringe_factor"], params, "demand.random_trips.fringe_factor")),
               "--min-distance", repr(_resolve(rt["min_distance"], params, "demand.random_trips.min_distance")),
               "--prefix", "rt"]
        extra = [str(a) for a in rt["args"]]
        for a in extra:
            if a.split("=", 1)[0] in ("--seed", "-s", "-o", "--output-trip-file", "-n", "--net-file", "-b", "--begin",
                                     "-e", "--end", "-p", "--period", "--fringe-factor", "--min-distance", "--prefix"):
                raise SumoConfigError(f"demand.random_trips.args: {a} is set by the adapter (the seed from the episode, "
                                      "the rest from the random_trips fields); leave it out")
        if "--validate" not in extra:
            cmd.append("--validate")  # drops trips without a route (SUMO would stop on them)
        self._run_tool(cmd + extra, "demand.random_trips")
        return out

    def _load_episode(self, rng, seed_for_sumo, extra=()):
        params = self._draw_parameters(rng)
        rt_seed = int(rng.integers(0, 2**31)) if self._random_trips else 0
        args = self._episode_args(seed_for_sumo, params, rt_seed) + list(extra)
        self._last_args = args
        with _Stderr() as err:
            try:
                libsumo.simulation.load(args)
                exc = None
            except Exception as e:  # noqa: BLE001 - reported with SUMO's own message
                exc = e
        if exc is not None:
            msg = _sumo_message(err.text, exc)
            field = "simulation.sumo_args"
            for i, p in enumerate(self._dem["route_files"]):
                if p in msg or os.path.basename(p) in msg:
                    field = f"demand.route_files[{i}]"
            if "flows.rou.xml" in msg:
                field = "demand.flows"
            elif "random.trips.xml" in msg:
                field = "demand.random_trips"
            elif self._sumocfg and (self._sumocfg in msg or any(os.path.basename(p) in msg for p in self._cfg_routes)):
                field = "network.sumocfg"
            # A failed load leaves libsumo unusable (a step would crash the process): restart it.
            with _Stderr():
                try:
                    libsumo.start(["sumo"] + self._base_args() + ["--no-step-log", "true"])
                except Exception:  # noqa: BLE001
                    pass
            raise SumoConfigError(f"{field}: SUMO cannot load the episode: {msg}")
        return params

    def reset(self, seed=None):
        """Loads a new episode, runs the warm-up, takes over the signals.

        seed: 64-bit int or None (continue with the adapter's RNG). Returns (agents, metrics):
        per agent (flags, reward 0, observation, mask), metrics {}.
        """
        self._episode_open = False  # until this reset succeeds
        self.active = []
        if seed is not None:
            self._rng = np.random.default_rng(int(seed) & 0xFFFFFFFFFFFFFFFF)
            sumo_seed = _sumo_seed(seed)
        else:
            sumo_seed = int(self._rng.integers(0, 2**31))
        params = self._load_episode(self._rng, sumo_seed)
        self._episode_seed = sumo_seed
        self._episode_params = params
        dt = self.step_length
        if self._warmup_steps:
            libsumo.simulationStep(self.begin + self._warmup_steps * dt)
        self._t0 = self.begin + self._warmup_steps * dt     # simulation clock (s) of agent time 0
        self._t_end = self._t0 + self.horizon
        self._now = libsumo.simulation.getTime()
        self._decisions = 0
        # Vehicle tracking.
        self._types = {}
        self._vinfo = {}       # vid -> (decel m/s^2, max speed m/s, length m, width m, height m)
        self._trips = {}       # window vid -> [depart s, depart delay s] (+ [arrival s, time loss s, waiting s])
        self._braking = set()
        self._wait_split = {}  # vid -> {lane: accumulated waiting time spent on it (s)}
        self._counts = {"teleports": 0, "collisions": 0, "emergency_braking": 0, "halting_sum": 0, "steps": 0}
        for v in libsumo.vehicle.getIDList():
            self._track_vehicle(v, in_window=False)
        self._res = self._read_vehicles()
        # Signals.
        control = self._sig["control"]
        for s in self._signals:
            p = self._follow_program(s)
            s.pending = []
            if s.phase_green[p] is None:
                if control != "fixed-time":
                    # Finish the program's transition as the program would have shown it.
                    rest = _steps_up(libsumo.trafficlight.getNextSwitch(s.id) - self._now, dt)
                    s.pending = [s.phase_states[p]] * max(rest, 0)
                    q = (p + 1) % len(s.phase_states)
                    while s.phase_green[q] is None:
                        s.pending += [s.phase_states[q]] * _steps_up(s.phase_durations[q], dt)
                        q = (q + 1) % len(s.phase_states)
            s.shown = None
            if control != "fixed-time":
                state = s.pending[0] if s.pending else s.greens[s.current]
                libsumo.trafficlight.setRedYellowGreenState(s.id, state)
                s.shown = state
            s.throughput = 0
            s.emergency = set()
            s.terms = []
            s.sums = {}
            s.plan = None
            s.plan_at = 0
        if self._hook_reset is not None:
            self._hook_reset(libsumo, {"seed": sumo_seed, "parameters": dict(params), "time_s": self._now,
                                       "warmup_s": self.warmup})
            # The hook may have added, moved or removed vehicles.
            for v in libsumo.vehicle.getIDList():
                if v not in self._vinfo:
                    self._track_vehicle(v, in_window=False)
            self._res = self._read_vehicles()
        lanes = self._lane_stats()
        for s, w in zip(self._signals, lanes["wait_per_signal"]):
            s.prev_wait = w
        obs = self._observations(lanes)
        self.active = list(self._signal_ids)
        self._episode_open = True
        out = []
        for a, s in enumerate(self._signals):
            s.mask = self._mask(s, a)
            out.append((ACTIVE, 0.0, obs[a], s.mask.copy()))
        if self._veh is not None:
            # No vehicle is an agent at the start: they join as they depart.
            self._veh.reset(sumo_seed, self._t0, self._t_end, self._vinfo)
            out += [(0, 0.0, None, None)] * len(self._veh.slots)
        return out, {}

    @staticmethod
    def _read_vehicles():
        get_speed, get_lane = libsumo.vehicle.getSpeed, libsumo.vehicle.getLaneID
        return {v: (get_speed(v), get_lane(v)) for v in libsumo.vehicle.getIDList()}

    def _track_vehicle(self, v, in_window=True):
        """Records a vehicle's type facts (just departed) and, when its intended departure lies
        in the episode's window, its departure."""
        tid = libsumo.vehicle.getTypeID(v)
        info = self._types.get(tid)
        if info is None:
            vt = libsumo.vehicletype
            info = (vt.getDecel(tid), vt.getMaxSpeed(tid), vt.getLength(tid), vt.getWidth(tid), vt.getHeight(tid))
            self._types[tid] = info
        self._vinfo[v] = info
        if in_window:
            dep = libsumo.vehicle.getDeparture(v)
            delay = libsumo.vehicle.getDepartDelay(v)
            intended = dep - delay
            if self._t0 - 1e-6 <= intended < self._t_end - 1e-6:
                self._trips[v] = [dep, delay]

    def _sumo_step(self):
        """One SUMO step of agent time with the per-step bookkeeping (departures, arrivals,
        teleports, collisions, halting, emergency braking, junction throughput)."""
        veh = self._veh
        if veh is not None:
            veh.before_sumo_step(self._res)
        libsumo.simulationStep()
        sim = libsumo.simulation
        self._now = now = sim.getTime()
        for v in sim.getDepartedIDList():
            self._track_vehicle(v)
            if veh is not None:
                veh.departed(v, now)
        arrived = sim.getArrivedIDList()
        col = sim.getCollisions()
        if arrived:
            # SUMO lists the vehicles its collision action `remove` took off the road as arrived:
            # their trip ends there, but they did not arrive.
            crashed = {v for x in col for v in (x.collider, x.victim)} if col else ()
            for v in arrived:
                self._vinfo.pop(v, None)
                rec = self._trips.get(v)
                if rec is not None and len(rec) == 2:
                    try:  # kept one step after arrival (--keep-after-arrival)
                        rec += [now - self.step_length, libsumo.vehicle.getTimeLoss(v),
                                libsumo.vehicle.getAccumulatedWaitingTime(v)]
                    except libsumo.TraCIException:
                        rec += [now - self.step_length, 0.0, 0.0]
                    if v in crashed:
                        rec.append("removed")
        c = self._counts
        jumped = starting_teleports = sim.getStartingTeleportIDList()
        c["teleports"] += len(jumped)
        ended = sim.getEndingTeleportIDList()
        if ended:
            jumped = set(jumped) | set(ended)
        if col:
            c["collisions"] += len(col)
        prev = self._res
        res = {}
        self._res = res
        halting = 0
        braking = set()
        prev_braking = self._braking
        owner = self._in_owner
        vinfo = self._vinfo
        signals = self._signals
        dt = self.step_length
        get_speed, get_lane = libsumo.vehicle.getSpeed, libsumo.vehicle.getLaneID
        for v in libsumo.vehicle.getIDList():
            sp = get_speed(v)
            lane = get_lane(v)
            res[v] = (sp, lane)
            if sp < HALTING_SPEED:
                halting += 1
            p = prev.get(v)
            if p is None or not lane or (jumped and v in jumped):  # just departed, teleporting
                continue
            drop = p[0] - sp
            if drop > 0.0:
                info = vinfo.get(v)
                if info is not None and drop > (info[0] + EMERGENCY_MARGIN) * dt:
                    braking.add(v)
                    a = owner.get(lane)
                    if a is None:
                        a = owner.get(p[1])
                    if a is not None:
                        signals[a].emergency.add(v)
            if p[1] != lane:
                a = owner.get(p[1])
                if a is not None and owner.get(lane) != a:
                    signals[a].throughput += 1
        c["emergency_braking"] += len(braking - prev_braking)
        self._braking = braking
        c["halting_sum"] += halting
        c["steps"] += 1
        if veh is not None:
            veh.after_sumo_step(prev, res, arrived, starting_teleports, col)
        if self.sumo_step_listener is not None:
            self.sumo_step_listener(self)

    def _lane_stats(self):
        """Per indexed lane: vehicles, halting, approaching, sum of speed/allowed speed, and
        accumulated waiting (s); from the last step's vehicle data (lane positions and waiting
        times read here, for the vehicles on these lanes only, when a term needs them)."""
        n = len(self._lanes)
        count = np.zeros(n)
        halting = np.zeros(n)
        approaching = np.zeros(n)
        speed_ratio = np.zeros(n)
        wait = np.zeros(n)
        index = self._lane_index
        length = self._lane_length
        incoming = self._lane_is_in
        dist = self.approach_distance
        need_wait = self._need_wait
        need_pos = self._need_pos
        get_wait = libsumo.vehicle.getAccumulatedWaitingTime
        wait_split = self._wait_split
        get_pos = libsumo.vehicle.getLanePosition
        # average_speed as sumo-rl has it: speed / the vehicle's allowed speed on its lane
        # (the limit times its speed factor, at most its type's maximum).
        need_allowed = "average_speed" in self._weights
        get_allowed = libsumo.vehicle.getAllowedSpeed
        for v, r in self._res.items():
            i = index.get(r[_LANE])
            if i is None:
                continue
            sp = r[_SPEED]
            count[i] += 1
            if sp < HALTING_SPEED:
                halting[i] += 1
            elif need_pos and incoming[i] and length[i] - get_pos(v) <= dist:
                approaching[i] += 1
            if incoming[i]:
                if need_allowed:
                    allowed = get_allowed(v)
                    speed_ratio[i] += sp / allowed if allowed > 0 else 1.0
                if need_wait:
                    # The part of the vehicle's accumulated waiting time spent on this lane (as
                    # sumo-rl counts it): what it waited upstream stays with the upstream lane,
                    # so a signal is not charged for the queue its neighbour released.
                    acc = get_wait(v)
                    split = wait_split.get(v)
                    if split is None:
                        wait_split[v] = split = {}
                    here = r[_LANE]
                    split[here] = acc - sum(w for lane, w in split.items() if lane != here)
                    wait[i] += split[here]
        if need_wait and len(wait_split) > 2 * len(self._res) + 64:
            for v in [v for v in wait_split if v not in self._res]:
                del wait_split[v]
        wps = [float(wait[s.in_idx].sum()) for s in self._signals]
        return {"count": count, "halting": halting, "approaching": approaching, "speed_ratio": speed_ratio,
                "wait": wait, "wait_per_signal": wps}

    def _hook_state(self, lanes):
        sigs = {}
        for s in self._signals:
            sigs[s.id] = {"green_phase": s.current, "time_in_green_s": s.time_in_green,
                          "lanes": {l: {"vehicles": int(lanes["count"][i]), "halting": int(lanes["halting"][i]),
                                        "waiting_time_s": float(lanes["wait"][i]),
                                        "mean_speed_m_s": self._mean_speed(l),
                                        "length_m": float(self._lane_length[i])}
                                    for l, i in zip(s.lanes_in, s.in_idx)}}
        return _freeze({"time_s": self._now - self._t0, "sim_time_s": self._now, "signals": sigs})

    @staticmethod
    def _mean_speed(lane):
        return float(libsumo.lane.getLastStepMeanSpeed(lane))

    def _observations(self, lanes, state=None):
        hook_obs = None
        if self._hook_obs is not None:
            state = state if state is not None else self._hook_state(lanes)
            hook_obs = self._hook_obs(state)
        out = []
        for a, s in enumerate(self._signals):
            parts = []
            idx = s.in_idx
            for t in self._obs_terms:
                if t == "phase":
                    one = np.zeros(len(s.greens))
                    one[s.current] = 1.0
                    parts.append(one)
                elif t == "min_green":
                    parts.append([0.0 if (s.pending or s.time_in_green < self.min_green) else 1.0])
                elif t == "time_in_phase":
                    parts.append([min(max(s.time_in_green / self.max_green, 0.0), 1.0)])
                elif t == "density":
                    parts.append(np.clip(lanes["count"][idx] / s.capacity, 0.0, 1.0))
                elif t == "queue":
                    parts.append(np.clip(lanes["halting"][idx] / s.capacity, 0.0, 1.0))
                elif t == "approaching":
                    cap = max(self.approach_distance / VEHICLE_SPACE, 1e-9)
                    parts.append(np.clip(lanes["approaching"][idx] / cap, 0.0, 1.0))
                elif t == "waiting_time":
                    parts.append(np.clip(lanes["wait"][idx] / 100.0, 0.0, 10.0))
            if hook_obs is not None:
                if s.id not in hook_obs:
                    raise AgentError(s.id, f"hooks.observation: returned nothing for traffic light `{s.id}`")
                h = np.asarray(hook_obs[s.id], dtype=np.float64).ravel()
                if h.size != self._hook_obs_width:
                    raise AgentError(s.id, f"hooks.observation: {h.size} numbers for `{s.id}`, "
                                           f"hooks.observation_width is {self._hook_obs_width}")
                parts.append(h)
            if self._block_pad is not None:
                widths = [{"phase": self._block_pad[0], "min_green": 1, "time_in_phase": 1}.get(t, self._block_pad[1])
                          for t in self._obs_terms]
                parts = [np.pad(np.asarray(p, dtype=np.float64), (0, w - len(p))) for p, w in zip(parts, widths)] + \
                    parts[len(widths):]
            vec = np.concatenate([np.asarray(p, dtype=np.float64) for p in parts]) if parts else np.zeros(0)
            out.append(vec.astype(np.float32))
        return out

    @staticmethod
    def _follow_program(s):
        """Takes the green the signal's own program shows (or, in a transition, leads to) as its
        current one, with its time in green; returns the program's phase index."""
        p = libsumo.trafficlight.getPhase(s.id)
        if s.phase_green[p] is not None:
            s.current = s.phase_green[p]
            s.time_in_green = float(libsumo.trafficlight.getSpentDuration(s.id))
        else:
            s.current = s.phase_green[s.phase_next[p]]
            s.time_in_green = 0.0
        return p

    def _mask(self, s, a, decides=True):
        """Allowed next greens: only the current one below min_green (or while a transition
        runs, or when the next env step is not a decision: `decides` false); every other one when
        keeping the current green one more decision interval would make it last longer than
        max_green; else all; fixed-time: all (actions are ignored)."""
        m = np.zeros(self._n_actions[a], dtype=bool)
        P = len(s.greens)
        control = self._sig["control"]
        if control == "fixed-time":
            m[:P] = True
        elif not decides or s.pending or s.time_in_green < self.min_green - 1e-9:
            m[s.current] = True
        elif s.time_in_green + self.decision_interval > self.max_green + 1e-9:
            m[:P] = True
            m[s.current] = False
        else:
            m[:P] = True
        return m

    def _transition(self, s, target):
        """States to show for the coming interval: yellow, all-red (if the program has one
        after the current green), then the target green; or the current green throughout.
        Yellow: the current green with each G/g turned y whose link is not green in the target;
        all-red: the same with r. Links green in both stay as they are throughout."""
        n = self._n_sub
        plan = []
        if s.pending:
            plan = s.pending[:n]
            s.pending = s.pending[n:]
        elif target != s.current:
            A, B = s.greens[s.current], s.greens[target]
            yellow = "".join("y" if c in "Gg" and B[i] not in "Gg" else c for i, c in enumerate(A))
            allred = "".join("r" if c in "Gg" and B[i] not in "Gg" else c for i, c in enumerate(A))
            if yellow != A:
                plan = [yellow] * s.yellow_steps[s.current] + [allred] * s.allred_steps[s.current]
            # else no link loses its green (e.g. protected left -> through with permissive left):
            # nothing to clear, the target green starts at once.
            s.current = target
            s.time_in_green = 0.0
        rest = n - len(plan)
        return plan + [s.greens[s.current]] * rest, rest

    def _check_actions(self, actions):
        """The signals' actions (the first numbers; stride 1), checked against their masks."""
        a = np.asarray(actions, dtype=np.float64).ravel()
        if a.size != len(self.agents):
            raise ValueError(f"{a.size} action numbers for {len(self.agents)} agents of stride 1")
        out = []
        enforce = self._sig["control"] == "agents"
        for k, s in enumerate(self._signals):
            v = a[k]
            n = self._n_actions[k]
            if not math.isfinite(v) or v != int(v) or not 0 <= v < n:
                raise AgentError(s.id, f"action {v} is not in Discrete({n})")
            v = int(v)
            if enforce and not s.mask[v]:
                raise AgentError(s.id, f"action {v} is masked out (allowed: {np.flatnonzero(s.mask).tolist()})")
            out.append(v)
        return out

    def _max_pressure_choice(self, s, a, counts):
        pressure = s.pressure_matrix @ counts
        allowed = np.flatnonzero(s.mask[:len(s.greens)])
        best = max(pressure[k] for k in allowed)
        if s.mask[s.current] and pressure[s.current] >= best - 1e-9:
            return s.current
        return int(next(k for k in allowed if pressure[k] >= best - 1e-9))

    def step(self, actions):
        """One env step: one signal decision interval, or with learning vehicles one vehicle
        action interval (signals then decide every `_per_decision`-th step). actions: float
        array, one number per agent (stride 1): a signal's green index, a vehicle's action.

        Returns (agents, metrics, ended): per agent (flags, reward, observation, mask[, life]);
        metrics (the episode's, see `_episode_metrics`) and ended true only in the step that
        ends the episode (the horizon).
        """
        if not self._episode_open:
            raise RuntimeError("step without a running episode: call reset first")
        chosen = self._check_actions(actions)
        veh = self._veh
        if veh is not None:
            veh.start_step()
            veh.apply(actions, self._n_signals, 1, AgentError)
            # No vehicle joins in the episode's last step: a life must act before it ends.
            veh.last_step = self._decisions + 1 >= self._episode_decisions
        control = self._sig["control"]
        decides = self._decisions % self._per_decision == 0
        if decides:
            if control == "max-pressure":
                counts = self._lane_stats()["count"]
                chosen = [self._max_pressure_choice(s, a, counts) for a, s in enumerate(self._signals)]
            for a, s in enumerate(self._signals):
                # The decision interval's states, shown env step by env step.
                s.plan = None if control == "fixed-time" else self._transition(s, chosen[a])
                s.plan_at = 0
        for s in self._signals:
            s.throughput = 0
            s.emergency = set()
        dt = self.step_length
        n_env = self._env_sub
        for k in range(n_env):
            for s in self._signals:
                if s.plan is not None:
                    st = s.plan[0][s.plan_at + k]
                    if st != s.shown:
                        libsumo.trafficlight.setRedYellowGreenState(s.id, st)
                        s.shown = st
            self._sumo_step()
        for s in self._signals:
            if s.plan is None:
                self._follow_program(s)
            else:
                # Steps of this env step that showed the green the plan leads to.
                green_from = self._n_sub - s.plan[1]
                shown_green = sum(1 for i in range(s.plan_at, s.plan_at + n_env) if i >= green_from)
                s.time_in_green += shown_green * dt
                s.plan_at += n_env
        self._decisions += 1
        next_decides = self._decisions % self._per_decision == 0
        lanes = self._lane_stats()
        state = None
        if self._hook_reward is not None or self._hook_obs is not None:
            state = self._hook_state(lanes)
        rewards = self._rewards(lanes, state)
        obs = self._observations(lanes, state)
        done = self._decisions >= self._episode_decisions
        flags = ACTIVE | (TRUNCATED if done else 0)
        out = []
        for a, s in enumerate(self._signals):
            s.mask = self._mask(s, a, next_decides)
            out.append((flags, rewards[a], obs[a], s.mask.copy()))
        if veh is not None:
            out += veh.finish(self._now, self._res, done)
        self.active = list(self._signal_ids) + [veh.slots[k] for k, life in enumerate(veh.lives)
                                                 if life is not None] if veh is not None else list(self._signal_ids)
        metrics = {}
        if done:
            metrics = self._episode_metrics()
            self.active = []
            self._episode_open = False
        return out, metrics, done

    def _rewards(self, lanes, state):
        hook = self._hook_reward(state) if self._hook_reward is not None else None
        out = []
        for s in self._signals:
            terms = []
            idx = s.in_idx
            for t in self._weights:
                if t == "diff_waiting_time":
                    cur = lanes["wait_per_signal"][self._signals.index(s)]
                    v = (s.prev_wait - cur) / 100.0
                    s.prev_wait = cur
                elif t == "queue":
                    v = -float(lanes["halting"][idx].sum())
                elif t == "pressure":
                    v = float(lanes["count"][s.out_idx].sum() - lanes["count"][idx].sum())
                elif t == "average_speed":
                    n = lanes["count"][idx].sum()
                    v = float(lanes["speed_ratio"][idx].sum() / n) if n > 0 else 1.0
                elif t == "throughput":
                    v = float(s.throughput)
                else:  # emergency_stops
                    v = float(-len(s.emergency))
                terms.append((t, v))
            total = sum(self._weights[t] * v for t, v in terms)
            if hook is not None:
                if s.id not in hook:
                    raise AgentError(s.id, f"hooks.reward: returned nothing for traffic light `{s.id}`")
                h = float(hook[s.id])
                if not math.isfinite(h):
                    raise AgentError(s.id, f"hooks.reward: {h} for `{s.id}` is not finite")
                terms.append(("hook", h))
                total += h
            s.terms = terms
            for t, v in terms:
                s.sums[t] = s.sums.get(t, 0.0) + v
            out.append(float(total))
        return out

    def _episode_metrics(self):
        """Episode metrics over the vehicles whose intended departure lies in agent time
        [0, horizon) (s): delays and waits in s, throughput in veh/h, counts in vehicles."""
        now = self._now
        delays, waits, travel = [], [], []
        time_loss = {}  # window vid -> time loss (s), at arrival or now
        arrived = departed = 0
        for v, rec in self._trips.items():
            departed += 1
            if len(rec) >= 5:
                if len(rec) == 5:  # arrived; else a collision removed it (its time loss then)
                    arrived += 1
                    travel.append(rec[2] - rec[0])
                delays.append(rec[3] + rec[1])
                waits.append(rec[4])
                time_loss[v] = rec[3]
            else:
                try:
                    tl = libsumo.vehicle.getTimeLoss(v)
                    wt = libsumo.vehicle.getAccumulatedWaitingTime(v)
                except libsumo.TraCIException:  # removed without arriving (a hook)
                    tl, wt = 0.0, 0.0
                delays.append(tl + rec[1])
                waits.append(wt)
                time_loss[v] = tl
        not_inserted = 0
        for v in libsumo.simulation.getPendingVehicles():
            d = libsumo.vehicle.getDepartDelay(v)
            intended = now - d
            if self._t0 - 1e-6 <= intended < self._t_end - 1e-6:
                not_inserted += 1
                delays.append(d)
        c = self._counts
        m = {
            "mean_delay_s": float(np.mean(delays)) if delays else 0.0,
            "mean_waiting_s": float(np.mean(waits)) if waits else 0.0,
            "mean_travel_time_s": float(np.mean(travel)) if travel else 0.0,
            "throughput_per_h": arrived * 3600.0 / self.horizon,
            "mean_queue": c["halting_sum"] / c["steps"] if c["steps"] else 0.0,
            "teleports": float(c["teleports"]),
            "collisions": float(c["collisions"]),
            "emergency_braking": float(c["emergency_braking"]),
            "arrived": float(arrived),
            "departed": float(departed),
            "not_inserted": float(not_inserted),
        }
        if self._veh is not None:
            # SUMO's collisions and those only the learners' box check found (see
            # macrpo_sumo_vehicles).
            m["collisions"] += float(self._veh.box_only_collisions())
        m["collisions_per_1000_vehicles"] = 1000.0 * m["collisions"] / departed if departed else 0.0
        if self._signals:
            terms = list(self._weights) + (["hook"] if self._hook_reward is not None else [])
            for t in terms:
                m[f"reward_{t}"] = float(np.mean([s.sums.get(t, 0.0) for s in self._signals]))
        if self._veh is not None:
            m.update(self._veh.metrics(time_loss))
        return m

    # -- recordings --------------------------------------------------------------------------

    def scene(self):
        """The current state for recordings (JSON form; positions in network metres, yaw in
        radians about z from +x), or None before the first reset."""
        if not getattr(self, "_episode_open", False) and not self.active and not hasattr(self, "_t0"):
            return None
        objects = []
        for lane, pts, width in self._scene_lanes:
            internal = lane.startswith(":")
            objects.append({"id": f"lane/{lane}", "shape": {"Line": {"points": pts, "thickness": width * (0.6 if internal else 0.9),
                                                                      "closed": False}},
                            "position": [0.0, 0.0, 0.0], "yaw": 0.0,
                            "color": [0.45, 0.45, 0.45, 0.6] if internal else [0.3, 0.3, 0.3, 1.0], "label": None})
        colors = {"G": [0.0, 0.9, 0.0, 1.0], "g": [0.0, 0.55, 0.0, 1.0], "y": [1.0, 0.8, 0.0, 1.0],
                  "Y": [1.0, 0.8, 0.0, 1.0], "u": [1.0, 0.5, 0.0, 1.0], "r": [0.9, 0.0, 0.0, 1.0],
                  "s": [0.6, 0.0, 0.3, 1.0], "o": [0.5, 0.5, 0.5, 1.0], "O": [0.7, 0.7, 0.7, 1.0]}
        for s, pts in zip(self._signals, self._scene_links):
            state = libsumo.trafficlight.getRedYellowGreenState(s.id)
            for i, p in enumerate(pts):
                if p is None or i >= len(state):
                    continue
                objects.append({"id": f"tls/{s.id}/{i}", "shape": {"Sphere": {"radius": 0.7}}, "position": p,
                                "yaw": 0.0, "color": colors.get(state[i], [1, 1, 1, 1]),
                                "label": s.id if i == 0 else None})
        learning = self._veh.by_vid if self._veh is not None else {}
        for v, r in self._res.items():
            try:
                x, y = libsumo.vehicle.getPosition(v)
                angle = libsumo.vehicle.getAngle(v)
            except libsumo.TraCIException:
                continue
            info = self._vinfo.get(v) or (4.5, 13.9, 5.0, 1.8, 1.5)
            length, width, height = info[2], info[3], info[4]
            yaw = math.radians(90.0 - angle)
            cx, cy = x - math.cos(yaw) * length / 2, y - math.sin(yaw) * length / 2
            halting = r[_SPEED] < HALTING_SPEED
            life = learning.get(v)
            if life is not None:  # a learning vehicle: green (darker when halting), its slot as label
                color = [0.0, 0.5, 0.1, 1.0] if halting else [0.1, 0.85, 0.2, 1.0]
            else:  # human-driven: blue, red when halting
                color = [0.9, 0.1, 0.1, 1.0] if halting else [0.2, 0.45, 0.95, 1.0]
            objects.append({"id": f"veh/{v}", "shape": {"Box": {"length": length, "width": width, "height": height}},
                            "position": [cx, cy, height / 2], "yaw": yaw, "color": color,
                            "label": None if life is None else self._veh.slots[life.slot]})
        terms = [[[t, float(v)] for t, v in s.terms] for s in self._signals]
        if self._veh is not None:
            terms += [[[t, float(v)] for t, v in slot_terms] for slot_terms in self._veh.reward_terms()]
        return {"time_s": float(self._now - self._t0), "objects": objects, "reward_terms": terms}

    def close(self):
        """Ends the simulation (SUMO writes its outputs) and removes the temp files."""
        atexit.unregister(self.close)
        if getattr(self, "_started", False):
            try:
                libsumo.close()
            except Exception:  # noqa: BLE001 - closing twice or after a failed load
                pass
            self._started = False
        self.active = []
        self._episode_open = False
        tmp = getattr(self, "_tmp", None)
        if tmp and os.path.isdir(tmp):
            shutil.rmtree(tmp, ignore_errors=True)
            self._tmp = None
