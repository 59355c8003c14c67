"""The learning vehicles' junction conflicts and the shield on their junction entry
(`vehicles.safety = "shield"`; macrpo_sumo_vehicles' module doc says what it does).

`JunctionFoes` gathers SUMO's junction foes of every vehicle once per step, seen from both
sides; the shield and the `conflicts` observation term read them.
"""

from __future__ import annotations

import math
from typing import Any, Protocol

import libsumo

from macrpo_sumo_common import VehicleMap

FOE_ACCEL = 2.6
"""The acceleration (m/s^2) the shield assumes of a foe that approaches (SUMO's default 2.6)."""

FoeRow = tuple[Any, ...]
"""A getJunctionFoes row: (foe id, own and the foe's distance to the conflict point, own and
the foe's distance to leave the conflict area, own and the foe's lane, whether it must yield,
whether the foe must)."""


class JunctionFoes:
    """SUMO's junction foes of the vehicles on the road within `distance` m of a junction."""

    def __init__(self, distance: float) -> None:
        self.distance = distance
        self._table: tuple[VehicleMap, dict[str, list[FoeRow]]] | None = None

    def of(self, vid: str, res: VehicleMap) -> list[FoeRow]:
        """SUMO's junction foes of vehicle `vid` after the step whose vehicle data is `res`,
        seen from both sides: a vehicle's own list can miss a foe whose list has it (a left turn
        from the minor road did not list the oncoming minor car it yields to; SUMO 1.28,
        measured), so the rows of every vehicle on the road are gathered once per step and
        mirrored."""
        table = self._table
        if table is None or table[0] is not res:
            rows: dict[str, dict[tuple[Any, ...], FoeRow]] = {}
            get = libsumo.vehicle.getJunctionFoes
            D = self.distance
            for v, r in res.items():
                if not r[1]:
                    continue
                try:
                    found = get(v, D)
                except libsumo.TraCIException:
                    continue
                for f in found:
                    rows.setdefault(v, {})[(f[0], f[5], f[6])] = tuple(f)
                    rows.setdefault(f[0], {}).setdefault((v, f[6], f[5]),
                                                         (v, f[2], f[1], f[4], f[3], f[6], f[5], f[8], f[7]))
            table = (res, {v: list(m.values()) for v, m in rows.items()})
            self._table = table
        return table[1].get(vid, [])


def time_to_cover(dist: float, v: float, accel: float, v_max: float) -> float:
    """Seconds to drive `dist` m from speed `v`, accelerating at `accel` up to `v_max`."""
    if dist <= 0.0:
        return 0.0
    v = min(v, v_max)
    t_max = (v_max - v) / accel          # until the top speed
    d_max = v * t_max + 0.5 * accel * t_max * t_max
    if dist <= d_max:
        return (-v + math.sqrt(v * v + 2.0 * accel * dist)) / accel
    return t_max + (dist - d_max) / v_max


class Shielded(Protocol):
    """What the shield reads and keeps of a learning vehicle."""

    vid: str
    decel: float
    """Its type's decel (m/s^2): it stops braking at this."""
    shielded: bool
    """The shield changed its speed in this interval."""
    committed: str
    """The lane from which the shield let it enter the junction ("" when not)."""


def stops_at_red(vid: str, res: VehicleMap) -> bool:
    """Whether vehicle `vid` is before a red light it can still stop at (braking at 9 m/s^2,
    SUMO's default emergency deceleration): getJunctionFoes' "must yield" is the junction's
    static rule and takes no account of the signals, so without this a vehicle on green would
    yield to foes waiting at red."""
    lane = res[vid][1] if vid in res else ""
    if not lane or lane.startswith(":"):
        return False
    links = libsumo.vehicle.getNextLinks(vid)
    if not links or links[0][5] != "r":
        return False
    v = res[vid][0]
    stop: bool = v * v / (2.0 * 9.0) < libsumo.lane.getLength(lane) - libsumo.vehicle.getLanePosition(vid)
    return stop


class Shield:
    """The safety layer on the junction entry: `accel` (m/s^2) is the acceleration it counts on
    for clearing the junction, and then enforces; `gap` (s) the margin a foe must keep."""

    def __init__(self, step_length: float, accel: float, gap: float, foes: JunctionFoes) -> None:
        self.step_length = step_length
        self.accel = accel
        self.gap = gap
        self.foes = foes

    def speed(self, life: Shielded, v: float, v_next: float, res: VehicleMap) -> float:
        """The speed for this step of a learner at `v` m/s whose action asks for `v_next`
        (sets `life.shielded` when it changes it, and `life.committed`)."""
        vid = life.vid
        lane = libsumo.vehicle.getLaneID(vid)
        if not lane:
            return v_next
        dt = self.step_length
        inside = lane.startswith(":")
        # Having entered on the shield's word, it clears the junction at least as fast as the
        # shield counted on (never faster than SUMO's safe speed to the vehicle ahead).
        floor = min(v + self.accel * dt, libsumo.vehicle.getAllowedSpeed(vid))
        # The end of this lane: the stop line, or inside the junction the point where a turn
        # waits for oncoming traffic (SUMO's internal junction), if it has one.
        d = libsumo.lane.getLength(lane) - libsumo.vehicle.getLanePosition(vid)
        foes = [(f[0], f[1], f[2], f[3], f[5]) for f in self.foes.of(vid, res)
                if f[7] and f[4] > 0.0 and not stops_at_red(f[0], res)]
        if inside:
            # Only the conflicts past this lane's end can still be avoided by stopping there.
            foes = [f for f in foes if f[1] > d]
            if not foes:
                if life.committed and v_next < floor:
                    life.shielded = True
                    return floor
                return v_next
        b = life.decel
        # The fastest speed for this step after which it can still stop at the lane's end:
        # v dt + v^2 / 2b <= d.
        v_stop = b * (-dt + math.sqrt(dt * dt + 2.0 * max(0.0, d) / b))
        if v_next <= v_stop:
            if not inside:
                life.committed = ""
            return v_next  # it can still stop after this step: nothing decided yet
        length = libsumo.vehicle.getLength(vid)
        # Through the junction no faster than its internal lanes allow (a turn is slower than
        # the road: 8 m/s for the left turns of the shipped junction, against 13.9).
        factor = libsumo.vehicle.getSpeedFactor(vid)
        links = libsumo.vehicle.getNextLinks(vid)
        via = libsumo.lane.getMaxSpeed(links[0][4]) * factor if links and links[0][4] else math.inf
        ego_top = max(v_next, libsumo.vehicle.getAllowedSpeed(vid))
        for foe, _, foe_dist, exit_dist, ego_lane in foes:
            if foe_dist <= 0.0:
                break  # the foe is in the conflict area now
            foe_v = res[foe][0] if foe in res else 0.0
            t_foe = time_to_cover(foe_dist, foe_v, FOE_ACCEL, max(foe_v, libsumo.vehicle.getAllowedSpeed(foe)))
            top = min(ego_top, via, libsumo.lane.getMaxSpeed(ego_lane) * factor if ego_lane else math.inf)
            t_ego = time_to_cover(max(0.0, exit_dist) + length, min(v_next, top), self.accel, top)
            if t_foe < t_ego + self.gap:
                break
        else:
            if foes:
                life.committed = lane
            elif not inside:
                life.committed = ""
            return v_next  # nobody to yield to comes within the gap: it may go on
        life.shielded = True
        if v * v / (2.0 * b) > d + 0.5:
            life.committed = lane  # too late to stop: through as fast as it may
            return max(v_next, floor)
        life.committed = ""
        return min(v_next, v_stop)
