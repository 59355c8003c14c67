"""The signals' observation terms (`signals.observation`, the Rust enum `ObservationTerm`), one
function each in `TERMS`, and the observation hook's numbers appended to them.

A term is added here (its function and its `TERMS` entry: width, upper bound, what it needs of
the lanes) and as a variant of `ObservationTerm` in adapters/sumo/src/config.rs. Every term is
normalised to [0, high]; a signal's observation is its terms in the configured order, then the
hook's `hooks.observation_width` numbers (unbounded).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from macrpo_adapter import AgentError, Observation, Space, box
from macrpo_sumo_common import VEHICLE_SPACE, per_signal
from macrpo_sumo_lanes import APPROACHING, WAIT, LaneStats
from macrpo_sumo_signals import Layout, Signal, SignalSettings

Part = Sequence[float] | npt.NDArray[np.float64]
"""The numbers of one term."""


class Term(NamedTuple):
    """One observation term of a signal."""

    observe: Callable[[Signal, LaneStats, SignalSettings], Part]
    """Its numbers for a signal after a step."""
    width: Callable[[int, int], int]
    """How many numbers, from the signal's (green phases, incoming lanes)."""
    high: float = 1.0
    """Upper bound of each number (the lower one is 0)."""
    needs: frozenset[str] = frozenset()
    """What it reads of the lanes beyond vehicle and halting counts (macrpo_sumo_lanes)."""


def _per_green(greens: int, _lanes: int) -> int:
    return greens


def _one(_greens: int, _lanes: int) -> int:
    return 1


def _per_lane(_greens: int, lanes: int) -> int:
    return lanes


def phase(s: Signal, lanes: LaneStats, cfg: SignalSettings) -> Part:
    """One-hot of the current green (the next one during a transition)."""
    one = np.zeros(len(s.greens))
    one[s.current] = 1.0
    return one


def min_green(s: Signal, lanes: LaneStats, cfg: SignalSettings) -> Part:
    """1 when the current green may end (it has lasted min_green)."""
    return [0.0 if (s.pending or s.time_in_green < cfg.min_green) else 1.0]


def time_in_phase(s: Signal, lanes: LaneStats, cfg: SignalSettings) -> Part:
    """Seconds in the current green / max_green, in [0, 1]."""
    return [min(max(s.time_in_green / cfg.max_green, 0.0), 1.0)]


def density(s: Signal, lanes: LaneStats, cfg: SignalSettings) -> Part:
    """Per incoming lane: vehicles / its capacity (length / 7.5 m)."""
    return np.clip(lanes.count[s.in_idx] / s.capacity, 0.0, 1.0)


def queue(s: Signal, lanes: LaneStats, cfg: SignalSettings) -> Part:
    """Per incoming lane: halting vehicles / its capacity."""
    return np.clip(lanes.halting[s.in_idx] / s.capacity, 0.0, 1.0)


def approaching(s: Signal, lanes: LaneStats, cfg: SignalSettings) -> Part:
    """Per incoming lane: moving vehicles within approach_distance / (that distance / 7.5 m)."""
    cap = max(cfg.approach_distance / VEHICLE_SPACE, 1e-9)
    return np.clip(lanes.approaching[s.in_idx] / cap, 0.0, 1.0)


def waiting_time(s: Signal, lanes: LaneStats, cfg: SignalSettings) -> Part:
    """Per incoming lane: accumulated waiting time spent on it / 100 s, at most 10."""
    return np.clip(lanes.wait[s.in_idx] / 100.0, 0.0, 10.0)


TERMS: dict[str, Term] = {
    "phase": Term(phase, _per_green),
    "min_green": Term(min_green, _one),
    "time_in_phase": Term(time_in_phase, _one),
    "density": Term(density, _per_lane),
    "queue": Term(queue, _per_lane),
    "approaching": Term(approaching, _per_lane, needs=frozenset({APPROACHING})),
    "waiting_time": Term(waiting_time, _per_lane, high=10.0, needs=frozenset({WAIT})),
}
"""Observation term name (as in `signals.observation`) -> its Term."""


class SignalObserver:
    """The signals' observations: the configured terms, then the hook's numbers."""

    def __init__(self, terms: Sequence[str], settings: SignalSettings, layout: Layout, hook_width: int) -> None:
        self.names = list(terms)
        self.terms = [TERMS[t] for t in self.names]
        self.settings = settings
        self.layout = layout
        self.hook_width = hook_width
        """Numbers the observation hook gives per signal (0: no hook)."""

    def needs(self) -> set[str]:
        """What the terms read of the lanes (macrpo_sumo_lanes)."""
        return {n for t in self.terms for n in t.needs}

    def spaces(self, signals: Sequence[Signal]) -> list[Space]:
        """Per signal, its observation space."""
        out = []
        for s in signals:
            p, l = self.layout.pad or (len(s.greens), len(s.lanes_in))
            lo: list[float] = []
            hi: list[float] = []
            for t in self.terms:
                n = t.width(p, l)
                lo += [0.0] * n
                hi += [t.high] * n
            lo += [-math.inf] * self.hook_width
            hi += [math.inf] * self.hook_width
            out.append(box(lo, hi))
        return out

    def observe(self, signals: Sequence[Signal], lanes: LaneStats,
                hook_obs: Mapping[str, Any] | None) -> list[Observation]:
        """Per signal, its observation after a step; `hook_obs`: what the observation hook
        returned ({signal id: numbers}), or None without one."""
        out = []
        cfg = self.settings
        pad = self.layout.pad
        if hook_obs is not None:
            hook_obs = per_signal(hook_obs, "hooks.observation", "numbers")
        for s in signals:
            parts = [t.observe(s, lanes, cfg) for t in self.terms]
            if hook_obs is not None:
                if s.id not in hook_obs:
                    raise AgentError(s.id, f"hooks.observation: returned nothing for traffic light `{s.id}`")
                h = np.asarray(hook_obs[s.id], dtype=np.float64).ravel()
                if h.size != self.hook_width:
                    raise AgentError(s.id, f"hooks.observation: {h.size} numbers for `{s.id}`, "
                                           f"hooks.observation_width is {self.hook_width}")
                parts.append(h)
            if pad is not None:
                widths = [t.width(pad[0], pad[1]) for t in self.terms]
                parts = [np.pad(np.asarray(p, dtype=np.float64), (0, w - len(p)))
                         for p, w in zip(parts, widths, strict=False)] + parts[len(widths):]
            vec = np.concatenate([np.asarray(p, dtype=np.float64) for p in parts]) if parts else np.zeros(0)
            out.append(vec.astype(np.float32))
        return out
