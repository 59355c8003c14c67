"""What the signals' observations and rewards read of their lanes after a SUMO step: per indexed
lane, vehicles, halting vehicles, approaching vehicles, speeds against the allowed speed,
accumulated waiting time and the time loss accrued since the last decision, from the step's
vehicle data, and per signal the vehicles waiting to be inserted on its incoming edges (each
read only when a term needs it). Read once per simulation time: a second read
at the same time (a baseline's decision after the step's rewards) returns the same stats.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import libsumo
import numpy as np

from macrpo_sumo_common import HALTING_SPEED, LANE, SPEED, VehicleMap
from macrpo_sumo_signals import FloatArray, LaneIndex, Signal

#: What a term may need of the lanes beyond vehicle and halting counts.
APPROACHING = "approaching"
WAIT = "wait"
SPEED_RATIO = "speed_ratio"
TIME_LOSS = "time_loss"
PENDING = "pending"
#: Not of the lanes: per signal the vehicles that braked hard on its incoming lanes or left them
#: into the junction, counted every SUMO step (macrpo_sumo_metrics.Traffic.per_signal).
JUNCTION_EVENTS = "junction_events"


@dataclass(frozen=True, slots=True)
class LaneStats:
    """Per indexed lane (LaneIndex order), after the last SUMO step."""

    count: FloatArray
    """Vehicles."""
    halting: FloatArray
    """Vehicles below 0.1 m/s."""
    approaching: FloatArray
    """Moving vehicles within `approach_distance` of the stop line (incoming lanes; zeros unless
    a term needs them)."""
    speed_ratio: FloatArray
    """Sum of speed / allowed speed (incoming lanes; zeros unless a term needs it)."""
    wait: FloatArray
    """Accumulated waiting time (s) spent on the lane (incoming lanes; zeros unless needed)."""
    wait_per_signal: list[float]
    """Per signal, `wait` summed over its incoming lanes."""
    time_loss: FloatArray
    """Time loss (s) the lane's vehicles accrued since the read before (at the last decision),
    each vehicle's counted from its own previous read, or from 0 when it was not on an indexed
    lane then (it departed since, or came from an unindexed lane; incoming lanes; zeros unless
    needed)."""
    since: float
    """Seconds since the read before (0 at an episode's first)."""
    pending_per_signal: list[float]
    """Per signal, the vehicles waiting to be inserted (SUMO's pending vehicles: departed on
    time but with no room on their first lane) on its incoming edges; zeros unless needed."""


class LaneCounter:
    """Counts the lanes of `index` after each SUMO step. `needs`: what beyond vehicle and
    halting counts the configured terms read (APPROACHING, WAIT, SPEED_RATIO)."""

    def __init__(self, index: LaneIndex, approach_distance: float, needs: set[str]) -> None:
        self.index = index
        self.approach_distance = approach_distance
        self.need_pos = APPROACHING in needs
        self.need_wait = WAIT in needs
        self.need_allowed = SPEED_RATIO in needs
        self.need_time_loss = TIME_LOSS in needs
        self.need_pending = PENDING in needs
        self._edges_in: dict[str, list[str]] = {}
        """Traffic light -> the edges of its incoming lanes."""
        self.wait_split: dict[str, dict[str, float]] = {}
        """vid -> {lane: the part of its accumulated waiting time spent on that lane (s)}."""
        self.time_loss_seen: dict[str, float] = {}
        """vid -> its time loss (s) at the last read, for the vehicles on incoming lanes then."""
        self._last: tuple[float, LaneStats] | None = None

    def reset(self) -> None:
        self.wait_split = {}
        self.time_loss_seen = {}
        self._last = None

    def stats(self, now: float, res: VehicleMap, signals: Sequence[Signal]) -> LaneStats:
        """The lanes at simulation time `now` (s), from the vehicle data `res` of its SUMO step;
        the same object for a second read at the same time."""
        if self._last is not None and self._last[0] == now:
            return self._last[1]
        since = now - self._last[0] if self._last is not None else 0.0
        out = self._read(res, signals, since)
        self._last = (now, out)
        return out

    def _read(self, res: VehicleMap, signals: Sequence[Signal], since: float) -> LaneStats:
        """The lanes after the last step, from its vehicle data `res` (lane positions and waiting
        times read here, for the vehicles on these lanes only, when a term needs them)."""
        n = len(self.index.lanes)
        count = np.zeros(n)
        halting = np.zeros(n)
        approaching = np.zeros(n)
        speed_ratio = np.zeros(n)
        wait = np.zeros(n)
        time_loss = np.zeros(n)
        need_time_loss = self.need_time_loss
        get_time_loss = libsumo.vehicle.getTimeLoss
        seen = self.time_loss_seen
        seen_now: dict[str, float] = {}
        index = self.index.index
        length = self.index.length
        incoming = self.index.is_in
        dist = self.approach_distance
        need_wait = self.need_wait
        need_pos = self.need_pos
        get_wait = libsumo.vehicle.getAccumulatedWaitingTime
        wait_split = self.wait_split
        get_pos = libsumo.vehicle.getLanePosition
        # average_speed as sumo-rl has it: speed / the vehicle's allowed speed on its lane
        # (the limit times its speed factor, at most its type's maximum).
        need_allowed = self.need_allowed
        get_allowed = libsumo.vehicle.getAllowedSpeed
        for v, r in res.items():
            i = index.get(r[LANE])
            if i is None:
                continue
            sp = r[SPEED]
            count[i] += 1
            if sp < HALTING_SPEED:
                halting[i] += 1
            elif need_pos and incoming[i] and length[i] - get_pos(v) <= dist:
                approaching[i] += 1
            if incoming[i]:
                if need_time_loss:
                    tl = seen_now[v] = get_time_loss(v)
                    time_loss[i] += tl - seen.get(v, 0.0)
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
                    here = r[LANE]
                    split[here] = acc - sum(w for lane, w in split.items() if lane != here)
                    wait[i] += split[here]
        if need_wait and len(wait_split) > 2 * len(res) + 64:
            for v in [v for v in wait_split if v not in res]:
                del wait_split[v]
        if need_time_loss:
            self.time_loss_seen = seen_now
        wps = [float(wait[s.in_idx].sum()) for s in signals]
        pending = [self._pending(s) for s in signals] if self.need_pending else [0.0] * len(signals)
        return LaneStats(count, halting, approaching, speed_ratio, wait, wps, time_loss, since, pending)

    def _pending(self, s: Signal) -> float:
        """The vehicles waiting to be inserted on signal `s`'s incoming edges."""
        edges = self._edges_in.get(s.id)
        if edges is None:
            edges = self._edges_in[s.id] = list(dict.fromkeys(libsumo.lane.getEdgeID(l) for l in s.lanes_in))
        get = libsumo.edge.getPendingVehicles
        return float(sum(len(get(e)) for e in edges))
