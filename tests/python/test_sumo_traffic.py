"""The SUMO adapter's traffic against SUMO's own accounts: episode metrics against tripinfo and
summary outputs, every observation and reward term against libsumo's getters, flows written
as route XML and driven, the hooks, and determinism at a seed."""

from __future__ import annotations

import json
import os
import re
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import libsumo
import numpy as np
import pytest
from sumo_support import GRID_FLOWS, Make, adapter_pool, grid_cfg, mask_of, obs_of, random_allowed

import macrpo_sumo as ms
from macrpo_adapter import HookError, Step
from macrpo_config import resolved
from macrpo_sumo_common import EMERGENCY_MARGIN, sumo_seed
from macrpo_sumo_demand import flows_to_routes
from macrpo_sumo_observations import TERMS as OBS_TERMS
from macrpo_sumo_rewards import TERMS as REWARD_TERMS


@pytest.fixture
def adapters() -> Iterator[Make]:
    yield from adapter_pool()


def play(ad: ms.SumoAdapter, seed: int, rng: np.random.Generator) -> Step:
    """One episode with random allowed actions; its last step."""
    step = ad.reset(seed)
    while not step.ended:
        step = ad.step(random_allowed(rng, step.agents))
    return step


def _parse_tripinfo(path: str) -> list[dict[str, Any]]:
    out = []
    for e in ET.parse(path).getroot():
        if e.tag == "tripinfo":
            out.append({k: (float(e.attrib[k]) if k != "id" else e.attrib[k])
                        for k in ("id", "depart", "departDelay", "arrival", "duration", "timeLoss", "waitingTime")})
    return out


def _hard_run(tmp_path: Path, sumo_args: list[str], signals: dict[str, Any]) -> dict[str, Any]:
    """The grid with more traffic than a lane takes (vehicles wait for insertion), drivers who
    plan to brake at 1.5 m/s^2 at most and a 1 s yellow (so they brake harder: emergency
    braking, as the adapter counts it, beyond the vType's decel), and teleports after 25 s."""
    flows = [dict(f) for f in GRID_FLOWS]
    flows[0]["vehicles_per_hour"] = 2400
    vtypes = os.path.join(tmp_path, "types.rou.xml")
    with open(vtypes, "w") as f:
        f.write('<routes><vType id="soft" decel="1.5" emergencyDecel="9"/></routes>')
    for fl in flows[:4]:
        fl["vehicle_type"] = "soft"
    return grid_cfg(demand={"flows": flows, "route_files": [vtypes]},
                    simulation={"warmup": 60.0, "horizon": 300.0, "time_to_teleport": 25.0, "sumo_args": sumo_args},
                    signals={"yellow_time": 1.0, **signals})


def test_metrics_match_tripinfo_and_summary(adapters: Make, tmp_path: Path) -> None:
    """The adapter's episode metrics against SUMO's own tripinfo (write-unfinished,
    write-undeparted) and summary outputs of the same run."""
    ti, su = os.path.join(tmp_path, "trips.xml"), os.path.join(tmp_path, "summary.xml")
    cfg = _hard_run(tmp_path, ["--tripinfo-output", ti, "--tripinfo-output.write-unfinished", "true",
                               "--tripinfo-output.write-undeparted", "true", "--summary-output", su],
                    {"reward": {"queue": 1.0, "throughput": 1.0, "emergency_stops": 1.0}})
    ad = adapters(cfg)
    ref: dict[str, Any] = {"speed": {}, "braking": set(), "onsets": 0, "acc_braking": set(), "acc_onsets": 0,
                           "instant_stops": 0}

    def listen(_ad: ms.SumoAdapter) -> None:
        # Emergency braking counted here from libsumo's speeds: a speed drop over the step
        # beyond the vType's decel (teleports excluded). SUMO's getAcceleration misses one
        # case: a vehicle SUMO stops at once before a red light ("emergency stop", a warning)
        # gets speed 0 with acceleration 0; both counts are kept, and those stops counted.
        jumped = set(libsumo.simulation.getStartingTeleportIDList()) | set(libsumo.simulation.getEndingTeleportIDList())
        braking, acc_braking, speeds = set(), set(), {}
        for v in libsumo.vehicle.getIDList():
            sp, lane = libsumo.vehicle.getSpeed(v), libsumo.vehicle.getLaneID(v)
            speeds[v] = sp
            p = ref["speed"].get(v)
            decel = libsumo.vehicle.getDecel(v)
            if lane and p is not None and v not in jumped:
                if p - sp > (decel + EMERGENCY_MARGIN) * 1.0:
                    braking.add(v)
                if sp < 0.1 and p > 0.1 + libsumo.vehicle.getEmergencyDecel(v) * 1.0:
                    ref["instant_stops"] += 1
            if lane and libsumo.vehicle.getAcceleration(v) < -decel - EMERGENCY_MARGIN:
                acc_braking.add(v)
        ref["onsets"] += len(braking - ref["braking"])
        ref["acc_onsets"] += len(acc_braking - ref["acc_braking"])
        ref["braking"], ref["acc_braking"], ref["speed"] = braking, acc_braking, speeds

    ad.sumo_step_listener = listen
    m = play(ad, 11, np.random.default_rng(3)).metrics
    t0, t_end = ad._t0, ad._t_end
    assert t0 is not None
    ad.close()  # SUMO writes the outputs now, at t_end
    window = []
    for r in _parse_tripinfo(ti):
        intended = (r["depart"] if r["depart"] >= 0 else t_end) - r["departDelay"]
        if t0 - 1e-6 <= intended < t_end - 1e-6:
            window.append(r)
    arrived = [r for r in window if r["arrival"] >= 0]
    undeparted = [r for r in window if r["depart"] < 0]
    departed = [r for r in window if r["depart"] >= 0]
    exp: dict[str, float] = {
        "arrived": len(arrived), "departed": len(departed), "not_inserted": len(undeparted),
        "mean_travel_time_s": np.mean([r["duration"] for r in arrived]),
        "mean_delay_s": np.mean([r["timeLoss"] + r["departDelay"] for r in window]),
        "mean_waiting_s": np.mean([r["waitingTime"] for r in departed]),
        "throughput_per_h": len(arrived) * 3600.0 / 300.0,
    }
    rows = [e for e in ET.parse(su).getroot() if e.tag == "step"]
    by_t = {float(e.attrib["time"]): e for e in rows}
    agent_rows = [e for e in rows if t0 - 1e-6 <= float(e.attrib["time"]) <= t_end - 1.0 + 1e-6]
    exp["mean_queue"] = float(np.mean([float(e.attrib["halting"]) for e in agent_rows]))
    exp["teleports"] = float(by_t[t_end - 1.0].attrib["teleports"]) - float(by_t[t0 - 1.0].attrib["teleports"])
    exp["emergency_braking"] = ref["onsets"]
    exp["collisions"] = float(by_t[t_end - 1.0].attrib["collisions"]) - float(by_t[t0 - 1.0].attrib["collisions"])
    # Tolerances: counts exact; tripinfo writes times with 2 decimals, so means of times agree
    # to 0.005 s (rounding of each value), checked at 0.01 s. Waiting: the adapter reports
    # SUMO's accumulated waiting time, which leaves out the step of an instant "emergency stop"
    # at a red light that tripinfo's waitingTime counts: one step (1 s) per such stop is
    # allowed on top.
    instant = ref["instant_stops"]
    tol = {"mean_travel_time_s": 0.01, "mean_delay_s": 0.01, "mean_queue": 1e-9,
           "mean_waiting_s": 0.01 + 1.0 * instant / max(len(departed), 1)}
    assert abs(ref["acc_onsets"] - ref["onsets"]) <= instant + m["teleports"] + m["collisions"], \
        f"emergency braking from speeds {ref['onsets']} vs getAcceleration {ref['acc_onsets']}: more apart " \
        f"than the {instant} instant stops and teleports explain"
    bad = [f"{k}: adapter {m[k]:.4f}, SUMO {v:.4f}" for k, v in exp.items() if abs(m[k] - v) > tol.get(k, 1e-9)]
    assert not bad, "; ".join(bad)
    assert exp["not_inserted"] > 0 and exp["arrived"] > 50 and exp["teleports"] > 0 and exp["emergency_braking"] > 0, \
        f"run too easy: {exp}"
    assert m["reward_queue"] < 0 and m["reward_throughput"] > 0, "reward sums"


FLOWS = [
    {"id": "late", "from": "left0A0", "to": "B0right0", "vehicles_per_hour": 360, "begin": 50.0, "end": 0.0},
    {"id": "param", "from": "bottom0A0", "to": "A1top0", "vehicles_per_hour": "rate", "begin": 0.0, "end": 100.0},
    {"id": "routed", "route": ["right0B0", "B0A0", "A0left0"], "vehicles_per_hour": 720, "begin": 10.0},
    {"id": "via", "from": "left1A1", "to": "B0bottom1", "via": ["A1B1"], "vehicles_per_hour": 400, "begin": 5.0},
    {"id": "after", "from": "left0A0", "to": "B0right0", "vehicles_per_hour": 100, "begin": 400.0},
]


def test_metrics_from_speeds_alone_equal_those_from_every_lane(adapters: Make, tmp_path: Path) -> None:
    """Without a term that counts per signal every step, the SUMO steps inside a decision
    interval read speeds alone (lanes at its last step): the episode's metrics, observations
    and rewards equal those of a run that reads every vehicle's lane every step (a step
    listener forces that), on a run with hard braking, teleports and insertion backlog."""
    cfg = _hard_run(tmp_path, [], {"reward": {"queue": 1.0, "diff_waiting_time": 1.0},
                                   "observation": ["phase", "density", "queue", "approaching", "waiting_time"]})
    runs = []
    for listener in (None, lambda _ad: None):
        ad = adapters(cfg)
        ad.sumo_step_listener = listener
        rng = np.random.default_rng(3)
        step = ad.reset(11)
        seen = []
        while not step.ended:
            step = ad.step(random_allowed(rng, step.agents))
            seen.append([(a.reward, None if a.obs is None else a.obs.tolist()) for a in step.agents])
        runs.append((step.metrics, seen))
        ad.close()
    (fast, fast_seen), (every, every_seen) = runs
    assert fast["emergency_braking"] > 0 and fast["teleports"] > 0 and fast["not_inserted"] > 0, fast
    assert fast == every
    assert fast_seen == every_seen


def test_flows_to_routes_writes_sorted_route_xml() -> None:
    """flows_to_routes: valid route XML, sorted by begin, rates and parameters resolved, a
    flow that would begin after the episode left out."""
    flows = resolved("sumo", {"demand": {"flows": FLOWS}})["demand"]["flows"]
    root = ET.fromstring(flows_to_routes(flows, {"rate": 900.0}, 360.0))
    assert root.tag == "routes"
    fl = [e for e in root if e.tag == "flow"]
    assert [e.get("id") for e in fl] == ["param", "via", "routed", "late"]
    got = {e.get("id"): e for e in fl}
    assert float(got["param"].attrib["vehsPerHour"]) == 900.0, "parameter resolved"
    assert float(got["late"].attrib["end"]) == 360.0, "end 0 -> horizon end"
    route = got["routed"].find("route")
    assert route is not None and route.get("edges") == "right0B0 B0A0 A0left0"
    assert got["via"].get("via") == "A1B1"
    assert got["late"].get("departLane") == "best" and got["late"].get("departSpeed") == "max", "defaults"


def test_flows_load_and_drive_with_a_drawn_rate(adapters: Make) -> None:
    """The flows file loads in SUMO and each flow's vehicles drive, with the parameter drawn
    anew per episode."""
    ad = adapters(grid_cfg(demand={"flows": FLOWS[:4]}, parameters={"rate": {"range": [600.0, 1200.0]}},
                           simulation={"warmup": 0.0, "horizon": 120.0}))
    seen = set()
    step = ad.reset(5)
    rate = ad._episode_params["rate"]
    assert 600.0 <= rate <= 1200.0, f"drawn rate {rate}"
    assert ad._tmp is not None
    with open(os.path.join(ad._tmp, "flows.rou.xml")) as f:
        assert f'vehsPerHour="{rate!r}"' in f.read(), "episode's flows file uses the drawn rate"

    def listen(_ad: ms.SumoAdapter) -> None:
        for v in libsumo.simulation.getDepartedIDList():
            seen.add(v.split(".")[0])

    ad.sumo_step_listener = listen
    rng = np.random.default_rng(0)
    while not step.ended:
        step = ad.step(random_allowed(rng, step.agents))
    assert seen == {"late", "param", "routed", "via"}, f"flows that drove: {sorted(seen)}"
    ad.reset(6)
    assert ad._episode_params["rate"] != rate, "parameter redrawn per episode"


HOOK_SOURCE = '''
import json, types, libsumo
LOG = {log!r}

def _log(kind, **kw):
    with open(LOG, "a") as f:
        f.write(json.dumps(dict(kind=kind, **kw)) + "\\n")

def _check_state(state):
    assert isinstance(state, types.MappingProxyType)
    try:
        state["time_s"] = 0
        raise RuntimeError("state is writable")
    except TypeError:
        pass
    bad = []
    for tls, s in state["signals"].items():
        for lane, l in s["lanes"].items():
            if l["vehicles"] != libsumo.lane.getLastStepVehicleNumber(lane):
                bad.append(lane)
            if l["halting"] != libsumo.lane.getLastStepHaltingNumber(lane):
                bad.append(lane)
            if abs(l["length_m"] - libsumo.lane.getLength(lane)) > 1e-9:
                bad.append(lane)
    return bad

def reward(state):
    bad = _check_state(state)
    out = {{t: float(s["green_phase"]) + 0.5 for t, s in state["signals"].items()}}
    _log("reward", time_s=state["time_s"], bad=bad, greens={{t: s["green_phase"] for t, s in state["signals"].items()}},
         out=out)
    return out

def observation(state):
    bad = _check_state(state)
    out = {{t: [state["time_s"], sum(l["vehicles"] for l in s["lanes"].values())] for t, s in state["signals"].items()}}
    _log("observation", time_s=state["time_s"], bad=bad, out=out)
    return out

def reset(sumo, episode):
    _log("reset", module=sumo.__name__, seed=episode["seed"], parameters=episode["parameters"],
         time_s=episode["time_s"], now=sumo.simulation.getTime())
'''


def test_hooks_are_called_and_used(adapters: Make, tmp_path: Path) -> None:
    """The three hooks are called with the right arguments, their results used."""
    log = os.path.join(tmp_path, "calls.jsonl")
    path = os.path.join(tmp_path, "hooks.py")
    with open(path, "w") as f:
        f.write(HOOK_SOURCE.format(log=log))
    ad = adapters(grid_cfg(simulation={"warmup": 30.0, "horizon": 50.0}, parameters={"demand": {"range": [0.9, 1.1]}},
                           demand={"scale": "demand"}, signals={"reward": {}, "observation": ["phase"]},
                           hooks={"reward": f"{path}:reward", "observation": f"{path}:observation",
                                  "observation_width": 2, "reset": f"{path}:reset"}))
    sp = ad.spec()
    assert sp["observation_spaces"][0]["low"][-2:] == ["-inf", "-inf"]
    assert sp["observation_spaces"][0]["high"][-2:] == ["inf", "inf"]
    seed = (1 << 40) + 12345
    step = ad.reset(seed)
    obs0 = obs_of(step.agents[0])
    steps = []
    rng = np.random.default_rng(1)
    while not step.ended:
        step = ad.step(random_allowed(rng, step.agents))
        steps.append(step.agents)
    ad.close()
    with open(log) as f:
        calls = [json.loads(l) for l in f]
    resets = [c for c in calls if c["kind"] == "reset"]
    rewards = [c for c in calls if c["kind"] == "reward"]
    obs = [c for c in calls if c["kind"] == "observation"]
    assert len(resets) == 1, f"{len(resets)} reset-hook calls for 1 reset"
    r = resets[0]
    assert r["module"] == "libsumo"
    assert r["seed"] == sumo_seed(seed)
    assert set(r["parameters"]) == {"demand"} and 0.9 <= r["parameters"]["demand"] <= 1.1
    assert r["time_s"] == 30.0 and r["now"] == 30.0, "reset hook time after warm-up 30 s"
    assert len(rewards) == 10 and len(obs) == 11, f"{len(rewards)} reward, {len(obs)} observation calls"
    assert all(not c["bad"] for c in rewards + obs), "state lanes disagree with libsumo"
    assert [c["time_s"] for c in rewards] == [5.0 * (k + 1) for k in range(10)], "reward state times"
    for k, c in enumerate(rewards):
        for a, t in enumerate(sorted(c["out"])):
            got = steps[k][a].reward
            assert abs(got - c["out"][t]) < 1e-9, f"reward {got} != hook {c['out'][t]} (weights empty)"
            assert int(np.argmax(obs_of(steps[k][a])[:2])) == c["greens"][t], "state green_phase = obs phase"
    assert np.allclose(obs0[-2:], obs[0]["out"]["A0"]), f"hook obs appended {obs0[-2:]} vs {obs[0]['out']['A0']}"
    assert np.allclose(obs_of(steps[-1][0])[-2:], obs[-1]["out"]["A0"]), "hook obs appended at steps"


@pytest.mark.parametrize("hook", ["reward", "observation"])
def test_a_hook_that_returns_no_dict_is_an_error_naming_the_hook_and_what_it_returned(
        adapters: Make, tmp_path: Path, hook: str) -> None:
    """A signal hook answers {traffic light id: value}: a list is named as such, not as a
    signal it left out."""
    path = os.path.join(tmp_path, "hooks.py")
    with open(path, "w") as f:
        f.write("def wrong(state):\n    return [1.0, 2.0]\n")
    hooks: dict[str, Any] = {hook: f"{path}:wrong"}
    if hook == "observation":
        hooks["observation_width"] = 2
    ad = adapters(grid_cfg(simulation={"warmup": 0.0, "horizon": 20.0}, hooks=hooks))
    try:
        with pytest.raises(HookError) as e:
            step = ad.reset(1)
            ad.step(np.zeros(len(step.agents), dtype=np.float32))
        assert str(e.value) == (f"hooks.{hook}: returned a list ([1.0, 2.0]), not a dict "
                                f"{{traffic light id: {'number' if hook == 'reward' else 'numbers'}}}")
    finally:
        ad.close()


def test_every_term_against_libsumo(adapters: Make) -> None:
    """Every observation and reward term, per signal and step, against libsumo's own lane and
    vehicle getters (not the adapter's bookkeeping); throughput counted by the test each SUMO
    step from the lanes' vehicle lists."""
    flows = [dict(f) for f in GRID_FLOWS]
    flows[0]["vehicles_per_hour"] = 1100
    ad = adapters(grid_cfg(demand={"flows": flows}, simulation={"warmup": 60.0, "horizon": 250.0},
                           signals={"observation": list(OBS_TERMS), "approach_distance": 60.0,
                                    "reward": dict.fromkeys(REWARD_TERMS, 1.0)}))
    lanes_in = {t: list(dict.fromkeys(libsumo.trafficlight.getControlledLanes(t))) for t in ad.agents}
    lanes_out = {t: list(dict.fromkeys(o for link in libsumo.trafficlight.getControlledLinks(t)
                                       for _i, o, _v in link)) for t in ad.agents}
    on_lanes = libsumo.lane.getLastStepVehicleIDs
    on_in: dict[str, set[str]] = {t: set() for t in ad.agents}
    through = dict.fromkeys(ad.agents, 0)

    def listen(_ad: ms.SumoAdapter) -> None:
        gone = set(libsumo.simulation.getArrivedIDList()) | set(libsumo.simulation.getStartingTeleportIDList())
        for t in ad.agents:
            now = {v for l in lanes_in[t] for v in on_lanes(l)}
            for v in on_in[t] - now - gone:
                if libsumo.vehicle.getLaneID(v):  # moved on (into the junction)
                    through[t] += 1
            on_in[t] = now

    ad.sumo_step_listener = listen
    # sumo-rl's accumulated waiting time per lane: each vehicle's accumulated waiting time split
    # over the lanes it waited on (the part on a lane = what it has accumulated minus what was
    # counted on its other lanes), updated once per decision.
    split: dict[str, dict[str, float]] = {}
    lane_wait: dict[str, float] = {}

    def update_lane_wait() -> None:
        lane_wait.clear()
        for t in ad.agents:
            for l in lanes_in[t]:
                total = 0.0
                for v in on_lanes(l):
                    acc = libsumo.vehicle.getAccumulatedWaitingTime(v)
                    parts = split.setdefault(v, {})
                    parts[l] = acc - sum(w for other, w in parts.items() if other != l)
                    total += parts[l]
                lane_wait[l] = total

    def wait_of(t: str) -> float:
        return sum(lane_wait[l] for l in lanes_in[t])

    def read_time_loss() -> dict[str, float]:
        return {v: libsumo.vehicle.getTimeLoss(v) for t in ad.agents for l in lanes_in[t] for v in on_lanes(l)}

    step = ad.reset(3)
    time_loss_seen = read_time_loss()
    update_lane_wait()
    for t in ad.agents:
        on_in[t] = {v for l in lanes_in[t] for v in on_lanes(l)}
    prev_wait = {t: wait_of(t) for t in ad.agents}
    rng = np.random.default_rng(5)
    n = 0
    pending_seen = 0
    while not step.ended:
        for t in ad.agents:
            through[t] = 0
        step = ad.step(random_allowed(rng, step.agents))
        n += 1
        scene = ad.scene()
        assert scene is not None
        terms = scene["reward_terms"]
        update_lane_wait()
        time_loss_now = read_time_loss()
        for a, t in enumerate(ad.agents):
            L = lanes_in[t]
            cap = np.array([libsumo.lane.getLength(l) / 7.5 for l in L])
            veh = np.array([libsumo.lane.getLastStepVehicleNumber(l) for l in L], float)
            halt = np.array([libsumo.lane.getLastStepHaltingNumber(l) for l in L], float)
            appr = np.array([sum(1 for v in on_lanes(l) if libsumo.vehicle.getSpeed(v) >= 0.1 and
                                 libsumo.lane.getLength(l) - libsumo.vehicle.getLanePosition(v) <= 60.0)
                             for l in L], float)
            wait = np.array([lane_wait[l] for l in L])
            obs = obs_of(step.agents[a])
            p = len(ad._signals[a].greens)
            exp_obs = np.concatenate([obs[:p + 2],  # phase, min_green, time_in_phase: test_sumo_signals
                                      np.clip(veh / cap, 0, 1), np.clip(halt / cap, 0, 1),
                                      np.clip(appr / (60.0 / 7.5), 0, 1), np.clip(wait / 100.0, 0, 10)])
            assert np.allclose(obs, exp_obs, atol=1e-5), f"{t} step {n}: observation {obs.tolist()} vs " \
                                                         f"{exp_obs.tolist()}"
            speeds = [libsumo.vehicle.getSpeed(v) / libsumo.vehicle.getAllowedSpeed(v) for l in L for v in on_lanes(l)]
            cur_wait = wait_of(t)
            exp = {
                "diff_waiting_time": (prev_wait[t] - cur_wait) / 100.0,
                "queue": -halt.sum(),
                "pressure": sum(libsumo.lane.getLastStepVehicleNumber(l) for l in lanes_out[t]) - veh.sum(),
                "average_speed": float(np.mean(speeds)) if speeds else 1.0,
                "throughput": float(through[t]),
                "delay": -min(sum(time_loss_now[v] - time_loss_seen.get(v, 0.0) for l in L for v in on_lanes(l))
                              / (ad.settings.decision_interval * cap.sum()), 1.0),
                "insertion_delay": -min(sum(len(libsumo.edge.getPendingVehicles(e))
                                            for e in dict.fromkeys(libsumo.lane.getEdgeID(l) for l in L))
                                        / cap.sum(), 1.0),
            }
            pending_seen += sum(len(libsumo.edge.getPendingVehicles(libsumo.lane.getEdgeID(l))) for l in L)
            prev_wait[t] = cur_wait
            got = dict(terms[a])
            for k, v in exp.items():
                assert abs(got[k] - v) < 1e-6, f"{t} step {n}: {k} = {got[k]}, libsumo says {v}"
            assert abs(step.agents[a].reward - sum(got.values())) < 1e-6, f"{t}: reward is not the weighted sum"
        time_loss_seen = time_loss_now
    assert n == 50
    assert pending_seen > 0, "no vehicle waited to be inserted: insertion_delay was only ever 0"
    assert all(f"reward_{k}" in step.metrics for k in REWARD_TERMS)


def _episode(ad: ms.SumoAdapter, seed: int | None, rng: np.random.Generator) -> tuple[list[Any], Any]:
    step = ad.reset(seed)
    trace = [[(a.flags, a.reward, obs_of(a).tolist(), mask_of(a).tolist()) for a in step.agents]]
    while not step.ended:
        step = ad.step(random_allowed(rng, step.agents))
        trace.append([(a.flags, a.reward, obs_of(a).tolist(), mask_of(a).tolist()) for a in step.agents])
    return trace, step.metrics


def test_determinism(adapters: Make) -> None:
    """Same seed and actions: identical observations, rewards, masks and metrics across resets,
    and reset(seed) after other episodes equals a fresh adapter's; reset(None) continues the
    adapter's RNG the same way. Demand: flows with a drawn rate and scale, plus random trips."""
    cfg = grid_cfg(simulation={"warmup": 20.0, "horizon": 100.0},
                   parameters={"rate": {"range": [300.0, 900.0]}, "scale": {"choice": [0.8, 1.0, 1.2]}},
                   demand={"flows": [dict(GRID_FLOWS[0], vehicles_per_hour="rate"), *GRID_FLOWS[1:4]],
                           "scale": "scale", "random_trips": {"period": 4.0}},
                   signals={"observation": list(OBS_TERMS), "reward": dict.fromkeys(REWARD_TERMS, 1.0)})
    ad = adapters(cfg)
    a1, m1 = _episode(ad, 42, np.random.default_rng(9))
    _episode(ad, 7, np.random.default_rng(1))
    a2, m2 = _episode(ad, 42, np.random.default_rng(9))
    n1, nm1 = _episode(ad, None, np.random.default_rng(3))
    ad.close()
    assert a1 == a2, "same seed, same actions: transitions differ"
    assert m1 == m2
    ad = adapters(cfg)
    f1, fm1 = _episode(ad, 42, np.random.default_rng(9))
    n2, nm2 = _episode(ad, None, np.random.default_rng(3))
    assert f1 == a1 and fm1 == m1, "fresh adapter's reset(42) differs"
    assert n1 == n2 and nm1 == nm2, "reset(None) after reset(42) differs between adapters"
    assert a1 != n1, "reset(None) repeated the seeded episode"


def test_warnings_go_to_the_run_directorys_log(adapters: Make, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                              capfd: pytest.CaptureFixture[str]) -> None:
    """`simulation.warnings = "log"` with a log directory (`macrpo train` sets MACRPO_LOG_DIR):
    SUMO's warnings of every episode (teleports here) land in `sumo-<pid>.log` there, in
    order, and none on the terminal; `show` leaves them on the terminal."""
    logs = tmp_path / "logs"
    logs.mkdir()
    monkeypatch.setenv("MACRPO_LOG_DIR", str(logs))
    cfg = _hard_run(tmp_path, [], {"reward": {"queue": 1.0}})
    ad = adapters(cfg)
    capfd.readouterr()
    for seed in (1, 2):
        play(ad, seed, np.random.default_rng(seed))
    ad.close()
    log = (logs / f"sumo-{os.getpid()}.log").read_text()
    teleports = [l for l in log.splitlines() if l.startswith("Warning: Teleporting vehicle")]
    times = [float(re.search(r"time=([0-9]+(?:\.[0-9]+)?)", l).group(1)) for l in teleports]  # type: ignore[union-attr]
    assert len(teleports) >= 4 and times != sorted(times), "two episodes' teleports, the second's after the first's"
    assert "Warning" not in capfd.readouterr().err
    shown = dict(cfg, simulation=dict(cfg["simulation"], warnings="show"))
    ad = adapters(shown)
    capfd.readouterr()
    play(ad, 1, np.random.default_rng(1))
    ad.close()
    assert "Warning: Teleporting vehicle" in capfd.readouterr().err
