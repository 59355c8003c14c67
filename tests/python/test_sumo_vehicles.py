"""The SUMO adapter's learning vehicles (macrpo_sumo_vehicles) on the unsignalised junction of
scenarios/sumo/unsignalised, with scripted route files: slots against SUMO's own departures and
arrivals, picks, actions, lane-change masks, collisions and teleports, the shield, rewards as
their terms, and a bad action. Where a test compares with SUMO run on its own, that run
happens after the adapter is closed (libsumo: one simulation per process)."""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import libsumo
import numpy as np
import pytest
from sumo_support import SCEN, Make, adapter_pool, intersection_network, mask_of

import macrpo_sumo as ms
from macrpo_adapter import ACTIVE, JOINED, TERMINATED, TRUNCATED, Agent, AgentError
from macrpo_config import resolved
from macrpo_sumo_vehicles import pick_hash


@pytest.fixture
def adapters() -> Iterator[Make]:
    yield from adapter_pool()


Routes = Callable[[str], str]
"""Writes a route file of the text inside <routes>; its path."""


@pytest.fixture
def routes(tmp_path: Path) -> Callable[[str], str]:
    """`routes(text)`: a route file with `text` inside <routes>."""
    def write(text: str) -> str:
        path = os.path.join(tmp_path, f"r{abs(hash(text))}.rou.xml")
        with open(path, "w") as f:
            f.write(f'<?xml version="1.0" encoding="UTF-8"?>\n<routes>\n{text}\n</routes>\n')
        return path

    return write


def unsignalised(route_file: str, vehicles: dict[str, Any], **simulation: Any) -> dict[str, Any]:
    d = os.path.join(SCEN, "unsignalised")
    return resolved("sumo", {
        "name": "unsignalised",
        "network": {"nodes": os.path.join(d, "unsignalised.nod.xml"), "edges": os.path.join(d, "unsignalised.edg.xml")},
        "demand": {"route_files": [route_file]},
        "simulation": {"step_length": 1.0, "warmup": 0.0, "horizon": 120.0, "collision_check_junctions": True,
                       **simulation},
        "signals": {"learn": False}, "vehicles": vehicles})


# Three scripted vehicles: a learns (type `cav`), b is human-driven, c learns and departs after a
# has arrived, so with one slot it reuses a's. a: south to north (400 m), b: west to east, c:
# north to south.
THREE = """    <vType id="cav" sigma="0" speedFactor="1" speedDev="0"/>
    <vType id="human" sigma="0" speedFactor="1" speedDev="0"/>
    <vehicle id="a" type="cav" depart="1" departSpeed="max"><route edges="S2C C2N"/></vehicle>
    <vehicle id="b" type="human" depart="2" departSpeed="max"><route edges="W2C C2E"/></vehicle>
    <vehicle id="c" type="cav" depart="50" departSpeed="max"><route edges="N2C C2S"/></vehicle>"""


Log = list[tuple[int, Sequence[Agent]]]
Policy = Callable[[int, int, Agent], float]


def play(adapter: ms.SumoAdapter, seed: int, policy: Policy, steps: int = 10_000) -> tuple[Log, Mapping[str, float]]:
    """Runs an episode; returns [(step, agents)] and the metrics."""
    step = adapter.reset(seed)
    log = [(0, step.agents)]
    for t in range(1, steps + 1):
        act = np.asarray([policy(t, k, a) for k, a in enumerate(step.agents)], dtype=np.float32)
        step = adapter.step(act)
        log.append((t, step.agents))
        if step.ended:
            return log, step.metrics
    raise AssertionError("the episode did not end")


def sumo_alone(args: list[str], steps: int) -> dict[str, list[Any]]:
    """SUMO on its own with the adapter's episode arguments: {vid: [departure s, arrival s]}."""
    libsumo.start(["sumo", *args])
    times = {}
    try:
        for _ in range(steps):
            libsumo.simulationStep()
            now = libsumo.simulation.getTime()
            for v in libsumo.simulation.getDepartedIDList():
                times[v] = [now, None]
            for v in libsumo.simulation.getArrivedIDList():
                times[v][1] = now
    finally:
        libsumo.close()
    return times


def test_slots_join_leave_and_are_reused(adapters: Make, routes: Routes, tmp_path: Path) -> None:
    """With SUMO driving (control = sumo), the slots follow SUMO's own departures and arrivals:
    a joins slot 0 in the step it departs, b never learns, a leaves terminated in the step it
    arrives, c reuses slot 0; nothing is active between a's arrival and c's departure; the
    episode ends (ended) at the horizon with nobody left."""
    ad = adapters(unsignalised(routes(THREE), {"max_agents": 1, "select": {"types": ["cav"]}, "control": "sumo"}))
    spec = ad.spec()
    assert spec["agents"] == ["vehicle_0"] and spec["groups"] == ["vehicles"] and spec["idle_steps"]
    log, metrics = play(ad, 3, lambda t, k, a: 0.0)
    net = os.path.join(tmp_path, "unsignalised.net.xml")
    shutil.copy(ad.net.net_file, net)  # the adapter's temp dir goes with it
    args = [net if a == ad.net.net_file else a for a in ad._last_args]
    ad.close()
    times = sumo_alone(args, 121)
    events: list[tuple[str, int, Any]] = []
    for t, agents in log:
        a = agents[0]
        if a.flags & JOINED:
            events.append(("join", t, a.life))
        if a.flags & (TERMINATED | TRUNCATED):
            events.append(("leave", t, a.flags))
    want = [("join", int(times["a"][0]), "a"), ("leave", int(times["a"][1]), ACTIVE | TERMINATED),
            ("join", int(times["c"][0]), "c"), ("leave", int(times["c"][1]), ACTIVE | TERMINATED)]
    assert events == want, f"events {events}, SUMO alone says {want}"
    idle = [t for t, agents in log if times["a"][1] < t < times["c"][0] and agents[0].flags]
    assert not idle, f"slot 0 active between a's arrival and c's departure at steps {idle}"
    assert metrics["vehicle_lives"] == 2 and metrics["vehicle_arrival_rate"] == 1.0 and metrics["unslotted"] == 0


def test_unslotted_and_share(adapters: Make, routes: Routes) -> None:
    """A picked vehicle that finds every slot taken is SUMO's for its whole trip (`unslotted`);
    `share` picks by a hash of the seed and the id: the same seed picks the same vehicles."""
    text = "\n".join(f'    <vehicle id="v{i}" depart="{i}" departSpeed="max"><route edges="S2C C2N"/></vehicle>'
                     for i in range(1, 21))
    ad = adapters(unsignalised(routes(text), {"max_agents": 2, "share": 0.5, "control": "sumo"}, horizon=60.0))

    def picked(seed: int) -> tuple[list[str], Mapping[str, float]]:
        log, metrics = play(ad, seed, lambda t, k, a: 0.0)
        return [a.life for _, agents in log for a in agents if a.life], metrics

    lives1, m1 = picked(5)
    lives2, _ = picked(5)
    lives3, _ = picked(6)
    assert lives1 == lives2, "same seed, other picks"
    assert lives1 != lives3, "another seed picked the same vehicles"
    assert m1["unslotted"] > 0 and m1["vehicle_lives"] == len(lives1)
    hashed = [f"v{i}" for i in range(1, 21) if pick_hash(5, f"v{i}") < 0.5]
    assert set(lives1) <= set(hashed), f"lives {lives1} not among the hashed picks {hashed}"
    assert len(lives1) + m1["unslotted"] == len(hashed)


def test_discrete_actions_change_the_speed(adapters: Make, routes: Routes) -> None:
    """Discrete actions move the speed by the chosen acceleration within one step (SUMO's checks
    on, free road): brake from the departure speed, then accelerate, then keep."""
    ad = adapters(unsignalised(routes(THREE), {"max_agents": 1, "select": {"types": ["cav"]}, "action": "discrete",
                                               "discrete_accel": 1.5, "discrete_decel": 2.0, "safety": "sumo"}))
    ad.reset(1)
    assert ad._veh is not None
    while not ad._veh.by_vid:
        ad.step(np.zeros(1, dtype=np.float32))
    speeds = []
    for a in [2, 2, 2, 1, 1, 0, 0]:
        v0 = libsumo.vehicle.getSpeed("a")
        step = ad.step(np.asarray([a], dtype=np.float32))
        speeds.append((a, v0, libsumo.vehicle.getSpeed("a")))
        assert mask_of(step.agents[0]) is not None and list(mask_of(step.agents[0])) == [True, True, True]
    for a, v0, v1 in speeds:
        want = {0: v0, 1: v0 + 1.5, 2: max(0.0, v0 - 2.0)}[a]
        assert abs(v1 - want) < 1e-6, f"action {a}: speed {v0:.3f} -> {v1:.3f}, expected {want:.3f}"


def test_lane_change_masks(adapters: Make, routes: Routes) -> None:
    """On two lanes the mask allows `left` only with a lane to the left and `right` only with one
    to the right, as SUMO's lane index says; inside the junction neither."""
    path = routes('    <vType id="cav" sigma="0" speedFactor="1" speedDev="0"/>\n'
                  '    <vehicle id="a" type="cav" depart="1" departLane="0"><route edges="S2C C2N"/></vehicle>')
    ad = adapters(resolved("sumo", {"name": "lanes", "network": intersection_network(),
                                    "demand": {"route_files": [path]}, "simulation": {"horizon": 60.0},
                                    "signals": {"learn": False},
                                    "vehicles": {"max_agents": 1, "action": "discrete", "lane_change": True}}))
    assert ad.spec()["action_spaces"][0] == {"kind": "discrete", "n": 5}
    ad.reset(1)
    seen = set()
    action = 0.0
    for _ in range(60):
        a = ad.step(np.asarray([action], dtype=np.float32)).agents[0]
        if not a.flags & ACTIVE:
            continue  # not departed yet
        if a.flags & (TERMINATED | TRUNCATED):
            break
        lane = libsumo.vehicle.getLaneID("a")
        idx = libsumo.vehicle.getLaneIndex("a")
        inside = lane.startswith(":")
        n = 1 if inside else libsumo.edge.getLaneNumber(libsumo.vehicle.getRoadID("a"))
        want = [True, True, True, (not inside) and idx + 1 < n, (not inside) and idx > 0]
        assert list(mask_of(a)) == want, f"lane {lane}: mask {list(mask_of(a))}, expected {want}"
        seen.add((inside, idx))
        action = 3.0 if want[3] else 0.0  # go left where allowed
    assert (False, 1) in seen and (False, 0) in seen, f"lanes seen {seen}: the change left did not happen"


def two_on_a_collision_course(routes: Routes, route_a: str, route_b: str) -> dict[str, Any]:
    """Two learners without SUMO's checks, 50 m before the junction at 5 m/s each (they meet in
    it when both keep their speed), collisions removing both."""
    text = f"""    <vType id="cav" sigma="0" speedFactor="1" speedDev="0"/>
    <vehicle id="a" type="cav" depart="1" departPos="150" departSpeed="5"><route edges="{route_a}"/></vehicle>
    <vehicle id="b" type="cav" depart="1" departPos="150" departSpeed="5"><route edges="{route_b}"/></vehicle>"""
    return unsignalised(routes(text),
                        {"max_agents": 2, "safety": "off", "reward": {"collision": 10.0, "time_loss": 1.0}},
                        collision_action="remove")


def ends_of(log: Log) -> list[tuple[int, int, int, float]]:
    return [(t, k, a.flags, a.reward) for t, agents in log for k, a in enumerate(agents)
            if a.flags & (TERMINATED | TRUNCATED)]


def test_a_crossing_only_the_box_check_sees(adapters: Make, routes: Routes) -> None:
    """With every check off, two learners driven straight across each other at the junction
    both leave terminated with the collision term, in one step; SUMO misses this crossing, the
    box check finds it."""
    ad = adapters(two_on_a_collision_course(routes, "S2C C2N", "W2C C2E"))
    log, metrics = play(ad, 1, lambda t, k, a: 0.0)  # both keep 5 m/s into the junction
    ends = ends_of(log)
    assert len(ends) == 2 and all(f == ACTIVE | TERMINATED for _, _, f, _ in ends), f"ends {ends}"
    assert ends[0][0] == ends[1][0], f"not in one step: {ends}"
    assert all(r <= -10.0 for *_, r in ends), f"rewards {ends}: the collision term is missing"
    assert metrics["vehicle_collisions"] == 2 and metrics["collisions"] == 1 and metrics["box_collisions"] == 1


def test_a_collision_sumo_reports_and_removes(adapters: Make, routes: Routes) -> None:
    """A crossing SUMO reports itself (a left turn into the oncoming car): SUMO's collision action
    removes both and lists them as arrived; they count as collided, not arrived, once."""
    ad = adapters(two_on_a_collision_course(routes, "N2C C2S", "S2C C2W"))
    log, metrics = play(ad, 1, lambda t, k, a: 0.0)
    ends = ends_of(log)
    assert len(ends) == 2 and all(f == ACTIVE | TERMINATED and r <= -10.0 for _, _, f, r in ends), f"ends {ends}"
    assert metrics["collisions"] == 1 and metrics["box_collisions"] == 0 and metrics["arrived"] == 0
    assert metrics["vehicle_arrival_rate"] == 0.0


def test_a_teleport_truncates(adapters: Make, routes: Routes) -> None:
    """A learner that stops on the road for good is teleported by SUMO after 5 s: truncated."""
    text = """    <vType id="cav" sigma="0" speedFactor="1" speedDev="0"/>
    <vehicle id="a" type="cav" depart="1" departSpeed="max"><route edges="S2C C2N"/></vehicle>
    <vehicle id="h" depart="3" departSpeed="max"><route edges="S2C C2N"/></vehicle>"""
    ad = adapters(unsignalised(routes(text), {"max_agents": 1, "select": {"types": ["cav"]}, "action": "discrete",
                                              "safety": "sumo"}, time_to_teleport=5.0))
    log, metrics = play(ad, 1, lambda t, k, a: 2.0)
    ends = ends_of(log)
    assert ends and ends[0][2] == ACTIVE | TRUNCATED, f"ends {ends}"
    assert metrics["vehicle_teleports"] == 1 and metrics["teleports"] >= 1


def run_shield(adapters: Make, routes: Routes, safety: str,
               with_foe: bool = True) -> tuple[Log, Mapping[str, float], list[dict[str, str]]]:
    foe = ('    <vehicle id="h" type="human" depart="1" departPos="120" departSpeed="8">'
           '<route edges="E2C C2W"/></vehicle>') if with_foe else ""
    text = f"""    <vType id="cav" sigma="0" speedFactor="1" speedDev="0"/>
    <vType id="human" sigma="0" speedFactor="1" speedDev="0"/>
    <vehicle id="a" type="cav" depart="1" departPos="120" departSpeed="8"><route edges="W2C C2N"/></vehicle>
{foe}"""
    reward = {"collision": 10.0, "time_loss": 1.0}
    if safety == "shield":
        reward["shield"] = 1.0
    ad = adapters(unsignalised(routes(text), {"max_agents": 1, "select": {"types": ["cav"]}, "action": "discrete",
                                              "safety": safety, "reward": reward}, collision_action="warn"))
    lanes = []
    ad.sumo_step_listener = lambda a: lanes.append(
        {v: libsumo.vehicle.getRoadID(v) for v in ("a", "h") if v in libsumo.vehicle.getIDList()})
    log, metrics = play(ad, 1, lambda t, k, a: 1.0)  # accelerate, always
    ad.close()
    return log, metrics, lanes


def test_the_shield_stops_an_unsafe_entry(adapters: Make, routes: Routes) -> None:
    """The shield (`safety = "shield"`): a learner turning left from the minor road that always
    accelerates meets the oncoming minor car it must yield to. Without the shield (`junction`)
    the two collide; with it the learner is stopped at the line, the steps are counted and
    penalised, the foe crosses first, and the learner then turns and arrives. SUMO's own
    getJunctionFoes of the learner does not list this foe (only the foe's list has the learner),
    so the test fails unless the shield reads both sides."""
    _, m, _ = run_shield(adapters, routes, "junction")
    assert m["vehicle_collisions"] == 1, f"without the shield they should collide: {m}"
    _, m, lanes = run_shield(adapters, routes, "shield")
    assert m["vehicle_collisions"] == 0 and m["box_collisions"] == 0 and m["collisions"] == 0, f"collided: {m}"
    assert m["vehicle_arrival_rate"] == 1.0, f"the learner did not arrive: {m}"
    assert m["shield_steps"] >= 1, f"the shield never acted: {m}"
    assert m["reward_vehicle_shield"] <= -1.0, f"the shield term is missing: {m}"
    # The foe leaves the junction before the learner enters it.
    a_in = next(k for k, d in enumerate(lanes) if d.get("a", "W2C") not in ("W2C",))
    h_in = next(k for k, d in enumerate(lanes) if "h" in d)
    h_out = next(k for k, d in enumerate(lanes) if k > h_in and d.get("h") in ("C2W", None))
    assert h_out <= a_in, f"the learner entered at step {a_in}, before the foe left at {h_out}"


def test_a_learner_alone_is_never_shielded(adapters: Make, routes: Routes) -> None:
    """With nobody to yield to, the shield never acts and the learner drives exactly as without."""
    _, alone_junction, _ = run_shield(adapters, routes, "junction", with_foe=False)
    _, alone_shield, _ = run_shield(adapters, routes, "shield", with_foe=False)
    assert alone_shield["shield_steps"] == 0, f"shielded with nobody to yield to: {alone_shield}"
    assert alone_shield["learning_time_loss_s"] == alone_junction["learning_time_loss_s"]


def test_no_join_in_the_last_step(adapters: Make, routes: Routes) -> None:
    """A picked vehicle that departs in the episode's last step does not join (it could not act
    before the end): at the end nobody is left active."""
    text = """    <vType id="cav" sigma="0"/>
    <vehicle id="a" type="cav" depart="1" departSpeed="max"><route edges="S2C C2N"/></vehicle>
    <vehicle id="z" type="cav" depart="59" departSpeed="max"><route edges="W2C C2E"/></vehicle>"""
    ad = adapters(unsignalised(routes(text), {"max_agents": 2}, horizon=60.0))
    log, _ = play(ad, 1, lambda t, k, a: 0.0)
    assert "z" in ad._traffic.trips, "z never departed: the test tests nothing"
    last = log[-1][1]
    assert all(not a.flags & JOINED for a in last), f"a vehicle joined in the last step: {last}"
    assert all(not a.flags & ACTIVE or a.flags & (TERMINATED | TRUNCATED) for a in last), \
        "an agent outlived the episode"
    assert len(log) == 61, f"{len(log)} results for a 60 s episode"


def test_rewards_are_their_weighted_terms(adapters: Make, routes: Routes) -> None:
    """Every vehicle reward is its weighted terms (the scene's per-slot reward terms)."""
    text = "\n".join(f'    <vehicle id="v{i}" depart="{2 * i}" departSpeed="max"><route edges="{r}"/></vehicle>'
                     for i, r in enumerate(["S2C C2N", "W2C C2E", "N2C C2E", "E2C C2W", "S2C C2W", "W2C C2N"] * 3))
    weights = {"time_loss": 1.0, "progress": 0.5, "arrival": 2.0, "jerk": 0.1, "acceleration": 0.05, "waiting": 0.2,
               "emergency_braking": 1.0, "collision": 5.0, "lane_keeping": 0.3}
    ad = adapters(unsignalised(routes(text), {"max_agents": 4, "reward": weights, "safety": "junction"}))
    n = len(ad.spec()["agents"])
    rng = np.random.default_rng(0)
    ad.reset(2)
    checked = 0
    while True:
        step = ad.step(rng.uniform(-1, 1, n).astype(np.float32))
        scene = ad.scene()
        assert scene is not None
        for k, a in enumerate(step.agents):
            if not a.flags & ACTIVE or a.flags & JOINED:
                continue
            terms = dict(scene["reward_terms"][k])
            total = sum(weights[t] * v for t, v in terms.items())
            assert abs(total - a.reward) < 1e-4, f"slot {k}: reward {a.reward} != weighted terms {terms}"
            checked += 1
        if step.ended:
            break
    assert checked > 50, f"only {checked} rewards checked"


def test_a_bad_action_names_its_slot(adapters: Make, routes: Routes) -> None:
    ad = adapters(unsignalised(routes(THREE), {"max_agents": 1, "select": {"types": ["cav"]}, "action": "discrete"}))
    ad.reset(1)
    assert ad._veh is not None
    while not ad._veh.by_vid:
        ad.step(np.zeros(1, dtype=np.float32))
    with pytest.raises(AgentError) as e:
        ad.step(np.asarray([7.0], dtype=np.float32))
    assert e.value.agent == "vehicle_0" and "Discrete(3)" in str(e.value)
