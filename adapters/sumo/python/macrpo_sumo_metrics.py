"""The traffic as the SUMO adapter measures it: every vehicle's type facts and trip, read after
each SUMO step together with the step's counts (teleports, collisions, halting, emergency
braking, and per signal the vehicles that crossed its stop lines or braked hard on its lanes),
and the episode metrics made of them.

Choices made here where SUMO leaves the behaviour open:
- Emergency braking: a speed drop over one step beyond the vType's decel (SUMO defines the
  acceleration so; its getAcceleration reports 0 for an instant "emergency stop" at a red
  light, which this counts). The metric counts onsets (a vehicle entering hard braking), the
  signals' reward term distinct vehicles per interval.
- Metrics are over the vehicles whose intended departure lies in agent time [0, horizon):
  mean_waiting_s averages over the inserted ones; throughput_per_h = arrived vehicles per hour
  of horizon; vehicles SUMO drops after --max-depart-delay are not counted (SUMO gives no list
  of them).
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import libsumo
import numpy as np

from macrpo_sumo_common import EMERGENCY_MARGIN, HALTING_SPEED, VehicleMap
from macrpo_sumo_signals import Signal

VehicleInfo = tuple[float, float, float, float, float]
"""A vehicle type's (decel m/s^2, max speed m/s, length m, width m, height m)."""


@dataclass(slots=True)
class Trip:
    """A vehicle whose intended departure lies in the episode's window."""

    depart: float
    """Seconds on the simulation clock when it departed."""
    delay: float
    """Seconds its insertion was delayed."""
    arrival: float | None = None
    """Seconds when its trip ended (it arrived, or a collision removed it), else None."""
    time_loss: float = 0.0
    """Seconds lost below its ideal speed, at the end of its trip."""
    waiting: float = 0.0
    """Seconds of accumulated waiting, at the end of its trip."""
    removed: bool = False
    """A collision took it off the road (SUMO lists it as arrived)."""


class StepEvents(NamedTuple):
    """What one SUMO step did, as the learning vehicles need it."""

    prev: VehicleMap
    """The vehicles before the step."""
    res: VehicleMap
    """The vehicles after it."""
    arrived: Sequence[str]
    teleported: Sequence[str]
    """Vehicles that started a teleport in the step."""
    collisions: Sequence[Any]
    """SUMO's collisions of the step (libsumo Collision objects)."""


def read_vehicles() -> VehicleMap:
    """Every vehicle's (speed, lane) now."""
    get_speed, get_lane = libsumo.vehicle.getSpeed, libsumo.vehicle.getLaneID
    return {v: (get_speed(v), get_lane(v)) for v in libsumo.vehicle.getIDList()}


class Traffic:
    """The vehicles of one episode and its counts."""

    def __init__(self, step_length: float, per_signal: bool) -> None:
        self.step_length = step_length
        self.per_signal = per_signal
        """Count per signal the vehicles that braked hard on its lanes or left them into the
        junction (every step then reads every vehicle's lane)."""
        self.res: VehicleMap = {}
        """The vehicles (speed, lane) after the last SUMO step that read lanes."""
        self.speed: dict[str, float] = {}
        """Every vehicle's speed (m/s) after the last SUMO step."""
        self.vinfo: dict[str, VehicleInfo] = {}
        """vid -> its type's facts, for the vehicles on the road."""
        self.trips: dict[str, Trip] = {}
        """The window's vehicles (intended departure in [t0, t_end)) by id."""
        self._types: dict[str, VehicleInfo] = {}
        self._hard_drop: dict[str, float] = {}
        """vid -> the speed drop over one step (m/s) beyond which it brakes hard."""
        self._braking: set[str] = set()
        self._counts = {"teleports": 0, "collisions": 0, "emergency_braking": 0, "halting_sum": 0, "steps": 0}
        self._t0 = self._t_end = 0.0

    def reset(self, t0: float, t_end: float) -> None:
        """A new episode whose window is [t0, t_end) on the simulation clock; the vehicles on
        the road after the warm-up are known but not in the window."""
        self._t0, self._t_end = t0, t_end
        self._types = {}
        self.vinfo = {}
        self.trips = {}
        self._hard_drop = {}
        self._braking = set()
        self._counts = {"teleports": 0, "collisions": 0, "emergency_braking": 0, "halting_sum": 0, "steps": 0}
        self.track_new()

    def track_new(self) -> None:
        """Knows every vehicle now on the road (not in the window) and reads their data (after
        the warm-up, and after a reset hook that may have added, moved or removed vehicles)."""
        for v in libsumo.vehicle.getIDList():
            if v not in self.vinfo:
                self._track(v, in_window=False)
        self.res = read_vehicles()
        self.speed = {v: r[0] for v, r in self.res.items()}

    def _track(self, v: str, in_window: bool = True) -> None:
        """Records a vehicle's type facts (just departed) and, when its intended departure lies
        in the episode's window, its departure."""
        tid = libsumo.vehicle.getTypeID(v)
        info = self._types.get(tid)
        if info is None:
            vt = libsumo.vehicletype
            info = (vt.getDecel(tid), vt.getMaxSpeed(tid), vt.getLength(tid), vt.getWidth(tid), vt.getHeight(tid))
            self._types[tid] = info
        self.vinfo[v] = info
        self._hard_drop[v] = (info[0] + EMERGENCY_MARGIN) * self.step_length
        if in_window:
            dep = libsumo.vehicle.getDeparture(v)
            delay = libsumo.vehicle.getDepartDelay(v)
            intended = dep - delay
            if self._t0 - 1e-6 <= intended < self._t_end - 1e-6:
                self.trips[v] = Trip(dep, delay)

    def departures(self) -> Sequence[str]:
        """After a SUMO step: the vehicles that departed in it, tracked."""
        departed: Sequence[str] = libsumo.simulation.getDepartedIDList()
        for v in departed:
            self._track(v)
        return departed

    def count_step(self, now: float, signals: Sequence[Signal], owner: Mapping[str, int],
                   with_lanes: bool) -> StepEvents:
        """After a SUMO step (and `departures`): arrivals, teleports, collisions, halting and
        emergency braking. `with_lanes`: also every vehicle's lane (`res`), and per signal
        (`owner`: incoming lane -> signal index) the vehicles that left its incoming lanes into
        the junction or braked hard on them; else only speeds are read (the metrics need no
        more) and `res` keeps the last step that read lanes. Every step reads lanes when
        `per_signal`."""
        sim = libsumo.simulation
        arrived = sim.getArrivedIDList()
        col = sim.getCollisions()
        if arrived:
            self._arrivals(now, arrived, col)
        c = self._counts
        jumped = starting_teleports = sim.getStartingTeleportIDList()
        c["teleports"] += len(jumped)
        ended = sim.getEndingTeleportIDList()
        if ended:
            jumped = set(jumped) | set(ended)
        if col:
            c["collisions"] += len(col)
        prev = self.res
        if with_lanes or self.per_signal:
            halting, braking = self._read_with_lanes(jumped, signals, owner)
        else:
            halting, braking = self._read_speeds(jumped)
        c["emergency_braking"] += len(braking - self._braking)
        self._braking = braking
        c["halting_sum"] += halting
        c["steps"] += 1
        return StepEvents(prev, self.res, arrived, starting_teleports, col)

    def _arrivals(self, now: float, arrived: Sequence[str], col: Sequence[Any]) -> None:
        """Ends the trips of the vehicles that arrived in the step."""
        # SUMO lists the vehicles its collision action `remove` took off the road as arrived:
        # their trip ends there, but they did not arrive.
        crashed = {v for x in col for v in (x.collider, x.victim)} if col else set()
        for v in arrived:
            self.vinfo.pop(v, None)
            self._hard_drop.pop(v, None)
            rec = self.trips.get(v)
            if rec is not None and rec.arrival is None:
                rec.arrival = now - self.step_length
                try:  # kept one step after arrival (--keep-after-arrival)
                    rec.time_loss = libsumo.vehicle.getTimeLoss(v)
                    rec.waiting = libsumo.vehicle.getAccumulatedWaitingTime(v)
                except libsumo.TraCIException:
                    rec.time_loss, rec.waiting = 0.0, 0.0
                if v in crashed:
                    rec.removed = True

    def _read_speeds(self, jumped: Collection[str]) -> tuple[int, set[str]]:
        """Every vehicle's speed: (halting vehicles, vehicles braking hard)."""
        prev = self.speed
        speed: dict[str, float] = {}
        self.speed = speed
        halting = 0
        braking = set()
        hard_drop = self._hard_drop
        get_speed = libsumo.vehicle.getSpeed
        for v in libsumo.vehicle.getIDList():
            sp = speed[v] = get_speed(v)
            if sp < HALTING_SPEED:
                halting += 1
            p = prev.get(v)
            if p is not None and p - sp > hard_drop.get(v, math.inf) and not (jumped and v in jumped):
                braking.add(v)
        return halting, braking

    def _read_with_lanes(self, jumped: Collection[str], signals: Sequence[Signal],
                         owner: Mapping[str, int]) -> tuple[int, set[str]]:
        """Every vehicle's speed and lane (`res`), and per signal its vehicles that braked
        hard or left into the junction when `per_signal` (the step before read lanes too):
        (halting vehicles, vehicles braking hard)."""
        prev, prev_speed = self.res, self.speed
        res: VehicleMap = {}
        speed: dict[str, float] = {}
        self.res, self.speed = res, speed
        halting = 0
        braking = set()
        hard_drop = self._hard_drop
        per_signal = self.per_signal
        get_speed, get_lane = libsumo.vehicle.getSpeed, libsumo.vehicle.getLaneID
        for v in libsumo.vehicle.getIDList():
            sp = speed[v] = get_speed(v)
            lane = get_lane(v)
            res[v] = (sp, lane)
            if sp < HALTING_SPEED:
                halting += 1
            if not lane or (jumped and v in jumped):  # teleporting
                continue
            p = prev_speed.get(v)
            hard = p is not None and p - sp > hard_drop.get(v, math.inf)
            if hard:
                braking.add(v)
            r = prev.get(v) if per_signal else None
            if r is None:  # just departed, or no per-signal counts
                continue
            if hard:
                a = owner.get(lane)
                if a is None:
                    a = owner.get(r[1])
                if a is not None:
                    signals[a].emergency.add(v)
            if r[1] != lane:
                a = owner.get(r[1])
                if a is not None and owner.get(lane) != a:
                    signals[a].throughput += 1
        return halting, braking

    def standing_still(self, at_least: float) -> str | None:
        """A vehicle on the road that has stood still (SUMO's waiting time) at least `at_least`
        seconds, not at a planned stop; None when there is none. Reads only the vehicles
        halting at the last step."""
        get_wait, stopped = libsumo.vehicle.getWaitingTime, libsumo.vehicle.isStopped
        for v, sp in self.speed.items():
            if sp < HALTING_SPEED and get_wait(v) >= at_least and not stopped(v):
                return v
        return None

    def episode_metrics(self, now: float, horizon: float,
                        more_collisions: int = 0) -> tuple[dict[str, float], dict[str, float]]:
        """(The episode's traffic metrics, {window vid: time loss s}) over the vehicles whose
        intended departure lies in agent time [0, horizon): delays and waits in s, throughput
        in veh/h, counts in vehicles. `more_collisions`: collisions SUMO did not report (the
        learning vehicles' box check)."""
        delays, waits, travel = [], [], []
        time_loss: dict[str, float] = {}  # window vid -> time loss (s), at arrival or now
        arrived = departed = 0
        for v, rec in self.trips.items():
            departed += 1
            if rec.arrival is not None:
                if not rec.removed:  # arrived; else a collision removed it (its time loss then)
                    arrived += 1
                    travel.append(rec.arrival - rec.depart)
                delays.append(rec.time_loss + rec.delay)
                waits.append(rec.waiting)
                time_loss[v] = rec.time_loss
            else:
                try:
                    tl = libsumo.vehicle.getTimeLoss(v)
                    wt = libsumo.vehicle.getAccumulatedWaitingTime(v)
                except libsumo.TraCIException:  # removed without arriving (a hook)
                    tl, wt = 0.0, 0.0
                delays.append(tl + rec.delay)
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
            "throughput_per_h": arrived * 3600.0 / horizon,
            "mean_queue": c["halting_sum"] / c["steps"] if c["steps"] else 0.0,
            "teleports": float(c["teleports"]),
            "collisions": float(c["collisions"]) + float(more_collisions),
            "emergency_braking": float(c["emergency_braking"]),
            "arrived": float(arrived),
            "departed": float(departed),
            "not_inserted": float(not_inserted),
        }
        m["collisions_per_1000_vehicles"] = 1000.0 * m["collisions"] / departed if departed else 0.0
        return m, time_loss
