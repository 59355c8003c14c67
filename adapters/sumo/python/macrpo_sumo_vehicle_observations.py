"""The learning vehicles' observation terms (`vehicles.observation`, the Rust enum
`VehicleObservationTerm`), one function each in `TERMS`.

A term is added here (its function and its `TERMS` entry: width and bounds) and as a variant of
`VehicleObservationTerm` in adapters/sumo/src/vehicles.rs. A vehicle's observation is its terms
in the configured order; a vehicle off the road (gone, or teleporting) keeps its last one.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import libsumo
import numpy as np
import numpy.typing as npt

from macrpo_adapter import Observation, Space, box
from macrpo_sumo_collisions import Positions
from macrpo_sumo_common import HALTING_SPEED, Config, VehicleMap
from macrpo_sumo_shield import JunctionFoes

Part = Sequence[float] | npt.NDArray[np.float64]
"""The numbers of one term."""

CONFLICT_WIDTH = 7
NEIGHBOUR_WIDTH = 7
TIME_SCALE = 10.0
"""Seconds that scale the times to a conflict point (a time of 10 s or more reads 1)."""


@dataclass(frozen=True)
class ObservationSettings:
    """The settings of `[env.sumo.vehicles]` the terms read."""

    distance: float
    """`observe_distance` (m): the junction, its conflict points and a signal are seen within it."""
    radius: float
    """`neighbour_radius` (m)."""
    n_neighbours: int
    n_conflicts: int
    max_accel: float
    """m/s^2, the scale of the `acceleration` term."""

    @staticmethod
    def of(cfg: Config) -> ObservationSettings:
        return ObservationSettings(distance=float(cfg["observe_distance"]), radius=float(cfg["neighbour_radius"]),
                                   n_neighbours=int(cfg["neighbours"]), n_conflicts=int(cfg["conflicts"]),
                                   max_accel=float(cfg["max_accel"]))


class View(NamedTuple):
    """A learning vehicle on the road, as its terms read it."""

    vid: str
    speed: float
    """m/s."""
    lane: str
    internal: bool
    """It is inside a junction."""
    allowed: float
    """Its allowed speed (m/s, at least 1)."""
    route_length: float
    """Metres of its route."""
    res: VehicleMap
    positions: Positions | None
    """Every vehicle's position (with a `neighbours` term), else None."""
    foes: JunctionFoes
    cfg: ObservationSettings


class Term(NamedTuple):
    """One observation term of a vehicle."""

    observe: Callable[[View], Part]
    width: Callable[[ObservationSettings], int]
    low: float = 0.0
    high: float = 1.0


def best_offset(vid: str) -> int:
    """Lane changes the vehicle needs to follow its route (SUMO's best lanes; + left)."""
    try:
        for lane in libsumo.vehicle.getBestLanes(vid):
            if lane[0] == libsumo.vehicle.getLaneID(vid):
                return int(lane[3])
    except libsumo.TraCIException:
        pass
    return 0


def speed(v: View) -> Part:
    """Own speed / the allowed speed."""
    return [min(2.0, v.speed / v.allowed)]


def acceleration(v: View) -> Part:
    """Own acceleration / max_accel, in [-3, 3]."""
    return [min(3.0, max(-3.0, libsumo.vehicle.getAcceleration(v.vid) / v.cfg.max_accel))]


def lane(v: View) -> Part:
    """Lane index / (lanes - 1), inside a junction (0/1), lane changes needed / 2."""
    idx = libsumo.vehicle.getLaneIndex(v.vid)
    n = libsumo.edge.getLaneNumber(libsumo.vehicle.getRoadID(v.vid)) if not v.internal else 1
    return [idx / max(1, n - 1) if n > 1 else 0.0, 1.0 if v.internal else 0.0,
            min(1.0, max(-1.0, best_offset(v.vid) / 2.0))]


def route(v: View) -> Part:
    """Share of the route driven, remaining route / 1000 m."""
    done = libsumo.vehicle.getDistance(v.vid)
    return [min(1.0, max(0.0, done / v.route_length)), min(1.0, max(0.0, (v.route_length - done) / 1000.0))]


def junction(v: View) -> Part:
    """Distance to the next junction / observe_distance, inside a junction (0/1)."""
    d = 0.0 if v.internal else libsumo.lane.getLength(v.lane) - libsumo.vehicle.getLanePosition(v.vid)
    return [min(1.0, max(0.0, d / v.cfg.distance)), 1.0 if v.internal else 0.0]


def conflicts(v: View) -> Part:
    """The conflict points with foe vehicles that matter most: those this vehicle must yield
    to first, then by the foe's time to reach the conflict point (a stopped foe last), from
    SUMO's junction foes (getJunctionFoes: ego and foe distances to the conflict point, who
    must respond to whom)."""
    D = v.cfg.distance
    res, speed = v.res, v.speed
    rows = []
    for f in v.foes.of(v.vid, res):
        foe_speed = res[f[0]][0] if f[0] in res else 0.0
        foe_time = f[2] / foe_speed if foe_speed > HALTING_SPEED and f[2] > 0 else math.inf
        ego_time = f[1] / speed if speed > HALTING_SPEED and f[1] > 0 else math.inf
        must_yield = bool(f[7])
        rows.append((not must_yield, foe_time, f, foe_speed, ego_time, foe_time))
    rows.sort(key=lambda r: (r[0], r[1]))
    block = np.zeros((v.cfg.n_conflicts, CONFLICT_WIDTH))
    for i, (_, _, f, foe_speed, ego_time, foe_time) in enumerate(rows[:v.cfg.n_conflicts]):
        block[i] = [1.0, min(1.0, max(-1.0, f[1] / D)), min(1.0, max(-1.0, f[2] / D)), 1.0 if f[7] else 0.0,
                    min(1.0, foe_speed / v.allowed), min(1.0, ego_time / TIME_SCALE),
                    min(1.0, foe_time / TIME_SCALE)]
    return block.ravel()


def signal(v: View) -> Part:
    """The next signal within observe_distance: present, distance, red, yellow, green."""
    D = v.cfg.distance
    nxt = libsumo.vehicle.getNextTLS(v.vid)
    if nxt and nxt[0][2] <= D:
        state = nxt[0][3]
        return [1.0, nxt[0][2] / D, 1.0 if state in "rRs" else 0.0, 1.0 if state in "yYu" else 0.0,
                1.0 if state in "gG" else 0.0]
    return [0.0] * 5


def neighbours(v: View) -> Part:
    """Per neighbour, nearest first: present, position ahead and to the left / radius, relative
    velocity ahead and to the left / 15 m/s, cos and sin of the relative heading."""
    assert v.positions is not None
    ids, xy, heading, speeds = v.positions
    K, R = v.cfg.n_neighbours, v.cfg.radius
    block = np.zeros((K, NEIGHBOUR_WIDTH))
    try:
        i = ids.index(v.vid)
    except ValueError:
        return block.ravel()
    d = xy - xy[i]
    dist = np.hypot(d[:, 0], d[:, 1])
    dist[i] = np.inf
    near = [j for j in np.argsort(dist)[:K] if dist[j] <= R]
    c, s = math.cos(heading[i]), math.sin(heading[i])
    vx0, vy0 = v.speed * c, v.speed * s
    for row, j in enumerate(near):
        dx, dy = d[j]
        vx = speeds[j] * math.cos(heading[j]) - vx0
        vy = speeds[j] * math.sin(heading[j]) - vy0
        dh = heading[j] - heading[i]
        block[row] = [1.0, (c * dx + s * dy) / R, (-s * dx + c * dy) / R,
                      max(-2.0, min(2.0, (c * vx + s * vy) / 15.0)), max(-2.0, min(2.0, (-s * vx + c * vy) / 15.0)),
                      math.cos(dh), math.sin(dh)]
    return block.ravel()


TERMS: dict[str, Term] = {
    "speed": Term(speed, lambda c: 1, high=2.0),
    "acceleration": Term(acceleration, lambda c: 1, low=-3.0, high=3.0),
    "lane": Term(lane, lambda c: 3, low=-1.0),
    "route": Term(route, lambda c: 2),
    "junction": Term(junction, lambda c: 2),
    "conflicts": Term(conflicts, lambda c: CONFLICT_WIDTH * c.n_conflicts, low=-1.0),
    "signal": Term(signal, lambda c: 5),
    "neighbours": Term(neighbours, lambda c: NEIGHBOUR_WIDTH * c.n_neighbours, low=-2.0, high=2.0),
}
"""Observation term name (as in `vehicles.observation`) -> its Term."""


class VehicleObserver:
    """The learning vehicles' observations: the configured terms in order."""

    def __init__(self, terms: Sequence[str], cfg: ObservationSettings, foes: JunctionFoes) -> None:
        self.names = list(terms)
        self.terms = [TERMS[t] for t in self.names]
        self.cfg = cfg
        self.foes = foes
        self.width = sum(t.width(cfg) for t in self.terms)
        self.needs_positions = "neighbours" in self.names

    def space(self) -> Space:
        """A slot's observation space."""
        low: list[float] = []
        high: list[float] = []
        for t in self.terms:
            n = t.width(self.cfg)
            low += [t.low] * n
            high += [t.high] * n
        return box(low, high)

    def observe(self, vid: str, route_length: float, last: Observation | None, res: VehicleMap,
                pos: Positions | None) -> Observation:
        """Vehicle `vid`'s observation (`last`: its previous one, kept while it is off the road)."""
        lane_id = ""
        speed = 0.0
        try:
            speed = res[vid][0] if vid in res else libsumo.vehicle.getSpeed(vid)
            lane_id = libsumo.vehicle.getLaneID(vid)
        except libsumo.TraCIException:
            lane_id = ""
        if not lane_id:  # gone, or off the road for a moment (teleporting): as last seen
            return last if last is not None else np.zeros(self.width, dtype=np.float32)
        view = View(vid, speed, lane_id, lane_id.startswith(":"), max(1.0, libsumo.vehicle.getAllowedSpeed(vid)),
                    route_length, res, pos, self.foes, self.cfg)
        vec = np.concatenate([np.asarray(t.observe(view), dtype=np.float64).ravel() for t in self.terms])
        return vec.astype(np.float32)
