"""Checks of the SUMO traffic-signal adapter (adapters/sumo/python/macrpo_sumo.py).

Run: .venv/bin/python tests/python/sumo_checks.py [check ...]   (no names: all checks)
     .venv/bin/python tests/python/sumo_checks.py bench           (timings, not a check)
Exits non-zero when a check fails and prints what failed. Each check runs a few seconds of
SUMO at most. libsumo allows one simulation per process, so every check closes its adapter
before the next one starts.
"""

import json
import math
import os
import sys
import tempfile
import time
import traceback
import types
import xml.etree.ElementTree as ET

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.normpath(os.path.join(HERE, "..", ".."))
sys.path.insert(0, os.path.join(ROOT, "adapters", "sumo", "python"))

import libsumo  # noqa: E402
import macrpo_sumo as ms  # noqa: E402

SCEN = os.path.join(ROOT, "scenarios", "sumo")

# ----------------------------------------------------------------------------------------------
# The three networks

GRID_ARGS = ["--grid", "--grid.number=2", "--grid.length=200", "--grid.attach-length=200",
             "--default.lanenumber=2", "--tls.set=A0,A1,B0,B1"]
# Edge ids netgenerate gives: `left0A0` enters A0 from the west fringe node left0, `B0right0`
# leaves B0 to the east fringe node right0, etc.
GRID_FLOWS = [
    {"id": "we0", "from": "left0A0", "to": "B0right0", "vehicles_per_hour": 700},
    {"id": "we1", "from": "left1A1", "to": "B1right1", "vehicles_per_hour": 700},
    {"id": "ew0", "from": "right0B0", "to": "A0left0", "vehicles_per_hour": 550},
    {"id": "ew1", "from": "right1B1", "to": "A1left1", "vehicles_per_hour": 550},
    {"id": "sn0", "from": "bottom0A0", "to": "A1top0", "vehicles_per_hour": 180},
    {"id": "sn1", "from": "bottom1B0", "to": "B1top1", "vehicles_per_hour": 180},
    {"id": "ns0", "from": "top0A1", "to": "A0bottom0", "vehicles_per_hour": 150},
    {"id": "ns1", "from": "top1B1", "to": "B0bottom1", "vehicles_per_hour": 150},
    {"id": "turn_we_n", "from": "left0A0", "to": "A1top0", "vehicles_per_hour": 100},
]


def grid_cfg(**sections):
    cfg = {
        "name": "grid2x2",
        "network": {"netgenerate": list(GRID_ARGS)},
        "demand": {"flows": [dict(f) for f in GRID_FLOWS]},
        "simulation": {"step_length": 1.0, "warmup": 60.0, "horizon": 300.0, "time_to_teleport": -1.0},
        "signals": {"decision_interval": 5.0, "min_green": 5.0, "max_green": 50.0},
    }
    return _override(cfg, sections)


def intersection_cfg(**sections):
    d = os.path.join(SCEN, "intersection")
    cfg = {
        "name": "intersection",
        "network": {"nodes": os.path.join(d, "intersection.nod.xml"), "edges": os.path.join(d, "intersection.edg.xml"),
                    "connections": os.path.join(d, "intersection.con.xml")},
        # Incoming edges N2C E2C S2C W2C, outgoing C2N C2E C2S C2W.
        "demand": {"flows": [
            {"id": "ns", "from": "N2C", "to": "C2S", "vehicles_per_hour": 450},
            {"id": "sn", "from": "S2C", "to": "C2N", "vehicles_per_hour": 400},
            {"id": "we", "from": "W2C", "to": "C2E", "vehicles_per_hour": 500},
            {"id": "ew", "from": "E2C", "to": "C2W", "vehicles_per_hour": 350},
            {"id": "nl", "from": "N2C", "to": "C2E", "vehicles_per_hour": 120},
            {"id": "wl", "from": "W2C", "to": "C2N", "vehicles_per_hour": 120},
        ]},
        "simulation": {"warmup": 35.0, "horizon": 300.0},
        "signals": {"decision_interval": 5.0},
    }
    return _override(cfg, sections)


def corridor_cfg(**sections):
    cfg = {
        "name": "corridor",
        "network": {"sumocfg": os.path.join(SCEN, "corridor", "corridor.sumocfg")},
        # corridor.rou.xml brings the demand (vType `car`); this flow adds to it.
        "demand": {"flows": [{"id": "extra_we", "from": "W_J1", "to": "J3_E", "vehicles_per_hour": 200,
                              "vehicle_type": "car"}]},
        "simulation": {"warmup": 60.0, "horizon": 300.0},
        "signals": {"decision_interval": 5.0},
    }
    return _override(cfg, sections)


def _override(cfg, sections):
    for k, v in sections.items():
        if isinstance(v, dict) and isinstance(cfg.get(k), dict):
            cfg[k] = {**cfg[k], **v}
        else:
            cfg[k] = v
    return cfg


# ----------------------------------------------------------------------------------------------
# Helpers


class CheckFailed(AssertionError):
    pass


def require(cond, message):
    if not cond:
        raise CheckFailed(message)


def random_allowed(rng, agents):
    return np.array([rng.choice(np.flatnonzero(mask)) for _flags, _r, _obs, mask in agents], dtype=np.float32)


def program_greens(tls):
    """The green phases of a signal's program, read from SUMO (not from the adapter):
    distinct states with G/g and no y, in program order; per green the following yellow's and
    all-red's durations (s)."""
    program = libsumo.trafficlight.getProgram(tls)
    logic = [l for l in libsumo.trafficlight.getAllProgramLogics(tls) if l.programID == program][0]
    states = [p.state for p in logic.phases]
    durs = [p.duration for p in logic.phases]
    greens, yellow, allred = [], [], []
    for i, s in enumerate(states):
        if ("G" in s or "g" in s) and "y" not in s and s not in greens:
            greens.append(s)
            n = (i + 1) % len(states)
            y = durs[n] if "y" in states[n] else None
            a = 0.0
            if y is not None:
                m = (n + 1) % len(states)
                if not any(c in "Ggy" for c in states[m]):
                    a = durs[m]
            yellow.append(y)
            allred.append(a)
    return greens, yellow, allred, states, durs


def expected_yellow(a, b):
    return "".join("y" if c in "Gg" and b[i] not in "Gg" else c for i, c in enumerate(a))


def expected_allred(a, b):
    return "".join("r" if c in "Gg" and b[i] not in "Gg" else c for i, c in enumerate(a))


class Recorder:
    """Records what SUMO shows (getRedYellowGreenState) after every SUMO step of agent time."""

    def __init__(self, adapter):
        self.ids = list(adapter.agents)
        self.states = {t: [] for t in self.ids}
        self.times = []
        adapter.sumo_step_listener = self

    def __call__(self, adapter):
        self.times.append(libsumo.simulation.getTime())
        for t in self.ids:
            self.states[t].append(libsumo.trafficlight.getRedYellowGreenState(t))

    def clear(self):
        self.times.clear()
        for t in self.ids:
            self.states[t].clear()


def runs(seq):
    """[(state, first index, length)] of consecutive equal states."""
    out = []
    for i, s in enumerate(seq):
        if out and out[-1][0] == s:
            out[-1][2] += 1
        else:
            out.append([s, i, 1])
    return [tuple(r) for r in out]


# ----------------------------------------------------------------------------------------------
# constraints


def _check_sequence(tls, seq, greens, ysteps, asteps, min_steps, max_steps, where):
    """Checks one signal's shown states (one per SUMO step) against the switching rules."""
    rs = runs(seq)
    # Leading program transition (reset in the middle of a yellow / all-red): no green in it.
    k = 0
    while k < len(rs) and rs[k][0] not in greens:
        require(not any(c in "Gg" for c in rs[k][0]) or "y" in rs[k][0],
                f"{where} {tls}: state {rs[k][0]} before the first green is neither a green nor a transition")
        k += 1
    first_green = k
    switches = 0
    while k < len(rs):
        state, start, length = rs[k]
        require(state in greens, f"{where} {tls}: step {start}: state {state} shown where a green was due "
                                 f"(greens {greens})")
        g = greens.index(state)
        ended = k + 1 < len(rs)
        if k > first_green and ended:
            require(length >= min_steps, f"{where} {tls}: green {state} lasted {length} steps < min_green "
                                         f"{min_steps}")
        if k > first_green:
            require(length <= max_steps, f"{where} {tls}: green {state} lasted {length} steps, max_green is "
                                         f"{max_steps}")
        if not ended:
            break
        # What follows a green: its yellow, the all-red if the program has one, the next green.
        j = k + 1
        # Find the target green to know the expected transition states.
        t = j
        while t < len(rs) and rs[t][0] not in greens:
            t += 1
        if t >= len(rs):
            # The episode ended inside the transition: check the prefix only.
            target = None
        else:
            target = rs[t][0]
        if target is not None:
            exp = [(expected_yellow(state, target), ysteps[g])]
            if asteps[g]:
                exp.append((expected_allred(state, target), asteps[g]))
            if expected_yellow(state, target) == state:
                exp = []  # no link loses its green: the target starts at once
            got = [(rs[i][0], rs[i][2]) for i in range(j, t)]
            # A yellow equal to the all-red (no link keeps green) merges nothing: states differ.
            require(got == exp, f"{where} {tls}: switch {state} -> {target} at step {rs[j][1]} showed "
                                f"{got}, expected {exp}")
            switches += 1
        else:
            got = [(rs[i][0], rs[i][2]) for i in range(j, len(rs))]
            require(got and got[0][0] == "".join("y" if c in "Gg" else c for c in got[0][0]) or
                    "y" in got[0][0], f"{where} {tls}: a green ended without yellow: {got}")
        k = t
    # Link level: a green link only turns yellow, a yellow link never turns green.
    for i in range(1, len(seq)):
        a, b = seq[i - 1], seq[i]
        for li, (ca, cb) in enumerate(zip(a, b)):
            if ca in "Gg" and cb not in "Gg":
                require(cb == "y", f"{where} {tls}: link {li} went {ca} -> {cb} at step {i} without yellow")
            if ca == "y":
                require(cb not in "Gg", f"{where} {tls}: link {li} went yellow -> green at step {i}")
    return switches


def check_constraints():
    """Random allowed actions for several episodes on the 2x2 grid with an all-red in the program
    and on the four-phase intersection (a yellow that keeps some links green): what SUMO shows
    obeys min green, max green, yellow and all-red insertion; the adapter's masks and phase
    observation agree with what SUMO shows."""
    cases = [
        ("grid+allred", grid_cfg(network={"netgenerate": GRID_ARGS + ["--tls.allred.time=2"]},
                                 simulation={"warmup": 42.0, "horizon": 396.0},
                                 signals={"decision_interval": 6.0, "min_green": 10.0, "max_green": 30.0,
                                          "observation": ["phase", "min_green", "time_in_phase"]})),
        ("intersection", intersection_cfg(simulation={"warmup": 35.0, "horizon": 400.0},
                                          signals={"decision_interval": 5.0, "min_green": 5.0, "max_green": 20.0,
                                                   "observation": ["phase", "min_green", "time_in_phase"]})),
    ]
    total_switches = 0
    for name, cfg in cases:
        ad = ms.SumoAdapter(cfg)
        try:
            dt = cfg["simulation"].get("step_length", 1.0)
            D = cfg["signals"]["decision_interval"]
            n_sub = round(D / dt)
            info = {t: program_greens(t) for t in ad.agents}
            rec = Recorder(ad)
            rng = np.random.default_rng(7)
            for episode in range(3):
                rec.clear()
                agents, _ = ad.reset(100 + episode)
                decisions = [agents]
                while True:
                    agents, metrics, _ = ad.step(random_allowed(rng, agents))
                    decisions.append(agents)
                    if metrics:
                        break
                for a, t in enumerate(ad.agents):
                    greens, yellow, allred, _, _ = info[t]
                    ysteps = [math.ceil((y if y else 3.0) / dt - 1e-9) for y in yellow]
                    asteps = [math.ceil(x / dt - 1e-9) for x in allred]
                    seq = rec.states[t]
                    require(len(seq) == n_sub * (len(decisions) - 1), f"{name}: {len(seq)} SUMO steps recorded")
                    total_switches += _check_sequence(
                        t, seq, greens, ysteps, asteps, math.ceil(cfg["signals"]["min_green"] / dt - 1e-9),
                        math.floor(cfg["signals"]["max_green"] / dt + 1e-9), f"{name} ep{episode}")
                    # Masks and phase observation against SUMO, at every decision after the first.
                    P = len(greens)
                    for k in range(1, len(decisions)):
                        flags, _r, obs, mask = decisions[k][a]
                        shown = seq[k * n_sub - 1]
                        require(shown in greens, f"{name} {t}: decision {k}: SUMO shows {shown}, not a green")
                        g = greens.index(shown)
                        require(int(np.argmax(obs[:P])) == g and obs[:P].sum() == 1,
                                f"{name} {t}: decision {k}: phase one-hot {obs[:P]} but SUMO shows green {g}")
                        # Time in this green, counted from SUMO's states (unknown if it started
                        # before the recording).
                        run = 0
                        i = k * n_sub - 1
                        while i >= 0 and seq[i] == shown:
                            run += 1
                            i -= 1
                        if i < 0:
                            continue
                        tig = run * dt
                        mg, xg = cfg["signals"]["min_green"], cfg["signals"]["max_green"]
                        if tig < mg:
                            want = np.zeros(P, bool)
                            want[g] = True
                        elif tig + D > xg + 1e-9:
                            want = np.ones(P, bool)
                            want[g] = False
                        else:
                            want = np.ones(P, bool)
                        require(np.array_equal(mask, want), f"{name} {t}: decision {k}: {tig:g} s in green, mask "
                                                            f"{mask.astype(int).tolist()}, expected "
                                                            f"{want.astype(int).tolist()}")
                        require(abs(obs[P] - (1.0 if tig >= mg else 0.0)) < 1e-6, f"{name} {t}: min_green flag")
                        require(abs(obs[P + 1] - min(tig / xg, 1.0)) < 1e-5, f"{name} {t}: time_in_phase "
                                                                            f"{obs[P + 1]} vs {tig / xg}")
        finally:
            ad.close()
    require(total_switches > 50, f"only {total_switches} switches checked")
    return f"{total_switches} switches checked"


# ----------------------------------------------------------------------------------------------
# masks


MIXED_NODES = """<nodes>
  <node id="C" x="0" y="0" type="traffic_light"/>
  <node id="N" x="0" y="200" type="priority"/> <node id="S" x="0" y="-200" type="priority"/>
  <node id="W" x="-200" y="0" type="priority"/>
  <node id="T" x="250" y="0" type="traffic_light"/>
  <node id="TN" x="250" y="200" type="priority"/> <node id="TE" x="450" y="0" type="priority"/>
</nodes>
"""
MIXED_EDGES = """<edges>
  <edge id="N2C" from="N" to="C" numLanes="2"/><edge id="C2N" from="C" to="N" numLanes="2"/>
  <edge id="S2C" from="S" to="C" numLanes="2"/><edge id="C2S" from="C" to="S" numLanes="2"/>
  <edge id="W2C" from="W" to="C" numLanes="2"/><edge id="C2W" from="C" to="W" numLanes="2"/>
  <edge id="T2C" from="T" to="C" numLanes="2"/><edge id="C2T" from="C" to="T" numLanes="2"/>
  <edge id="TN2T" from="TN" to="T" numLanes="1"/><edge id="T2TN" from="T" to="TN" numLanes="1"/>
  <edge id="TE2T" from="TE" to="T" numLanes="1"/><edge id="T2TE" from="T" to="TE" numLanes="1"/>
</edges>
"""


def check_masks():
    """Green phases equal the program's; masks allow only the current phase below min_green,
    exclude it at max_green; a forbidden action raises naming the signal; layout and shared
    grouping on a network with two different signals."""
    # Intersection: 4 greens; hold each green until max_green forces a change.
    cfg = intersection_cfg(signals={"decision_interval": 5.0, "min_green": 10.0, "max_green": 25.0,
                                    "observation": ["phase", "min_green", "time_in_phase"]})
    ad = ms.SumoAdapter(cfg)
    try:
        greens, _, _, _, _ = program_greens("C")
        require(greens == ad._signals[0].greens, f"greens {ad._signals[0].greens} != program's {greens}")
        require(ad.spec()["action_spaces"] == [{"kind": "discrete", "n": len(greens)}], "action space")
        require(len(greens) == 4, f"intersection has {len(greens)} greens, expected 4")
        agents, _ = ad.reset(1)
        # After warm-up 35 s the program is in its first yellow: only the next green allowed.
        _f, _r, obs, mask = agents[0]
        require(mask.sum() == 1, f"mask during the program's transition: {mask}")
        cur = int(np.argmax(mask))
        seen = []
        switched_at = None
        for k in range(40):
            if mask.sum() == len(greens) - 1 and not mask[cur]:
                seen.append(("max", k))
                nxt = (cur + 1) % len(greens)
                action = nxt
            else:
                action = cur
            try_bad = [i for i in range(len(greens)) if not mask[i]]
            if try_bad and k % 3 == 0:
                try:
                    ad.step(np.array([try_bad[0]], dtype=np.float32))
                    raise CheckFailed(f"action {try_bad[0]} forbidden by mask {mask} was accepted")
                except ms.AgentError as e:
                    require(e.agent == "C", f"forbidden action error names {e.agent!r}")
            agents, metrics, _ = ad.step(np.array([action], dtype=np.float32))
            _f, _r, obs, mask = agents[0]
            tig = obs[len(greens) + 1] * 25.0
            if action != cur:
                cur = action
                switched_at = k
                # 5 s interval - 3 s yellow = 2 s of the new green.
                require(abs(tig - 2.0) < 1e-4, f"time in green after a switch {tig}")
            if tig < 10.0:
                require(mask.sum() == 1 and mask[cur], f"below min_green ({tig:g} s) mask {mask}")
            elif tig + 5.0 > 25.0:
                require(not mask[cur] and mask.sum() == len(greens) - 1, f"at max_green mask {mask}")
            else:
                require(mask.all(), f"between min and max green mask {mask}")
            require(libsumo.trafficlight.getRedYellowGreenState("C") == greens[cur], "SUMO shows another green")
            if metrics:
                break
        require(len(seen) >= 3 and switched_at is not None, f"max_green forced only {len(seen)} changes")
    finally:
        ad.close()
    # Mixed network: C (2 greens, 8 lanes) and T (3 greens, 4 lanes).
    with tempfile.TemporaryDirectory() as d:
        nod, edg = os.path.join(d, "m.nod.xml"), os.path.join(d, "m.edg.xml")
        open(nod, "w").write(MIXED_NODES)
        open(edg, "w").write(MIXED_EDGES)
        base = {"network": {"nodes": nod, "edges": edg},
                "demand": {"flows": [{"id": "a", "from": "W2C", "to": "C2T", "vehicles_per_hour": 300},
                                     {"id": "b", "from": "TN2T", "to": "T2C", "vehicles_per_hour": 300}]},
                "simulation": {"warmup": 0.0, "horizon": 100.0},
                "signals": {"observation": ["phase", "density"]}}
        ad = ms.SumoAdapter(dict(base, name="mixed"))
        try:
            sp = ad.spec()
            require(sp["agents"] == ["C", "T"], f"agents {sp['agents']}")
            require(sp["groups"] == ["signals-2p8l", "signals-3p4l"], f"layout groups {sp['groups']}")
            require([a["n"] for a in sp["action_spaces"]] == [2, 3], "layout action spaces")
            require([o["shape"] for o in sp["observation_spaces"]] == [[10], [7]], "layout obs shapes")
            for t in ("C", "T"):
                require(program_greens(t)[0] == ad._signals[ad.agents.index(t)].greens, f"{t} greens")
        finally:
            ad.close()
        shared = dict(base, name="mixed")
        shared["signals"] = dict(base["signals"], grouping="shared", min_green=0.0)
        ad = ms.SumoAdapter(shared)
        try:
            sp = ad.spec()
            require(sp["groups"] == ["signals", "signals"], f"shared groups {sp['groups']}")
            require([a["n"] for a in sp["action_spaces"]] == [3, 3], "shared action spaces")
            # Each block padded to the widest: phase one-hot to 3 greens, density to 8 lanes.
            require([o["shape"] for o in sp["observation_spaces"]] == [[11], [11]], "shared obs padded per block")
            require(sp["observation_spaces"][1]["high"][7:] == [1.0] * 4, "padding bounds")
            agents, _ = ad.reset(0)
            for _ in range(5):
                require(not agents[0][3][2], f"C's third action (no such phase) allowed: {agents[0][3]}")
                require(agents[0][2].shape == (11,) and agents[1][2].shape == (11,), "obs widths")
                require(agents[0][2][2] == 0 and agents[0][2][:2].sum() == 1, "C's phase one-hot padded to 3")
                require(np.all(agents[1][2][7:] == 0), "T's density padded from 4 to 8 lanes with zeros")
                agents, _, _ = ad.step(np.array([0, 2], dtype=np.float32))
            try:
                ad.step(np.array([2, 0], dtype=np.float32))
                raise CheckFailed("phase 2 of C (beyond its count) accepted")
            except ms.AgentError as e:
                require(e.agent == "C", "error names C")
        finally:
            ad.close()
    return "intersection 4 greens, mixed layout/shared"


# ----------------------------------------------------------------------------------------------
# metrics


def _parse_tripinfo(path):
    out = []
    for e in ET.parse(path).getroot():
        if e.tag != "tripinfo":
            continue
        out.append({k: (float(e.get(k)) if k != "id" else e.get(k))
                    for k in ("id", "depart", "departDelay", "arrival", "duration", "timeLoss", "waitingTime")})
    return out


def check_metrics():
    """The adapter's episode metrics against SUMO's own tripinfo (write-unfinished,
    write-undeparted) and summary outputs of the same run."""
    with tempfile.TemporaryDirectory() as d:
        ti, su = os.path.join(d, "trips.xml"), os.path.join(d, "summary.xml")
        flows = [dict(f) for f in GRID_FLOWS]
        flows[0]["vehicles_per_hour"] = 2400  # more than a lane takes: vehicles wait for insertion
        # Drivers who plan to brake at 1.5 m/s^2 at most: a short yellow makes them brake harder
        # (emergency braking, as the adapter counts it: below -decel of the vType).
        vtypes = os.path.join(d, "types.rou.xml")
        open(vtypes, "w").write('<routes><vType id="soft" decel="1.5" emergencyDecel="9"/></routes>')
        for f in flows[:4]:
            f["vehicle_type"] = "soft"
        cfg = grid_cfg(demand={"flows": flows, "route_files": [vtypes]},
                       simulation={"warmup": 60.0, "horizon": 300.0, "time_to_teleport": 25.0,
                                   "sumo_args": ["--tripinfo-output", ti, "--tripinfo-output.write-unfinished", "true",
                                                 "--tripinfo-output.write-undeparted", "true", "--summary-output", su]},
                       # A 1 s yellow makes vehicles near the stop line brake hard (emergency braking).
                       signals={"reward": {"queue": 1.0, "throughput": 1.0, "emergency_stops": 1.0},
                                "yellow_time": 1.0})
        ad = ms.SumoAdapter(cfg)
        ref = {"speed": {}, "braking": set(), "onsets": 0, "acc_braking": set(), "acc_onsets": 0, "instant_stops": 0}

        def listen(_ad):
            # Emergency braking counted here from libsumo's speeds: a speed drop over the step
            # beyond the vType's decel (teleports excluded). SUMO's getAcceleration misses one
            # case: a vehicle SUMO stops at once before a red light ("emergency stop", a warning)
            # gets speed 0 with acceleration 0; both counts are kept, and those stops counted.
            jumped = set(libsumo.simulation.getStartingTeleportIDList()) | set(
                libsumo.simulation.getEndingTeleportIDList())
            braking, acc_braking, speeds = set(), set(), {}
            for v in libsumo.vehicle.getIDList():
                sp, lane = libsumo.vehicle.getSpeed(v), libsumo.vehicle.getLaneID(v)
                speeds[v] = sp
                p = ref["speed"].get(v)
                decel = libsumo.vehicle.getDecel(v)
                if lane and p is not None and v not in jumped:
                    if p - sp > (decel + ms.EMERGENCY_MARGIN) * 1.0:
                        braking.add(v)
                    if sp < 0.1 and p > 0.1 + libsumo.vehicle.getEmergencyDecel(v) * 1.0:
                        ref["instant_stops"] += 1
                if lane and libsumo.vehicle.getAcceleration(v) < -decel - ms.EMERGENCY_MARGIN:
                    acc_braking.add(v)
            ref["onsets"] += len(braking - ref["braking"])
            ref["acc_onsets"] += len(acc_braking - ref["acc_braking"])
            ref["braking"], ref["acc_braking"], ref["speed"] = braking, acc_braking, speeds
        ad.sumo_step_listener = listen
        try:
            rng = np.random.default_rng(3)
            agents, _ = ad.reset(11)
            while True:
                agents, m, _ = ad.step(random_allowed(rng, agents))
                if m:
                    break
            t0, t_end = ad._t0, ad._t_end
        finally:
            ad.close()  # SUMO writes the outputs now, at t_end
        trips = _parse_tripinfo(ti)
        window = []
        for r in trips:
            intended = (r["depart"] if r["depart"] >= 0 else t_end) - r["departDelay"]
            if t0 - 1e-6 <= intended < t_end - 1e-6:
                window.append(r)
        arrived = [r for r in window if r["arrival"] >= 0]
        undeparted = [r for r in window if r["depart"] < 0]
        departed = [r for r in window if r["depart"] >= 0]
        exp = {
            "arrived": len(arrived), "departed": len(departed), "not_inserted": len(undeparted),
            "mean_travel_time_s": np.mean([r["duration"] for r in arrived]),
            "mean_delay_s": np.mean([r["timeLoss"] + r["departDelay"] for r in window]),
            "mean_waiting_s": np.mean([r["waitingTime"] for r in departed]),
            "throughput_per_h": len(arrived) * 3600.0 / 300.0,
        }
        rows = [e for e in ET.parse(su).getroot() if e.tag == "step"]
        by_t = {float(e.get("time")): e for e in rows}
        agent_rows = [e for e in rows if t0 - 1e-6 <= float(e.get("time")) <= t_end - 1.0 + 1e-6]
        exp["mean_queue"] = np.mean([float(e.get("halting")) for e in agent_rows])
        exp["teleports"] = float(by_t[t_end - 1.0].get("teleports")) - float(by_t[t0 - 1.0].get("teleports"))
        exp["emergency_braking"] = ref["onsets"]
        exp["collisions"] = float(by_t[t_end - 1.0].get("collisions")) - float(by_t[t0 - 1.0].get("collisions"))
        # Tolerances: counts exact; tripinfo writes times with 2 decimals, so means of times
        # agree to 0.005 s (rounding of each value), checked at 0.01 s. Waiting: the adapter
        # reports SUMO's accumulated waiting time, which leaves out the step of an instant
        # "emergency stop" at a red light that tripinfo's waitingTime counts: one step (1 s)
        # per such stop is allowed on top.
        instant = ref["instant_stops"]
        tol = {"mean_travel_time_s": 0.01, "mean_delay_s": 0.01, "mean_queue": 1e-9,
               "mean_waiting_s": 0.01 + 1.0 * instant / max(len(departed), 1)}
        require(abs(ref["acc_onsets"] - ref["onsets"]) <= instant + m["teleports"] + m["collisions"],
                f"emergency braking from speeds {ref['onsets']} vs getAcceleration {ref['acc_onsets']}: "
                f"more apart than the {instant} instant stops and teleports explain")
        bad = []
        for k, v in exp.items():
            if abs(m[k] - v) > tol.get(k, 1e-9):
                bad.append(f"{k}: adapter {m[k]:.4f}, SUMO {v:.4f}")
        require(not bad, "; ".join(bad))
        require(exp["not_inserted"] > 0 and exp["arrived"] > 50 and exp["teleports"] > 0 and
                exp["emergency_braking"] > 0, f"run too easy: {exp}")
        require(m["reward_queue"] < 0 and m["reward_throughput"] > 0, "reward sums")
    return (f"arrived {m['arrived']:.0f}, not inserted {m['not_inserted']:.0f}, delay {m['mean_delay_s']:.2f} s, "
            f"teleports {m['teleports']:.0f}, emergency braking {m['emergency_braking']:.0f} "
            f"(getAcceleration: {ref['acc_onsets']}, instant stops {instant})")


# ----------------------------------------------------------------------------------------------
# flows


def check_flows():
    """flows_to_routes: valid route XML, sorted by begin, rates and parameters resolved; the file
    loads in SUMO and each flow's vehicles drive."""
    flows = [
        {"id": "late", "from": "left0A0", "to": "B0right0", "vehicles_per_hour": 360, "begin": 50.0, "end": 0.0},
        {"id": "param", "from": "bottom0A0", "to": "A1top0", "vehicles_per_hour": "rate", "begin": 0.0, "end": 100.0},
        {"id": "routed", "route": ["right0B0", "B0A0", "A0left0"], "vehicles_per_hour": 720, "begin": 10.0},
        {"id": "via", "from": "left1A1", "to": "B0bottom1", "via": ["A1B1"], "vehicles_per_hour": 400, "begin": 5.0},
        {"id": "zero", "from": "left0A0", "to": "B0right0", "vehicles_per_hour": 0},
    ]
    text = ms.flows_to_routes(flows, {"rate": 900.0}, 360.0)
    root = ET.fromstring(text)
    require(root.tag == "routes", "root is <routes>")
    fl = [e for e in root if e.tag == "flow"]
    require([e.get("id") for e in fl] == ["param", "via", "routed", "late"], f"order {[e.get('id') for e in fl]}")
    begins = [float(e.get("begin")) for e in fl]
    require(begins == sorted(begins), "sorted by begin")
    got = {e.get("id"): e for e in fl}
    require(float(got["param"].get("vehsPerHour")) == 900.0, "parameter resolved")
    require(float(got["late"].get("end")) == 360.0, "end 0 -> horizon end")
    require(got["routed"].find("route").get("edges") == "right0B0 B0A0 A0left0", "route edges")
    require(got["via"].get("via") == "A1B1", "via")
    require(got["late"].get("departLane") == "best" and got["late"].get("departSpeed") == "max", "defaults")
    try:
        ms.flows_to_routes([{"from": "a", "to": "b", "vehicles_per_hour": "nope"}], {}, 10.0)
        raise CheckFailed("unknown parameter accepted")
    except ms.SumoConfigError as e:
        require(e.field == "demand.flows[0].vehicles_per_hour", f"{e.field}: {e}")
    # Loads and drives in SUMO, with the parameter drawn per episode.
    cfg = grid_cfg(demand={"flows": flows}, parameters={"rate": {"range": [600.0, 1200.0], "choice": []}},
                   simulation={"warmup": 0.0, "horizon": 120.0})
    ad = ms.SumoAdapter(cfg)
    try:
        seen = set()
        agents, _ = ad.reset(5)
        rate = ad._episode_params["rate"]
        require(600.0 <= rate <= 1200.0, f"drawn rate {rate}")
        text = open(os.path.join(ad._tmp, "flows.rou.xml")).read()
        require(f'vehsPerHour="{rate!r}"' in text, "episode's flows file uses the drawn rate")

        def listen(_ad):
            for v in libsumo.simulation.getDepartedIDList():
                seen.add(v.split(".")[0])
        ad.sumo_step_listener = listen
        while True:
            agents, m, _ = ad.step(random_allowed(np.random.default_rng(0), agents))
            if m:
                break
        require(seen == {"late", "param", "routed", "via"}, f"flows that drove: {sorted(seen)}")
        ad.reset(6)
        require(ad._episode_params["rate"] != rate, "parameter redrawn per episode")
    finally:
        ad.close()
    return "4 flows sorted, resolved, loaded"


# ----------------------------------------------------------------------------------------------
# hooks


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
         tig={{t: s["time_in_green_s"] for t, s in state["signals"].items()}}, out=out)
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


def check_hooks():
    """The three hooks are called with the right arguments, their results used."""
    with tempfile.TemporaryDirectory() as d:
        log = os.path.join(d, "calls.jsonl")
        path = os.path.join(d, "hooks.py")
        open(path, "w").write(HOOK_SOURCE.format(log=log))
        cfg = grid_cfg(simulation={"warmup": 30.0, "horizon": 50.0},
                       parameters={"demand": {"range": [0.9, 1.1], "choice": []}},
                       demand={"scale": "demand"},
                       signals={"reward": {}, "observation": ["phase"]},
                       hooks={"reward": f"{path}:reward", "observation": f"{path}:observation",
                              "observation_width": 2, "reset": f"{path}:reset"})
        ad = ms.SumoAdapter(cfg)
        try:
            sp = ad.spec()
            require(sp["observation_spaces"][0]["low"][-2:] == ["-inf", "-inf"], "hook obs bounds -inf")
            require(sp["observation_spaces"][0]["high"][-2:] == ["inf", "inf"], "hook obs bounds inf")
            seed = (1 << 40) + 12345
            agents, _ = ad.reset(seed)
            obs0 = agents[0][2]
            steps = []
            while True:
                agents, m, _ = ad.step(random_allowed(np.random.default_rng(1), agents))
                steps.append(agents)
                if m:
                    break
        finally:
            ad.close()
        calls = [json.loads(l) for l in open(log)]
    resets = [c for c in calls if c["kind"] == "reset"]
    rewards = [c for c in calls if c["kind"] == "reward"]
    obs = [c for c in calls if c["kind"] == "observation"]
    require(len(resets) == 1, f"{len(resets)} reset-hook calls for 1 reset")
    r = resets[0]
    require(r["module"] == "libsumo", f"reset hook got module {r['module']}")
    require(r["seed"] == ms._sumo_seed(seed), f"reset hook seed {r['seed']}")
    require(set(r["parameters"]) == {"demand"} and 0.9 <= r["parameters"]["demand"] <= 1.1, "reset parameters")
    require(r["time_s"] == 30.0 and r["now"] == 30.0, f"reset hook time {r['time_s']} (after warm-up 30 s)")
    require(len(rewards) == 10 and len(obs) == 11, f"{len(rewards)} reward, {len(obs)} observation calls")
    require(all(not c["bad"] for c in rewards + obs), "state lanes disagree with libsumo")
    require([c["time_s"] for c in rewards] == [5.0 * (k + 1) for k in range(10)], "reward state times")
    for k, c in enumerate(rewards):
        for a, t in enumerate(sorted(c["out"])):
            got = steps[k][a][1]
            require(abs(got - c["out"][t]) < 1e-9, f"reward {got} != hook {c['out'][t]} (weights empty)")
            require(int(np.argmax(steps[k][a][2][:2])) == c["greens"][t], "state green_phase = obs phase")
    require(np.allclose(obs0[-2:], obs[0]["out"]["A0"]), f"hook obs appended {obs0[-2:]} vs {obs[0]['out']['A0']}")
    require(np.allclose(steps[-1][0][2][-2:], obs[-1]["out"]["A0"]), "hook obs appended at steps")
    return "reset 1, reward 10, observation 11 calls"


# ----------------------------------------------------------------------------------------------
# errors


def check_errors():
    """Bad configs raise with a message naming the field (and the signal where there is one)."""
    d = tempfile.mkdtemp()
    broken = os.path.join(d, "broken.net.xml")
    open(broken, "w").write("<net><edge id='x' from='a'></net>")
    nolane = os.path.join(d, "nolane.net.xml")  # well-formed, but SUMO crashes on it
    open(nolane, "w").write('<net version="1.20"><edge id="x" from="a" to="b"/></net>')
    bad_route = os.path.join(d, "bad.rou.xml")
    open(bad_route, "w").write('<routes><route id="r1" edges="left0A0 A0B0 E9"/>'
                               '<vehicle id="v" route="r1" depart="0"/></routes>')
    unsorted = os.path.join(d, "unsorted.rou.xml")
    open(unsorted, "w").write('<routes><route id="r1" edges="left0A0 A0B0"/>'
                              '<vehicle id="a" route="r1" depart="10"/><vehicle id="b" route="r1" depart="5"/></routes>')
    hooks = os.path.join(d, "h.py")
    open(hooks, "w").write("def reward(state):\n    return {}\n")
    missing = os.path.join(d, "missing.net.xml")
    I = intersection_cfg
    cases = [
        ("missing net file", {"network": {"net_file": missing}}, "network.net_file", None),
        ("broken net XML", {"network": {"net_file": broken}}, "network.net_file", None),
        ("net SUMO cannot read", {"network": {"net_file": nolane}}, "network.net_file", None),
        ("missing sumocfg", {"network": {"sumocfg": os.path.join(d, "x.sumocfg")}}, "network.sumocfg", None),
        ("two network sources", {"network": {"net_file": broken, "netgenerate": ["--grid"]}}, "network", None),
        ("bad netgenerate args", {"network": {"netgenerate": ["--grid", "--no-such-option"]}}, "network.netgenerate",
         None),
        ("route over a missing edge", {"demand": {"route_files": [bad_route], "flows": []}}, "demand.route_files[0]",
         None),
        ("unsorted route file", {"demand": {"route_files": [unsorted], "flows": []}}, "demand.route_files[0]", None),
        ("missing route file", {"demand": {"route_files": [os.path.join(d, "none.rou.xml")]}}, "demand.route_files[0]",
         None),
        ("unknown signal", {"signals": {"ids": ["A0", "Q9"]}}, "signals.ids", "Q9"),
        ("flow from missing edge", {"demand": {"flows": [{"from": "E9", "to": "B0right0", "vehicles_per_hour": 10}]}},
         "demand.flows[0].from", None),
        ("flow to missing edge", {"demand": {"flows": [GRID_FLOWS[0], {"from": "left0A0", "to": "nowhere",
                                                                       "vehicles_per_hour": 10}]}},
         "demand.flows[1].to", None),
        ("flow not connected", {"network": {"netgenerate": GRID_ARGS + ["--no-turnarounds"]},
                                "demand": {"flows": [{"from": "A0left0", "to": "B0right0", "vehicles_per_hour": 10}]}},
         "demand.flows[0].to", None),
        ("route not connected", {"demand": {"flows": [{"route": ["left0A0", "B1right1"], "vehicles_per_hour": 10}]}},
         "demand.flows[0].route", None),
        ("unknown vType", {"demand": {"flows": [dict(GRID_FLOWS[0], vehicle_type="bus")]}},
         "demand.flows[0].vehicle_type", None),
        ("unknown parameter", {"demand": {"flows": [dict(GRID_FLOWS[0], vehicles_per_hour="rate")]}},
         "demand.flows[0].vehicles_per_hour", None),
        ("hook file missing", {"hooks": {"reward": os.path.join(d, "nope.py") + ":reward"}}, "hooks.reward", None),
        ("hook function missing", {"hooks": {"observation": hooks + ":observation", "observation_width": 2}},
         "hooks.observation", None),
        ("observation hook without width", {"hooks": {"observation": hooks + ":reward"}}, "hooks.observation_width",
         None),
        ("decision_interval <= yellow", {"signals": {"decision_interval": 3.0}}, "signals.decision_interval", "A0"),
        ("decision_interval <= yellow + all-red",
         {"network": {"netgenerate": GRID_ARGS + ["--tls.allred.time=2"]}, "signals": {"decision_interval": 5.0}},
         "signals.decision_interval", "A0"),
        ("decision_interval not a multiple", {"simulation": {"step_length": 0.4}, "signals": {"decision_interval": 5.0}},
         "signals.decision_interval", None),
        ("unknown reward term", {"signals": {"reward": {"co2": 1.0}}}, "signals.reward", None),
        ("unknown observation term", {"signals": {"observation": ["phase", "colour"]}}, "signals.observation", None),
        ("max_green below min_green", {"signals": {"min_green": 20.0, "max_green": 10.0}}, "signals.max_green", None),
        ("bad sumo_args", {"simulation": {"sumo_args": ["--no-such-sumo-option", "1"]}}, "simulation.sumo_args", None),
        ("unknown field", {"signals": {"colour": 1}}, "signals.colour", None),
        ("sumo_args sets an owned option", {"simulation": {"sumo_args": ["--step-length", "0.5"]}},
         "simulation.sumo_args", None),
    ]
    failures = []
    for name, sections, field, agent in cases:
        cfg = grid_cfg(**sections)
        if "network" in sections:
            cfg["network"] = sections["network"]  # replace the grid's source, not add to it
        try:
            ad = ms.SumoAdapter(cfg)
            ad.close()
            failures.append(f"{name}: no error")
            continue
        except (ValueError, FileNotFoundError, ms.AgentError) as e:
            msg = f"{e.field}: {e}" if getattr(e, "field", None) else str(e)
            if not msg.startswith(field):
                failures.append(f"{name}: message does not start with {field}: {msg}")
            if agent is not None and getattr(e, "agent", None) != agent:
                failures.append(f"{name}: .agent = {getattr(e, 'agent', None)!r}, expected {agent!r}")
        except Exception as e:  # noqa: BLE001
            failures.append(f"{name}: {type(e).__name__}: {e}")
        if libsumo.isLoaded():
            failures.append(f"{name}: libsumo left running")
            libsumo.close()
    require(not failures, "\n  " + "\n  ".join(failures))
    # The process still runs a good adapter afterwards.
    ad = ms.SumoAdapter(grid_cfg(simulation={"warmup": 0.0, "horizon": 10.0}))
    try:
        ad.reset(0)
        ad.step(np.zeros(4, dtype=np.float32))
    finally:
        ad.close()
    return f"{len(cases)} bad configs"


# ----------------------------------------------------------------------------------------------
# rewards


def check_rewards():
    """Every observation and reward term, per signal and step, against libsumo's own lane and
    vehicle getters (not the adapter's bookkeeping); throughput counted by the test each SUMO
    step from the lanes' vehicle lists."""
    flows = [dict(f) for f in GRID_FLOWS]
    flows[0]["vehicles_per_hour"] = 1100
    cfg = grid_cfg(demand={"flows": flows}, simulation={"warmup": 60.0, "horizon": 250.0},
                   signals={"observation": list(ms.OBS_TERMS), "approach_distance": 60.0,
                            "reward": {t: 1.0 for t in ms.REWARD_TERMS}})
    ad = ms.SumoAdapter(cfg)
    try:
        lanes_in = {t: list(dict.fromkeys(libsumo.trafficlight.getControlledLanes(t))) for t in ad.agents}
        lanes_out = {t: list(dict.fromkeys(o for link in libsumo.trafficlight.getControlledLinks(t)
                                           for _i, o, _v in link)) for t in ad.agents}
        P = {t: len(program_greens(t)[0]) for t in ad.agents}
        on_in = {t: set() for t in ad.agents}
        through = {t: 0 for t in ad.agents}

        def listen(_ad):
            gone = set(libsumo.simulation.getArrivedIDList()) | set(libsumo.simulation.getStartingTeleportIDList())
            for t in ad.agents:
                now = set(v for l in lanes_in[t] for v in libsumo.lane.getLastStepVehicleIDs(l))
                for v in on_in[t] - now - gone:
                    if libsumo.vehicle.getLaneID(v):  # moved on (into the junction)
                        through[t] += 1
                on_in[t] = now
        ad.sumo_step_listener = listen

        # sumo-rl's accumulated waiting time per lane: each vehicle's accumulated waiting time
        # split over the lanes it waited on (the part on a lane = what it has accumulated minus
        # what was counted on its other lanes), updated once per decision.
        split = {}
        lane_wait = {}

        def update_lane_wait():
            lane_wait.clear()
            for t in ad.agents:
                for l in lanes_in[t]:
                    total = 0.0
                    for v in libsumo.lane.getLastStepVehicleIDs(l):
                        acc = libsumo.vehicle.getAccumulatedWaitingTime(v)
                        parts = split.setdefault(v, {})
                        parts[l] = acc - sum(w for other, w in parts.items() if other != l)
                        total += parts[l]
                    lane_wait[l] = total

        def wait_of(t):
            return sum(lane_wait[l] for l in lanes_in[t])

        agents, _ = ad.reset(3)
        update_lane_wait()
        for t in ad.agents:
            on_in[t] = set(v for l in lanes_in[t] for v in libsumo.lane.getLastStepVehicleIDs(l))
        prev_wait = {t: wait_of(t) for t in ad.agents}
        rng = np.random.default_rng(5)
        n = 0
        while True:
            for t in ad.agents:
                through[t] = 0
            agents, m, _ = ad.step(random_allowed(rng, agents))
            n += 1
            terms = ad.scene()["reward_terms"]
            update_lane_wait()
            for a, t in enumerate(ad.agents):
                L = lanes_in[t]
                cap = np.array([libsumo.lane.getLength(l) / 7.5 for l in L])
                veh = np.array([libsumo.lane.getLastStepVehicleNumber(l) for l in L], float)
                halt = np.array([libsumo.lane.getLastStepHaltingNumber(l) for l in L], float)
                appr = np.array([sum(1 for v in libsumo.lane.getLastStepVehicleIDs(l)
                                     if libsumo.vehicle.getSpeed(v) >= 0.1 and
                                     libsumo.lane.getLength(l) - libsumo.vehicle.getLanePosition(v) <= 60.0)
                                 for l in L], float)
                wait = np.array([lane_wait[l] for l in L])
                obs = agents[a][2]
                p = P[t]
                exp_obs = np.concatenate([obs[:p + 2],  # phase, min_green, time_in_phase: checked elsewhere
                                          np.clip(veh / cap, 0, 1), np.clip(halt / cap, 0, 1),
                                          np.clip(appr / (60.0 / 7.5), 0, 1), np.clip(wait / 100.0, 0, 10)])
                require(np.allclose(obs, exp_obs, atol=1e-5), f"{t} step {n}: observation {obs.tolist()} vs "
                                                              f"{exp_obs.tolist()}")
                speeds = [libsumo.vehicle.getSpeed(v) / libsumo.vehicle.getAllowedSpeed(v)
                          for l in L for v in libsumo.lane.getLastStepVehicleIDs(l)]
                cur_wait = wait_of(t)
                exp = {
                    "diff_waiting_time": (prev_wait[t] - cur_wait) / 100.0,
                    "queue": -halt.sum(),
                    "pressure": sum(libsumo.lane.getLastStepVehicleNumber(l) for l in lanes_out[t]) - veh.sum(),
                    "average_speed": float(np.mean(speeds)) if speeds else 1.0,
                    "throughput": float(through[t]),
                }
                prev_wait[t] = cur_wait
                got = dict(terms[a])
                for k, v in exp.items():
                    require(abs(got[k] - v) < 1e-6, f"{t} step {n}: {k} = {got[k]}, libsumo says {v}")
                require(abs(agents[a][1] - sum(got.values())) < 1e-6, f"{t}: reward is not the weighted sum")
            if m:
                break
        sums = {k: m[f"reward_{k}"] for k in ms.REWARD_TERMS}
    finally:
        ad.close()
    return f"{n} steps x 4 signals, 7 observation and 5 reward terms; emergency stops sum {sums['emergency_stops']:g}"


# ----------------------------------------------------------------------------------------------
# fixed_time and max_pressure


def check_fixed_time():
    """Fixed-time: SUMO shows exactly the network program's states at every step (static
    program, offset 0: state at time t is the phase of t mod cycle), whatever the actions;
    the metrics are the same set as with agents."""
    cfg = grid_cfg(simulation={"warmup": 37.0, "horizon": 300.0}, signals={"control": "fixed-time"})
    ad = ms.SumoAdapter(cfg)
    try:
        rec = Recorder(ad)
        prog = {t: program_greens(t) for t in ad.agents}
        rng = np.random.default_rng(0)
        agents, _ = ad.reset(2)
        while True:
            require(all(a[3].all() for a in agents), "fixed-time masks allow every phase")
            agents, m, _ = ad.step(rng.integers(0, 2, size=4).astype(np.float32))
            if m:
                break
        for t in ad.agents:
            _, _, _, states, durs = prog[t]
            cycle = sum(durs)
            for time_after, shown in zip(rec.times, rec.states[t]):
                tt = (time_after - 1.0) % cycle  # the step that began at time_after - 1 s
                acc, expect = 0.0, None
                for s, dd in zip(states, durs):
                    if tt < acc + dd:
                        expect = s
                        break
                    acc += dd
                require(shown == expect, f"{t} at {time_after - 1.0:g} s shows {shown}, program says {expect}")
            require(libsumo.trafficlight.getProgram(t) == "0" if libsumo.isLoaded() else True, "program kept")
        keys = set(m)
    finally:
        ad.close()
    ad = ms.SumoAdapter(grid_cfg(simulation={"warmup": 37.0, "horizon": 20.0}))
    try:
        agents, _ = ad.reset(2)
        while True:
            agents, m2, _ = ad.step(random_allowed(rng, agents))
            if m2:
                break
    finally:
        ad.close()
    require(set(m2) == keys, f"metrics differ: {sorted(keys ^ set(m2))}")
    return f"{len(rec.times)} steps x 4 signals match the program"


def check_max_pressure():
    """Max-pressure: at each decision the adapter picks the allowed green of highest pressure
    (sum over its green links of vehicles on the incoming lane minus on the outgoing lane,
    counted here with libsumo lane getters), the current one on ties."""
    flows = [dict(f) for f in GRID_FLOWS]
    flows[0]["vehicles_per_hour"] = 1200
    cfg = grid_cfg(demand={"flows": flows}, simulation={"warmup": 60.0, "horizon": 400.0},
                   signals={"control": "max-pressure", "min_green": 5.0, "max_green": 40.0,
                            "observation": ["phase"]})
    ad = ms.SumoAdapter(cfg)
    try:
        prog = {t: program_greens(t)[0] for t in ad.agents}
        links = {t: libsumo.trafficlight.getControlledLinks(t) for t in ad.agents}
        agents, _ = ad.reset(4)
        checked = changes = 0
        while True:
            expected = []
            for a, t in enumerate(ad.agents):
                mask = agents[a][3]
                cur = int(np.argmax(agents[a][2][:len(prog[t])]))
                pressures = []
                for st in prog[t]:
                    p = 0
                    for i, c in enumerate(st):
                        if c in "Gg":
                            for lin, lout, _via in links[t][i]:
                                p += libsumo.lane.getLastStepVehicleNumber(lin) - libsumo.lane.getLastStepVehicleNumber(lout)
                    pressures.append(p)
                allowed = [k for k in range(len(prog[t])) if mask[k]]
                best = max(pressures[k] for k in allowed)
                choice = cur if (mask[cur] and pressures[cur] == best) else min(k for k in allowed if pressures[k] == best)
                expected.append((choice, cur))
            agents, m, _ = ad.step(np.zeros(4, dtype=np.float32))  # actions are ignored
            for a, t in enumerate(ad.agents):
                got = int(np.argmax(agents[a][2][:len(prog[t])]))
                require(got == expected[a][0], f"{t}: max-pressure picked {got}, expected {expected[a][0]}")
                require(libsumo.trafficlight.getRedYellowGreenState(t) == prog[t][got], f"{t}: SUMO shows another green")
                checked += 1
                changes += got != expected[a][1]
            if m:
                break
        require(changes >= 10, f"only {changes} phase changes: not a test of the choice")
    finally:
        ad.close()
    return f"{checked} decisions, {changes} changes"


# ----------------------------------------------------------------------------------------------
# determinism


def _episode(ad, seed, actions_rng):
    agents, _ = ad.reset(seed)
    trace = [[(f, r, o.tolist(), m.tolist()) for f, r, o, m in agents]]
    while True:
        agents, met, _ = ad.step(random_allowed(actions_rng, agents))
        trace.append([(f, r, o.tolist(), m.tolist()) for f, r, o, m in agents])
        if met:
            return trace, met


def check_determinism():
    """Same seed and actions: identical observations, rewards, masks and metrics across resets,
    and reset(seed) after other episodes equals a fresh adapter's; reset(None) continues the
    adapter's RNG the same way. Demand: flows with a drawn rate and scale, plus random trips."""
    cfg = grid_cfg(simulation={"warmup": 20.0, "horizon": 100.0},
                   parameters={"rate": {"range": [300.0, 900.0], "choice": []},
                               "scale": {"range": None, "choice": [0.8, 1.0, 1.2]}},
                   demand={"flows": [dict(GRID_FLOWS[0], vehicles_per_hour="rate")] + GRID_FLOWS[1:4],
                           "scale": "scale",
                           "random_trips": {"period": 4.0, "fringe_factor": 5.0, "min_distance": 100.0, "args": []}},
                   signals={"observation": list(ms.OBS_TERMS), "reward": {t: 1.0 for t in ms.REWARD_TERMS}})
    ad = ms.SumoAdapter(cfg)
    try:
        a1, m1 = _episode(ad, 42, np.random.default_rng(9))
        _episode(ad, 7, np.random.default_rng(1))
        a2, m2 = _episode(ad, 42, np.random.default_rng(9))
        n1, nm1 = _episode(ad, None, np.random.default_rng(3))
    finally:
        ad.close()
    require(a1 == a2, "same seed, same actions: transitions differ")
    require(m1 == m2, f"metrics differ: {m1} vs {m2}")
    ad = ms.SumoAdapter(cfg)
    try:
        f1, fm1 = _episode(ad, 42, np.random.default_rng(9))
        n2, nm2 = _episode(ad, None, np.random.default_rng(3))
    finally:
        ad.close()
    require(f1 == a1 and fm1 == m1, "fresh adapter's reset(42) differs")
    require(n1 == n2 and nm1 == nm2, "reset(None) after reset(42) differs between adapters")
    require(a1 != n1, "reset(None) repeated the seeded episode")
    return f"{len(a1)} transitions x 4 agents identical; arrived {m1['arrived']:.0f}"


# ----------------------------------------------------------------------------------------------
# bench (not a check)


def bench():
    """SUMO steps per second of the adapter against a bare libsumo loop on the 2x2 grid, same
    load args. With control fixed-time both run the same traffic (the network's programs), so
    the difference is the adapter's own cost (bookkeeping, observations, rewards); with agents
    (random allowed actions) the traffic differs (more queues: SUMO itself is slower)."""
    print("bench grid2x2 (1800 s, flows of GRID_FLOWS, default observation and reward)")
    for control in ("fixed-time", "agents"):
        cfg = grid_cfg(simulation={"warmup": 0.0, "horizon": 1800.0}, signals={"control": control})
        ad = ms.SumoAdapter(cfg)
        try:
            rng = np.random.default_rng(0)
            agents, _ = ad.reset(1)
            t = time.perf_counter()
            n = 0
            while True:
                agents, m, _ = ad.step(random_allowed(rng, agents))
                n += 1
                if m:
                    break
            adapter_s = time.perf_counter() - t
            steps = n * ad._n_sub
            libsumo.simulation.load(ad._last_args)
            t = time.perf_counter()
            for _ in range(steps):
                libsumo.simulationStep()
            bare_s = time.perf_counter() - t
            print(f"  control {control:<10}: adapter {steps / adapter_s:7.0f} SUMO steps/s ({n / adapter_s:5.0f} env "
                  f"steps/s), bare libsumo {steps / bare_s:7.0f} steps/s (fixed-time programs); "
                  f"{m['departed']:.0f} departed, {m['mean_queue']:.1f} halting on average")
        finally:
            ad.close()


CHECKS = {
    "constraints": check_constraints,
    "masks": check_masks,
    "metrics": check_metrics,
    "flows": check_flows,
    "rewards": check_rewards,
    "hooks": check_hooks,
    "errors": check_errors,
    "fixed_time": check_fixed_time,
    "max_pressure": check_max_pressure,
    "determinism": check_determinism,
}


def main(argv):
    names = argv or list(CHECKS)
    if names == ["bench"]:
        bench()
        return 0
    failed = []
    for name in names:
        if name not in CHECKS:
            print(f"unknown check {name} (checks: {', '.join(CHECKS)}, or bench)")
            return 2
        t = time.perf_counter()
        try:
            note = CHECKS[name]()
            print(f"ok   {name:<13} {time.perf_counter() - t:5.2f} s  {note or ''}", flush=True)
        except Exception as e:  # noqa: BLE001
            failed.append(name)
            print(f"FAIL {name:<13} {time.perf_counter() - t:5.2f} s  {type(e).__name__}: {e}", flush=True)
            if not isinstance(e, CheckFailed):
                traceback.print_exc()
            if libsumo.isLoaded():
                libsumo.close()
    if failed:
        print(f"{len(failed)} of {len(names)} checks failed: {', '.join(failed)}")
        return 1
    print(f"all {len(names)} checks passed")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
