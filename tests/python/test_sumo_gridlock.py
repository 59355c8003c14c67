"""Gridlock as the SUMO adapter ends an episode on it: a vehicle standing still for
`simulation.gridlock_after` seconds (here one the test stops for good) ends the episode at the
next decision, terminated, with the penalty and the metrics that say so; planned stops do not
count; without it the episode runs to the horizon."""

from __future__ import annotations

from collections.abc import Iterator

import libsumo
import numpy as np
import pytest
from sumo_support import Make, adapter_pool, grid_cfg, random_allowed

import macrpo_sumo as ms
from macrpo_adapter import TERMINATED, TRUNCATED, Step


@pytest.fixture
def adapters() -> Iterator[Make]:
    yield from adapter_pool()


def _play(ad: ms.SumoAdapter, stop: str | None) -> tuple[list[Step], float | None]:
    """One episode with random allowed actions; the first vehicle on the road after 20 s of
    agent time is stopped for good (`stop = "speed"`: its speed set to 0; `"parking"`: a
    planned stop of 10000 s where it is). Returns the steps and when it was stopped (agent s)."""
    rng = np.random.default_rng(2)
    steps = [ad.reset(5)]
    t0 = libsumo.simulation.getTime()
    stopped_at: float | None = None
    while not steps[-1].ended:
        now = libsumo.simulation.getTime()
        if stop is not None and stopped_at is None and now - t0 >= 20.0:
            v = next(v for v in libsumo.vehicle.getIDList() if libsumo.vehicle.getSpeed(v) > 1.0)
            if stop == "speed":
                libsumo.vehicle.setSpeed(v, 0.0)
            else:
                lane = libsumo.vehicle.getLaneID(v)
                edge = libsumo.lane.getEdgeID(lane)
                pos = min(libsumo.vehicle.getLanePosition(v) + 40.0, libsumo.lane.getLength(lane) - 1.0)
                libsumo.vehicle.setStop(v, edge, pos, int(lane.rsplit("_", 1)[1]), 10000.0)
            stopped_at = now - t0
        steps.append(ad.step(random_allowed(rng, steps[-1].agents)))
    return steps, stopped_at


def test_a_vehicle_standing_still_ends_the_episode_as_a_gridlock(adapters: Make) -> None:
    cfg = grid_cfg(simulation={"warmup": 20.0, "horizon": 600.0, "gridlock_after": 60.0},
                   signals={"gridlock_penalty": -7.0})
    ad = adapters(cfg)
    steps, stopped_at = _play(ad, "speed")
    assert stopped_at is not None
    last = steps[-1]
    m = last.metrics
    assert m["gridlock"] == 1.0
    # Detected at the first decision at least 60 s after it stopped (it slows down first: SUMO
    # counts the waiting time from when it fell below 0.1 m/s).
    interval = ad.settings.decision_interval
    assert stopped_at + 60.0 <= m["gridlock_at_s"] <= stopped_at + 60.0 + 2 * interval + 10.0, (stopped_at, m)
    assert len(steps) - 1 == round(m["gridlock_at_s"] / interval)
    assert m["reward_gridlock"] == -7.0
    for a in last.agents:
        assert a.flags & TERMINATED and not a.flags & TRUNCATED
    # The penalty is in the last reward: the step before the gridlock gave a reward of a few units.
    assert all(a.reward < -6.0 for a in last.agents), [a.reward for a in last.agents]
    assert not ad.active
    # The next episode starts afresh.
    again = ad.reset(6)
    assert not again.ended and ad.active


def test_no_gridlock_without_a_stuck_vehicle_nor_for_a_planned_stop(adapters: Make) -> None:
    cfg = grid_cfg(simulation={"warmup": 20.0, "horizon": 300.0, "gridlock_after": 60.0})
    ad = adapters(cfg)
    for stop in (None, "parking"):
        steps, _ = _play(ad, stop)
        m = steps[-1].metrics
        assert m["gridlock"] == 0.0 and m["gridlock_at_s"] == 300.0 and m["reward_gridlock"] == 0.0, (stop, m)
        assert len(steps) - 1 == round(300.0 / ad.settings.decision_interval)
        assert all(a.flags & TRUNCATED for a in steps[-1].agents)


def test_gridlock_after_zero_never_ends_early(adapters: Make) -> None:
    cfg = grid_cfg(simulation={"warmup": 20.0, "horizon": 300.0, "gridlock_after": 0.0})
    ad = adapters(cfg)
    steps, _ = _play(ad, "speed")
    assert steps[-1].metrics["gridlock"] == 0.0
    assert len(steps) - 1 == round(300.0 / ad.settings.decision_interval)
