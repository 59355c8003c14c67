"""The signals' reward terms (`signals.reward`, the Rust enum `RewardTerm`), one function each
in `TERMS`, weighted and summed, plus the reward hook's number (term `hook`).

A term is added here (its function and its `TERMS` entry) and as a variant of `RewardTerm` in
adapters/sumo/src/config.rs. Terms are over one decision interval, sumo-rl's where the name is
the same; each is kept unweighted in the signal's `terms` (recordings) and `sums` (the
episode's `reward_<term>` metrics).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any, NamedTuple

from macrpo_adapter import AgentError
from macrpo_sumo_common import per_signal
from macrpo_sumo_lanes import JUNCTION_EVENTS, PENDING, SPEED_RATIO, TIME_LOSS, WAIT, LaneStats
from macrpo_sumo_signals import Signal


class Term(NamedTuple):
    """One reward term of a signal."""

    reward: Callable[[Signal, int, LaneStats], float]
    """Its value for a signal (and the signal's index) over the interval that just ended."""
    needs: frozenset[str] = frozenset()
    """What it reads of the lanes beyond vehicle and halting counts (macrpo_sumo_lanes)."""


def diff_waiting_time(s: Signal, a: int, lanes: LaneStats) -> float:
    """Fall of the accumulated waiting time on the incoming lanes since the last decision,
    / 100 s (sumo-rl's default)."""
    cur = lanes.wait_per_signal[a]
    v = (s.prev_wait - cur) / 100.0
    s.prev_wait = cur
    return v


def queue(s: Signal, a: int, lanes: LaneStats) -> float:
    """Minus the halting vehicles on the incoming lanes."""
    return -float(lanes.halting[s.in_idx].sum())


def pressure(s: Signal, a: int, lanes: LaneStats) -> float:
    """Vehicles on the outgoing lanes minus those on the incoming lanes (sumo-rl's sign)."""
    return float(lanes.count[s.out_idx].sum() - lanes.count[s.in_idx].sum())


def average_speed(s: Signal, a: int, lanes: LaneStats) -> float:
    """Mean speed / allowed speed of the vehicles on the incoming lanes (1 when empty)."""
    n = lanes.count[s.in_idx].sum()
    return float(lanes.speed_ratio[s.in_idx].sum() / n) if n > 0 else 1.0


def delay(s: Signal, a: int, lanes: LaneStats) -> float:
    """Minus the time loss the vehicles on the incoming lanes accrued over the interval, / (the
    interval x the lanes' capacity in vehicles, length / 7.5 m): in [-1, 0], -1 when every
    place on the lanes holds a vehicle that stood still the whole interval. Proportional to
    the delay an engineer measures (the sum of the vehicles' time loss), bounded as a jam
    grows."""
    if lanes.since <= 0.0:
        return 0.0
    lost = float(lanes.time_loss[s.in_idx].sum())
    return -min(max(lost / (lanes.since * float(s.capacity.sum())), 0.0), 1.0)


def insertion_delay(s: Signal, a: int, lanes: LaneStats) -> float:
    """Minus the seconds the vehicles waiting to enter the network onto the signal's incoming
    edges waited over the interval (their number at the decision x the interval), / (the
    interval x the incoming lanes' capacity): in [-1, 0]. What `delay` leaves out: SUMO's time
    loss starts at insertion, so a queue that backs up past the network's edge costs `delay`
    nothing more, while the evaluation's mean delay counts the insertion wait."""
    if lanes.since <= 0.0:
        return 0.0
    return -min(lanes.pending_per_signal[a] / float(s.capacity.sum()), 1.0)


def throughput(s: Signal, a: int, lanes: LaneStats) -> float:
    """Vehicles that left the incoming lanes into the junction."""
    return float(s.throughput)


def emergency_stops(s: Signal, a: int, lanes: LaneStats) -> float:
    """Minus the vehicles on the incoming lanes that braked harder than their type's decel."""
    return float(-len(s.emergency))


TERMS: dict[str, Term] = {
    "diff_waiting_time": Term(diff_waiting_time, frozenset({WAIT})),
    "queue": Term(queue),
    "pressure": Term(pressure),
    "average_speed": Term(average_speed, frozenset({SPEED_RATIO})),
    "delay": Term(delay, frozenset({TIME_LOSS})),
    "insertion_delay": Term(insertion_delay, frozenset({PENDING})),
    "throughput": Term(throughput, frozenset({JUNCTION_EVENTS})),
    "emergency_stops": Term(emergency_stops, frozenset({JUNCTION_EVENTS})),
}
"""Reward term name (as in `signals.reward`) -> its Term."""


class SignalRewarder:
    """The signals' rewards: the weighted terms, plus the hook's number."""

    def __init__(self, weights: Mapping[str, float], hook: bool) -> None:
        self.weights = {t: float(w) for t, w in weights.items()}
        self.terms = [(t, TERMS[t].reward) for t in self.weights]
        self.hook = hook
        """Whether a reward hook adds its number."""

    def needs(self) -> set[str]:
        """What the terms read of the lanes (macrpo_sumo_lanes)."""
        return {n for t in self.weights for n in TERMS[t].needs}

    def names(self) -> list[str]:
        """The terms an episode's `reward_<term>` metrics name (`hook` last, with a hook)."""
        return list(self.weights) + (["hook"] if self.hook else [])

    def rewards(self, signals: Sequence[Signal], lanes: LaneStats, hook: Mapping[str, Any] | None) -> list[float]:
        """Per signal, its reward for the interval that just ended (its terms kept in `terms`,
        added to `sums`); `hook`: what the reward hook returned ({signal id: number}), or None."""
        out = []
        if hook is not None:
            hook = per_signal(hook, "hooks.reward", "number")
        for a, s in enumerate(signals):
            terms = [(t, reward(s, a, lanes)) for t, reward in self.terms]
            total = sum(self.weights[t] * v for t, v in terms)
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
