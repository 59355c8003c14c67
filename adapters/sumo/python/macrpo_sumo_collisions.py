"""Where the vehicles are (positions and headings, for the learners' box check and their
`neighbours` observation), and the box check: the collisions of learning vehicles that
SUMO's own check misses (macrpo_sumo_vehicles' module doc says when).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import NamedTuple, Protocol

import libsumo
import numpy as np

from macrpo_sumo_common import VehicleMap
from macrpo_sumo_metrics import VehicleInfo
from macrpo_sumo_signals import FloatArray

Pair = tuple[str, str]
"""Two vehicle ids, the smaller first."""


class Positions(NamedTuple):
    """Every vehicle on the road: ids, (x, y) m, heading rad (about z from +x), speed m/s."""

    ids: list[str]
    xy: FloatArray
    heading: FloatArray
    speed: FloatArray


def positions(res: VehicleMap) -> Positions:
    """Where the vehicles of `res` on the road are now."""
    ids = [v for v, r in res.items() if r[1]]
    get_pos, get_angle = libsumo.vehicle.getPosition, libsumo.vehicle.getAngle
    xy = np.zeros((len(ids), 2))
    heading = np.zeros(len(ids))
    speed = np.zeros(len(ids))
    keep = np.ones(len(ids), dtype=bool)
    for i, v in enumerate(ids):
        try:
            xy[i] = get_pos(v)
            heading[i] = math.radians(90.0 - get_angle(v))
        except libsumo.TraCIException:  # removed in this step (a collision)
            keep[i] = False
        speed[i] = res[v][0]
    if not keep.all():
        ids = [v for v, k in zip(ids, keep, strict=True) if k]
        xy, heading, speed = xy[keep], heading[keep], speed[keep]
    return Positions(ids, xy, heading, speed)


def boxes_overlap(p: FloatArray, c1: float, s1: float, dim1: FloatArray,
                  q: FloatArray, c2: float, s2: float, dim2: FloatArray) -> bool:
    """Whether two oriented boxes overlap (separating axes): centres p, q, heading cosines and
    sines, (length, width) each."""
    d = q - p
    for ux, uy in ((c1, s1), (-s1, c1), (c2, s2), (-s2, c2)):
        r1 = dim1[0] / 2 * abs(c1 * ux + s1 * uy) + dim1[1] / 2 * abs(-s1 * ux + c1 * uy)
        r2 = dim2[0] / 2 * abs(c2 * ux + s2 * uy) + dim2[1] / 2 * abs(-s2 * ux + c2 * uy)
        if abs(d[0] * ux + d[1] * uy) > r1 + r2:
            return False
    return True


class Ends(Protocol):
    """A learner as the box check sees it: whether its life has ended (a nonzero flag)."""

    @property
    def end(self) -> int: ...


Box = tuple[FloatArray, float, float]
"""A box's centre, heading cosine and sine."""


class BoxCheck:
    """The learners' box check of one episode: each pair counted once."""

    def __init__(self) -> None:
        self.pairs: set[Pair] = set()
        """Vehicle pairs whose boxes overlapped."""
        self.overlaps = 0
        """Collisions found by the box check alone."""
        self._prev_boxes: dict[str, Box] = {}

    def check(self, pos: Positions, learners: Mapping[str, Ends], vinfo: Mapping[str, VehicleInfo],
              sumo_pairs: set[Pair], collide: Callable[[str, str], None]) -> None:
        """Learning vehicles (`learners`, by id; read anew at each hit, as `collide` may end
        lives) whose box overlaps another vehicle's between the last step and this one, at any
        of four instants (positions and headings interpolated linearly; at this step only for a
        vehicle that just departed). `collide(learner, other)` is called once per new pair
        that neither this check nor SUMO (`sumo_pairs`) found before."""
        ids, xy, heading, _ = pos
        prev = self._prev_boxes
        if not ids:
            self._prev_boxes = {}
            return
        dims = np.array([(vinfo.get(v) or (0, 0, 5.0, 1.8, 1.5))[2:4] for v in ids])
        c, s = np.cos(heading), np.sin(heading)
        centre = xy - np.stack([c, s], axis=1) * (dims[:, :1] / 2.0)
        self._prev_boxes = {v: (centre[i].copy(), c[i], s[i]) for i, v in enumerate(ids)}
        reach = np.hypot(dims[:, 0], dims[:, 1]) / 2.0
        index = {v: i for i, v in enumerate(ids)}

        def box_at(k: int, f: float) -> Box:
            """Vehicle k's box a share f of the step after the last one."""
            last = prev.get(ids[k])
            if last is None or f >= 1.0:
                return centre[k], c[k], s[k]
            p = last[0] + f * (centre[k] - last[0])
            hc, hs = last[1] + f * (c[k] - last[1]), last[2] + f * (s[k] - last[2])
            n = math.hypot(hc, hs) or 1.0
            return p, hc / n, hs / n

        # Where each vehicle was at the last step (where it is now if it just departed).
        last_centre = np.array([prev[v][0] if v in prev else centre[k] for k, v in enumerate(ids)])
        for vid, life in list(learners.items()):
            i = index.get(vid)
            if i is None or life.end:
                continue
            # Closest approach of the centres over the step (relative motion taken as linear):
            # farther apart than the two bounding circles, two boxes cannot have touched.
            r1 = centre - centre[i]
            r0 = last_centre - last_centre[i]
            dr = r1 - r0
            f = np.clip(-(r0 * dr).sum(axis=1) / np.maximum((dr * dr).sum(axis=1), 1e-12), 0.0, 1.0)
            closest = np.hypot(*(r0 + f[:, None] * dr).T)
            near = np.flatnonzero(closest < reach + reach[i])
            for j in near.tolist():
                if j == i:
                    continue
                other = ids[j]
                pair = (min(vid, other), max(vid, other))
                if pair in self.pairs or pair in sumo_pairs:
                    continue
                hit_now = False
                # A vehicle that just departed has no last position (it was not on the road): a
                # pair with one is checked at this step only.
                both_moved = vid in prev and other in prev
                for g in (0.25, 0.5, 0.75, 1.0) if both_moved else (1.0,):
                    pi, ci, si = box_at(i, g)
                    pj, cj, sj = box_at(j, g)
                    if boxes_overlap(pi, ci, si, dims[i], pj, cj, sj, dims[j]):
                        hit_now = True
                        break
                if not hit_now:
                    continue
                self.pairs.add(pair)
                self.overlaps += 1
                collide(vid, other)
                # The two stay on the road (SUMO's driver takes the learner back): removing a
                # vehicle inside a junction through libsumo made SUMO 1.28 crash in its next
                # step (a segmentation fault, reproduced; SUMO's own collision removal does not).
                break
