"""The traffic signals of the SUMO adapter (`[env.sumo.signals]`): each learning traffic light's
program (its green phases, the yellow and all-red after each), the lanes it controls, what it
may choose next (masks: min and max green), the states it shows between two greens, and the
choice of the baselines: the network's own program (fixed-time), SUMO's actuated logic on the
program's phases (actuated), the max-pressure and max-wave rules.

Signal control (control = "agents" / "max-pressure" / "max-wave"): the adapter shows states with
`trafficlight.setRedYellowGreenState`. Why not an own program logic: the states to show depend on
the action (which green follows which) and on the durations we insert, so a program would have
to be rebuilt or re-indexed at every switch; setting the state each time it changes is exact
(SUMO shows precisely the string we set until we set another) and costs one call per change.
With control = "fixed-time" nothing is set: the network's own programs run. With "actuated"
the program is replaced after the warm-up by SUMO's actuated logic on the same phases (each
green between min_green and max_green, extended while its detectors see vehicles; yellows of
yellow_time), which then runs on its own.

Choices made here where SUMO leaves the behaviour open:
- A switch in which no link loses its green (protected left -> through with permissive left)
  needs nothing cleared: the target green starts at once, with no yellow or all-red.
- Yellow keeps links that are green in both phases green; so does the all-red (the other
  links red), so no link ever goes green -> red without yellow. A yellow the program gives as
  4.5 s with 1 s steps is shown for 5 steps (rounded up to whole steps).
- If the warm-up ends inside a yellow/all-red of the program, the rest of that transition is
  shown as the program would, the green it leads to is the current one (time in green 0, so
  the first mask allows it alone); if it ends in a green, its time in green counts from the
  program's own start of it (trafficlight.getSpentDuration).
- fixed-time and actuated: masks allow every phase (nothing is decided); max-pressure and
  max-wave: the rule mask, the current phase kept on a tie, else the lowest index. In all,
  actions are checked for range only. Green phases also exclude states with `u` (red-yellow).
- max-pressure (Varaiya 2013, with lane vehicle counts as CityFlow's and PressLight's
  implementations have it): a green's pressure is the sum over its green links (movements
  l -> m) of the vehicles on l minus those on m. Sharing a lane's vehicles among its movements
  (Varaiya's movement queues under equal turning) and halting vehicles instead of all were
  both tried and lost on all six benchmark networks (scenarios/README.md, "The baselines"). max-wave: the
  most halting vehicles on the incoming lanes the green serves (each lane once).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import libsumo
import numpy as np
import numpy.typing as npt

from macrpo_adapter import AgentError, ConfigError
from macrpo_sumo_common import VEHICLE_SPACE, Config, steps_up

#: libsumo's type code of an actuated program logic (TRAFFICLIGHT_TYPE_ACTUATED).
ACTUATED = 3

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]
BoolArray = npt.NDArray[np.bool_]
Link = tuple[str, str, str]
"""A controlled link: (incoming lane, outgoing lane, via lane inside the junction)."""


@dataclass(frozen=True)
class SignalSettings:
    """The settings of `[env.sumo.signals]` the signals' rules read."""

    control: str
    """`agents`, `fixed-time`, `actuated`, `max-pressure` or `max-wave`."""
    decision_interval: float
    """Seconds between decisions."""
    n_sub: int
    """SUMO steps per decision."""
    yellow_time: float
    """Seconds of yellow (0: the program's)."""
    min_green: float
    max_green: float
    approach_distance: float
    step_length: float

    @property
    def program_runs(self) -> bool:
        """A program runs the signals (fixed-time, actuated): nothing is decided or shown."""
        return self.control in ("fixed-time", "actuated")

    @staticmethod
    def of(cfg: Config, step_length: float) -> SignalSettings:
        decision_interval = float(cfg["decision_interval"])
        return SignalSettings(control=str(cfg["control"]), decision_interval=decision_interval,
                              n_sub=round(decision_interval / step_length), yellow_time=float(cfg["yellow_time"]),
                              min_green=float(cfg["min_green"]), max_green=float(cfg["max_green"]),
                              approach_distance=float(cfg["approach_distance"]), step_length=step_length)


class Signal:
    """One controlled traffic light: its program's green phases and per-episode state."""

    def __init__(self, tls: str) -> None:
        self.id = tls
        self.greens: list[str] = []
        """Green phases: distinct program states with G/g and no y or u (program order)."""
        self.yellow_steps: list[int] = []
        """Per green: SUMO steps of yellow after it."""
        self.allred_steps: list[int] = []
        """Per green: SUMO steps of all-red after its yellow (0: none)."""
        self.phase_green: list[int | None] = []
        """Per program phase: its green index or None."""
        self.phase_next: list[int] = []
        """Per program phase: index of the next green phase in program order."""
        self.phase_states: list[str] = []
        self.phase_durations: list[float] = []
        self.lanes_in: list[str] = []
        """Controlled incoming lanes (deduplicated, in order)."""
        self.lanes_out: list[str] = []
        """Outgoing lanes of the controlled links."""
        self.links: list[list[Link]] = []
        """Per link index: its (in lane, out lane, via lane)s."""
        # Set by LaneIndex: indices of lanes_in and lanes_out among the indexed lanes, each
        # incoming lane's capacity (veh) and the pressure matrix (greens x indexed lanes).
        self.in_idx: IntArray = np.zeros(0, dtype=np.intp)
        self.out_idx: IntArray = np.zeros(0, dtype=np.intp)
        self.capacity: FloatArray = np.zeros(0)
        self.pressure_matrix: FloatArray = np.zeros((0, 0))
        self.wave_matrix: FloatArray = np.zeros((0, 0))
        """Greens x indexed lanes: 1 for each incoming lane with a link the green serves."""
        # Per episode.
        self.current = 0
        """The green shown (or the one a transition leads to)."""
        self.time_in_green = 0.0
        """Seconds the current green has been shown."""
        self.pending: list[str] = []
        """States still to show before `current` (a transition at reset)."""
        self.shown: str | None = None
        """The last state set with setRedYellowGreenState."""
        self.mask: BoolArray = np.zeros(0, dtype=bool)
        self.prev_wait = 0.0
        """Seconds of accumulated waiting on the incoming lanes at the last decision."""
        self.throughput = 0
        """Vehicles that left the incoming lanes into the junction this interval."""
        self.emergency: set[str] = set()
        """Vehicles braking hard on the incoming lanes this interval."""
        self.terms: list[tuple[str, float]] = []
        """(term, value) of the last reward (unweighted)."""
        self.sums: dict[str, float] = {}
        """Term -> episode sum."""
        self.plan: tuple[list[str], int] | None = None
        """(states of the decision interval, steps of its green), or None (the program runs)."""
        self.plan_at = 0
        """SUMO steps of the plan shown so far."""


@dataclass(frozen=True)
class Layout:
    """The signals' action spaces and agent groups (`signals.grouping`)."""

    n_actions: list[int]
    """Per signal: its actions (its greens; with `shared`, the most greens of any signal)."""
    groups: list[str]
    """Per signal: its group (`signals`, or with `layout` and signals of different layouts,
    `signals-<P>p<L>l`)."""
    pad: tuple[int, int] | None
    """With `shared`: (the most greens, the most incoming lanes) every observation block is
    zero-padded to, so one index means one thing to the shared actor; else None."""

    @staticmethod
    def of(signals: Sequence[Signal], grouping: str) -> Layout:
        P = [len(s.greens) for s in signals]
        L = [len(s.lanes_in) for s in signals]
        if grouping == "shared":
            if not P:
                return Layout([], [], None)
            return Layout([max(P)] * len(P), ["signals"] * len(P), (max(P), max(L)))
        layouts = sorted(set(zip(P, L, strict=True)))
        groups = ["signals" if len(layouts) == 1 else f"signals-{p}p{l}l" for p, l in zip(P, L, strict=True)]
        return Layout(P, groups, None)


def is_green(state: str) -> bool:
    return ("G" in state or "g" in state) and "y" not in state and "u" not in state


def is_allred(state: str) -> bool:
    return not any(c in "Gg" + "yYu" for c in state)


def read_signals(cfg: Config, settings: SignalSettings, vehicles_learn: bool, net_field: str) -> list[Signal]:
    """The learning signals (sorted by id) with their programs, from the network libsumo runs.
    With learning vehicles, a network without traffic lights simply has no signal agents."""
    all_tls = sorted(libsumo.trafficlight.getIDList())
    learn = bool(cfg["learn"]) and (bool(all_tls) or not vehicles_learn)
    if cfg["ids"] and not learn:
        raise ConfigError("signals.ids", "names signals, but the network has no traffic lights")
    ids = list(cfg["ids"] or all_tls) if learn else []
    if not all_tls and learn:
        raise ConfigError(net_field, "the network has no traffic lights")
    for t in ids:
        if t not in all_tls:
            raise ConfigError("signals.ids", f"no traffic light `{t}` in the network (it has: {', '.join(all_tls)})",
                              agent=t)
    return [_read_signal(t, settings) for t in sorted(ids)]


def _read_signal(t: str, settings: SignalSettings) -> Signal:
    s = Signal(t)
    program = libsumo.trafficlight.getProgram(t)
    logic = next((l for l in libsumo.trafficlight.getAllProgramLogics(t) if l.programID == program), None)
    if logic is None or not logic.phases:
        raise ConfigError("signals.ids", f"traffic light `{t}` has no program with phases", agent=t)
    s.phase_states = [p.state for p in logic.phases]
    s.phase_durations = [float(p.duration) for p in logic.phases]
    for st in s.phase_states:
        if is_green(st) and st not in s.greens:
            s.greens.append(st)
    if len(s.greens) < 2:
        raise ConfigError("signals.ids", f"traffic light `{t}` has {len(s.greens)} green phase(s) in program "
                                         f"`{program}`; an agent needs at least 2", agent=t)
    n_ph = len(s.phase_states)
    s.phase_green = [s.greens.index(st) if is_green(st) else None for st in s.phase_states]
    for p in range(n_ph):
        q = (p + 1) % n_ph
        while s.phase_green[q] is None:
            q = (q + 1) % n_ph
        s.phase_next.append(q)
    dt = settings.step_length
    # Yellow and all-red after each green, from the first program phase showing it.
    for k, st in enumerate(s.greens):
        p = s.phase_states.index(st)
        nxt = (p + 1) % n_ph
        prog_yellow = s.phase_durations[nxt] if "y" in s.phase_states[nxt] else None
        yellow = settings.yellow_time if settings.yellow_time > 0 else (prog_yellow if prog_yellow else 3.0)
        allred = 0.0
        if prog_yellow is not None:
            after = (nxt + 1) % n_ph
            if is_allred(s.phase_states[after]):
                allred = s.phase_durations[after]
        s.yellow_steps.append(steps_up(yellow, dt))
        s.allred_steps.append(steps_up(allred, dt))
        if s.yellow_steps[k] + s.allred_steps[k] >= settings.n_sub:
            raise ConfigError("signals.decision_interval",
                              f"{settings.decision_interval:g} s must exceed the yellow "
                              f"({s.yellow_steps[k] * dt:g} s) + all-red ({s.allred_steps[k] * dt:g} s) of "
                              f"traffic light `{t}`", agent=t)
    s.lanes_in = list(dict.fromkeys(libsumo.trafficlight.getControlledLanes(t)))
    s.links = [list(l) for l in libsumo.trafficlight.getControlledLinks(t)]
    s.lanes_out = list(dict.fromkeys(out for link in s.links for _in, out, _via in link if out))
    if not s.lanes_in:
        raise ConfigError("signals.ids", f"traffic light `{t}` controls no lanes", agent=t)
    return s


class LaneIndex:
    """Every lane an observation or reward of the signals reads, indexed once; sets each
    signal's lane indices, capacities and pressure matrix."""

    def __init__(self, signals: Sequence[Signal]) -> None:
        self.lanes: list[str] = list(dict.fromkeys(l for s in signals for l in s.lanes_in + s.lanes_out))
        self.index = {l: i for i, l in enumerate(self.lanes)}
        self.length: FloatArray = np.array([libsumo.lane.getLength(l) for l in self.lanes])
        self.is_in: BoolArray = np.zeros(len(self.lanes), dtype=bool)
        self.owner: dict[str, int] = {}
        """Incoming lane -> the index of the signal that controls it."""
        for a, s in enumerate(signals):
            s.in_idx = np.array([self.index[l] for l in s.lanes_in])
            s.out_idx = np.array([self.index[l] for l in s.lanes_out])
            s.capacity = np.maximum(self.length[s.in_idx] / VEHICLE_SPACE, 1e-9)
            for l in s.lanes_in:
                self.owner[l] = a
                self.is_in[self.index[l]] = True
            s.pressure_matrix, s.wave_matrix = movement_matrices(s.greens, s.links, self.index)


def movement_matrices(greens: Sequence[str], links: Sequence[Sequence[Link]],
                      index: Mapping[str, int]) -> tuple[FloatArray, FloatArray]:
    """Per green and indexed lane (`index`: lane -> column), the weights whose product with the
    lanes' vehicle counts gives max-pressure's pressure, and with their queues max-wave's wave.
    Pressure: per green link l -> m, +1 on l and -1 on m. Wave: 1 on each incoming lane with a
    green link."""
    pressure = np.zeros((len(greens), len(index)))
    wave = np.zeros((len(greens), len(index)))
    for k, st in enumerate(greens):
        for i, c in enumerate(st):
            if c in "Gg" and i < len(links):
                for lin, lout, _via in links[i]:
                    pressure[k, index[lin]] += 1.0
                    wave[k, index[lin]] = 1.0
                    if lout:
                        pressure[k, index[lout]] -= 1.0
    return pressure, wave


def link_points(s: Signal) -> list[list[float] | None]:
    """Per link of the signal, where recordings draw its light: a little into the junction along
    its via lane, else at the end of its incoming lane (None: the link index is unused)."""
    pts: list[list[float] | None] = []
    for link in s.links:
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
    return pts


def follow_program(s: Signal) -> int:
    """Takes the green the signal's own program shows (or, in a transition, leads to) as its
    current one, with its time in green; returns the program's phase index."""
    p: int = libsumo.trafficlight.getPhase(s.id)
    green = s.phase_green[p]
    if green is not None:
        s.current = green
        s.time_in_green = float(libsumo.trafficlight.getSpentDuration(s.id))
    else:
        nxt = s.phase_green[s.phase_next[p]]
        assert nxt is not None
        s.current = nxt
        s.time_in_green = 0.0
    return p


def start_episode(s: Signal, settings: SignalSettings, now: float) -> None:
    """Takes over the signal after the warm-up: its current green from the program, the rest of
    a transition of the program still to show, its state shown (unless fixed-time), its
    per-episode sums cleared."""
    dt = settings.step_length
    p = follow_program(s)
    s.pending = []
    if settings.control == "actuated":
        actuate(s, settings, p)
    if s.phase_green[p] is None and not settings.program_runs:
        # Finish the program's transition as the program would have shown it.
        rest = steps_up(libsumo.trafficlight.getNextSwitch(s.id) - now, dt)
        s.pending = [s.phase_states[p]] * max(rest, 0)
        q = (p + 1) % len(s.phase_states)
        while s.phase_green[q] is None:
            s.pending += [s.phase_states[q]] * steps_up(s.phase_durations[q], dt)
            q = (q + 1) % len(s.phase_states)
    s.shown = None
    if not settings.program_runs:
        state = s.pending[0] if s.pending else s.greens[s.current]
        libsumo.trafficlight.setRedYellowGreenState(s.id, state)
        s.shown = state
    s.throughput = 0
    s.emergency = set()
    s.terms = []
    s.sums = {}
    s.plan = None
    s.plan_at = 0


def mask(s: Signal, n_actions: int, settings: SignalSettings, decides: bool = True) -> BoolArray:
    """Allowed next greens: only the current one below min_green (or while a transition runs,
    or when the next env step is not a decision: `decides` false); every other one when keeping
    the current green one more decision interval would make it last longer than max_green; else
    all; fixed-time: all (actions are ignored). `n_actions`: the signal's action count (more
    than its greens when signals share one actor: those beyond are never allowed)."""
    m = np.zeros(n_actions, dtype=bool)
    P = len(s.greens)
    if settings.program_runs:
        m[:P] = True
    elif not decides or s.pending or s.time_in_green < settings.min_green - 1e-9:
        m[s.current] = True
    elif s.time_in_green + settings.decision_interval > settings.max_green + 1e-9:
        m[:P] = True
        m[s.current] = False
    else:
        m[:P] = True
    return m


def transition(s: Signal, target: int, n_sub: int) -> tuple[list[str], int]:
    """States to show for the coming decision interval (`n_sub` SUMO steps), and how many of
    them show the green they lead to: yellow, all-red (if the program has one after the current
    green), then the target green; or the current green throughout. Yellow: the current green
    with each G/g turned y whose link is not green in the target; all-red: the same with r.
    Links green in both stay as they are throughout."""
    plan: list[str] = []
    if s.pending:
        plan = s.pending[:n_sub]
        s.pending = s.pending[n_sub:]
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
    rest = n_sub - len(plan)
    return plan + [s.greens[s.current]] * rest, rest


def max_pressure_choice(s: Signal, vehicles: FloatArray) -> int:
    """The max-pressure baseline's green (Varaiya 2013): the allowed one of highest pressure,
    over its green links l -> m the vehicles on l minus those on m (`vehicles` per indexed
    lane)."""
    return _best_allowed(s, s.pressure_matrix @ vehicles)


def max_wave_choice(s: Signal, queues: FloatArray) -> int:
    """The max-wave (greedy) baseline's green: the allowed one whose incoming lanes hold the
    most halting vehicles."""
    return _best_allowed(s, s.wave_matrix @ queues)


def _best_allowed(s: Signal, value: FloatArray) -> int:
    """The allowed green of highest `value`: the current one on a tie, else the lowest index."""
    allowed = np.flatnonzero(s.mask[:len(s.greens)])
    best = max(value[k] for k in allowed)
    if s.mask[s.current] and value[s.current] >= best - 1e-9:
        return s.current
    return int(next(k for k in allowed if value[k] >= best - 1e-9))


def actuate(s: Signal, settings: SignalSettings, phase: int) -> None:
    """Replaces the signal's program by SUMO's actuated logic on its phases, from `phase` on:
    greens last min_green to max_green (extended while vehicles keep coming), yellows
    yellow_time (the program's when 0), other phases as in the program."""
    tl = libsumo.trafficlight
    phases = []
    for k, state in enumerate(s.phase_states):
        if s.phase_green[k] is not None:
            phases.append(tl.Phase(settings.min_green, state, settings.min_green, settings.max_green))
        else:
            d = settings.yellow_time if settings.yellow_time > 0 and "y" in state.lower() else s.phase_durations[k]
            phases.append(tl.Phase(d, state, d, d))
    tl.setProgramLogic(s.id, tl.Logic("macrpo-actuated", ACTUATED, phase, phases))


def check_actions(signals: Sequence[Signal], n_actions: Sequence[int], actions: npt.NDArray[np.float64],
                  enforce: bool) -> list[int]:
    """The signals' actions (the first numbers of `actions`, one each) as green indices, checked
    for range and, with `enforce` (control = agents), against their masks."""
    out = []
    for k, s in enumerate(signals):
        v = actions[k]
        n = n_actions[k]
        if not math.isfinite(v) or v != int(v) or not 0 <= v < n:
            raise AgentError(s.id, f"action {v} is not in Discrete({n})")
        i = int(v)
        if enforce and not s.mask[i]:
            raise AgentError(s.id, f"action {i} is masked out (allowed: {np.flatnonzero(s.mask).tolist()})")
        out.append(i)
    return out
