"""The SUMO adapter's signals against what SUMO shows: min and max green, yellow and all-red
insertion, masks against the program, layout and shared groups, and the two baselines
(fixed-time, actuated, max-pressure, max-wave). Each test runs a few seconds of SUMO at most."""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import libsumo
import numpy as np
import pytest
from sumo_support import (
    GRID_ARGS,
    GRID_FLOWS,
    Config,
    Make,
    Recorder,
    adapter_pool,
    expected_allred,
    expected_yellow,
    grid_cfg,
    intersection_cfg,
    mask_of,
    obs_of,
    program_greens,
    random_allowed,
    runs,
)

from macrpo_adapter import AgentError
from macrpo_config import resolved
from macrpo_sumo_signals import movement_matrices


@pytest.fixture
def adapters() -> Iterator[Make]:
    yield from adapter_pool()


def _check_sequence(tls: str, seq: list[str], greens: list[str], ysteps: list[int], asteps: list[int],
                    min_steps: int, max_steps: int, where: str) -> int:
    """Checks one signal's shown states (one per SUMO step) against the switching rules;
    returns the switches checked."""
    rs = runs(seq)
    # Leading program transition (reset in the middle of a yellow / all-red): no green in it.
    k = 0
    while k < len(rs) and rs[k][0] not in greens:
        assert not any(c in "Gg" for c in rs[k][0]) or "y" in rs[k][0], \
            f"{where} {tls}: state {rs[k][0]} before the first green is neither a green nor a transition"
        k += 1
    first_green = k
    switches = 0
    while k < len(rs):
        state, start, length = rs[k]
        assert state in greens, f"{where} {tls}: step {start}: state {state} shown where a green was due ({greens})"
        g = greens.index(state)
        ended = k + 1 < len(rs)
        if k > first_green and ended:
            assert length >= min_steps, f"{where} {tls}: green {state} lasted {length} steps < min_green {min_steps}"
        if k > first_green:
            assert length <= max_steps, f"{where} {tls}: green {state} lasted {length} steps, max_green {max_steps}"
        if not ended:
            break
        # What follows a green: its yellow, the all-red if the program has one, the next green.
        j = k + 1
        t = j
        while t < len(rs) and rs[t][0] not in greens:
            t += 1
        if t < len(rs):
            target = rs[t][0]
            exp = [(expected_yellow(state, target), ysteps[g])]
            if asteps[g]:
                exp.append((expected_allred(state, target), asteps[g]))
            if expected_yellow(state, target) == state:
                exp = []  # no link loses its green: the target starts at once
            got = [(rs[i][0], rs[i][2]) for i in range(j, t)]
            assert got == exp, f"{where} {tls}: switch {state} -> {target} at step {rs[j][1]} showed {got}, " \
                               f"expected {exp}"
            switches += 1
        else:  # the episode ended inside the transition: check the prefix only
            got = [(rs[i][0], rs[i][2]) for i in range(j, len(rs))]
            assert not any(c in "Gg" for c in got[0][0]) or "y" in got[0][0], \
                f"{where} {tls}: a green ended without yellow: {got}"
        k = t
    # Link level: a green link only turns yellow, a yellow link never turns green.
    for i in range(1, len(seq)):
        for li, (ca, cb) in enumerate(zip(seq[i - 1], seq[i], strict=True)):
            if ca in "Gg" and cb not in "Gg":
                assert cb == "y", f"{where} {tls}: link {li} went {ca} -> {cb} at step {i} without yellow"
            if ca == "y":
                assert cb not in "Gg", f"{where} {tls}: link {li} went yellow -> green at step {i}"
    return switches


CONSTRAINT_CASES: dict[str, Callable[[], Config]] = {
    # The 2x2 grid with an all-red in the program.
    "grid+allred": lambda: grid_cfg(network={"netgenerate": [*GRID_ARGS, "--tls.allred.time=2"]},
                                    simulation={"warmup": 42.0, "horizon": 396.0},
                                    signals={"decision_interval": 6.0, "min_green": 10.0, "max_green": 30.0,
                                             "observation": ["phase", "min_green", "time_in_phase"]}),
    # The four-phase intersection (a yellow that keeps some links green).
    "intersection": lambda: intersection_cfg(simulation={"warmup": 35.0, "horizon": 400.0},
                                             signals={"decision_interval": 5.0, "min_green": 5.0, "max_green": 20.0,
                                                      "observation": ["phase", "min_green", "time_in_phase"]}),
}


@pytest.mark.parametrize("name", list(CONSTRAINT_CASES))
def test_constraints(adapters: Make, name: str) -> None:
    """Random allowed actions for several episodes: what SUMO shows obeys min green, max green,
    yellow and all-red insertion; the adapter's masks and phase observation agree with what
    SUMO shows."""
    cfg = CONSTRAINT_CASES[name]()
    ad = adapters(cfg)
    sig = cfg["signals"]
    dt = cfg["simulation"]["step_length"]
    D, mg, xg = sig["decision_interval"], sig["min_green"], sig["max_green"]
    n_sub = round(D / dt)
    info = {t: program_greens(t) for t in ad.agents}
    rec = Recorder(ad)
    rng = np.random.default_rng(7)
    total_switches = 0
    for episode in range(3):
        rec.clear()
        step = ad.reset(100 + episode)
        decisions = [step.agents]
        while not step.ended:
            step = ad.step(random_allowed(rng, step.agents))
            decisions.append(step.agents)
        for a, t in enumerate(ad.agents):
            greens, yellow, allred, _, _ = info[t]
            ysteps = [math.ceil((y if y else 3.0) / dt - 1e-9) for y in yellow]
            asteps = [math.ceil(x / dt - 1e-9) for x in allred]
            seq = rec.states[t]
            assert len(seq) == n_sub * (len(decisions) - 1), f"{name}: {len(seq)} SUMO steps recorded"
            total_switches += _check_sequence(t, seq, greens, ysteps, asteps, math.ceil(mg / dt - 1e-9),
                                              math.floor(xg / dt + 1e-9), f"{name} ep{episode}")
            # Masks and phase observation against SUMO, at every decision after the first.
            P = len(greens)
            for k in range(1, len(decisions)):
                obs, mask = obs_of(decisions[k][a]), mask_of(decisions[k][a])
                shown = seq[k * n_sub - 1]
                assert shown in greens, f"{name} {t}: decision {k}: SUMO shows {shown}, not a green"
                g = greens.index(shown)
                assert int(np.argmax(obs[:P])) == g and obs[:P].sum() == 1, \
                    f"{name} {t}: decision {k}: phase one-hot {obs[:P]} but SUMO shows green {g}"
                # Time in this green, counted from SUMO's states (unknown if it started before
                # the recording).
                run = 0
                i = k * n_sub - 1
                while i >= 0 and seq[i] == shown:
                    run += 1
                    i -= 1
                if i < 0:
                    continue
                tig = run * dt
                if tig < mg:
                    want = np.zeros(P, bool)
                    want[g] = True
                elif tig + D > xg + 1e-9:
                    want = np.ones(P, bool)
                    want[g] = False
                else:
                    want = np.ones(P, bool)
                assert np.array_equal(mask, want), f"{name} {t}: decision {k}: {tig:g} s in green, mask " \
                                                   f"{mask.astype(int).tolist()}, expected {want.astype(int).tolist()}"
                assert abs(obs[P] - (1.0 if tig >= mg else 0.0)) < 1e-6, f"{name} {t}: min_green flag"
                assert abs(obs[P + 1] - min(tig / xg, 1.0)) < 1e-5, f"{name} {t}: time_in_phase {obs[P + 1]}"
    assert total_switches > 20, f"only {total_switches} switches checked"


def test_masks_follow_min_and_max_green(adapters: Make) -> None:
    """Green phases equal the program's; masks allow only the current phase below min_green,
    exclude it at max_green; a forbidden action raises naming the signal."""
    ad = adapters(intersection_cfg(signals={"decision_interval": 5.0, "min_green": 10.0, "max_green": 25.0,
                                            "observation": ["phase", "min_green", "time_in_phase"]}))
    greens = program_greens("C")[0]
    assert greens == ad._signals[0].greens
    assert ad.spec()["action_spaces"] == [{"kind": "discrete", "n": len(greens)}]
    assert len(greens) == 4
    step = ad.reset(1)
    # After warm-up 35 s the program is in its first yellow: only the next green allowed.
    mask = mask_of(step.agents[0])
    assert mask.sum() == 1, f"mask during the program's transition: {mask}"
    cur = int(np.argmax(mask))
    forced = 0
    switched = False
    for k in range(40):
        if mask.sum() == len(greens) - 1 and not mask[cur]:
            forced += 1
            action = (cur + 1) % len(greens)
        else:
            action = cur
        bad = [i for i in range(len(greens)) if not mask[i]]
        if bad and k % 3 == 0:
            with pytest.raises(AgentError) as e:
                ad.step(np.array([bad[0]], dtype=np.float32))
            assert e.value.agent == "C"
        step = ad.step(np.array([action], dtype=np.float32))
        obs, mask = obs_of(step.agents[0]), mask_of(step.agents[0])
        tig = obs[len(greens) + 1] * 25.0
        if action != cur:
            cur = action
            switched = True
            # 5 s interval - 3 s yellow = 2 s of the new green.
            assert abs(tig - 2.0) < 1e-4, f"time in green after a switch {tig}"
        if tig < 10.0:
            assert mask.sum() == 1 and mask[cur], f"below min_green ({tig:g} s) mask {mask}"
        elif tig + 5.0 > 25.0:
            assert not mask[cur] and mask.sum() == len(greens) - 1, f"at max_green mask {mask}"
        else:
            assert mask.all(), f"between min and max green mask {mask}"
        assert libsumo.trafficlight.getRedYellowGreenState("C") == greens[cur], "SUMO shows another green"
        if step.ended:
            break
    assert forced >= 3 and switched, f"max_green forced only {forced} changes"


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


def mixed_cfg(tmp_path: Path, **signals: Any) -> Config:
    """C (2 greens, 8 incoming lanes) and T (3 greens, 4 lanes)."""
    nod, edg = os.path.join(tmp_path, "m.nod.xml"), os.path.join(tmp_path, "m.edg.xml")
    with open(nod, "w") as f:
        f.write(MIXED_NODES)
    with open(edg, "w") as f:
        f.write(MIXED_EDGES)
    return resolved("sumo", {
        "name": "mixed", "network": {"nodes": nod, "edges": edg},
        "demand": {"flows": [{"id": "a", "from": "W2C", "to": "C2T", "vehicles_per_hour": 300},
                             {"id": "b", "from": "TN2T", "to": "T2C", "vehicles_per_hour": 300}]},
        "simulation": {"warmup": 0.0, "horizon": 100.0},
        "signals": {"observation": ["phase", "density"], **signals}})


def test_layout_groups_of_two_different_signals(adapters: Make, tmp_path: Path) -> None:
    """Signals of different layouts form a group each, with their own spaces."""
    ad = adapters(mixed_cfg(tmp_path))
    sp = ad.spec()
    assert sp["agents"] == ["C", "T"]
    assert sp["groups"] == ["signals-2p8l", "signals-3p4l"]
    assert [a["n"] for a in sp["action_spaces"]] == [2, 3]
    assert [o["shape"] for o in sp["observation_spaces"]] == [[10], [7]]
    for t in ("C", "T"):
        assert program_greens(t)[0] == ad._signals[ad.agents.index(t)].greens, f"{t} greens"


def test_shared_group_pads_each_block(adapters: Make, tmp_path: Path) -> None:
    """One shared group: each block padded to the widest signal's, phases beyond a signal's
    own masked out and refused naming the signal."""
    ad = adapters(mixed_cfg(tmp_path, grouping="shared", min_green=0.0))
    sp = ad.spec()
    assert sp["groups"] == ["signals", "signals"]
    assert [a["n"] for a in sp["action_spaces"]] == [3, 3]
    # Each block padded to the widest: phase one-hot to 3 greens, density to 8 lanes.
    assert [o["shape"] for o in sp["observation_spaces"]] == [[11], [11]]
    assert sp["observation_spaces"][1]["high"][7:] == [1.0] * 4, "padding bounds"
    agents = ad.reset(0).agents
    for _ in range(5):
        assert not mask_of(agents[0])[2], f"C's third action (no such phase) allowed: {mask_of(agents[0])}"
        assert obs_of(agents[0]).shape == (11,) and obs_of(agents[1]).shape == (11,)
        assert obs_of(agents[0])[2] == 0 and obs_of(agents[0])[:2].sum() == 1, "C's phase one-hot padded to 3"
        assert np.all(obs_of(agents[1])[7:] == 0), "T's density padded from 4 to 8 lanes with zeros"
        agents = ad.step(np.array([0, 2], dtype=np.float32)).agents
    with pytest.raises(AgentError) as e:
        ad.step(np.array([2, 0], dtype=np.float32))
    assert e.value.agent == "C"


def test_fixed_time_shows_the_program(adapters: Make) -> None:
    """Fixed-time: SUMO shows exactly the network program's states at every step (static
    program, offset 0: state at time t is the phase of t mod cycle), whatever the actions;
    the metrics are the same set as with agents."""
    ad = adapters(grid_cfg(simulation={"warmup": 37.0, "horizon": 300.0}, signals={"control": "fixed-time"}))
    rec = Recorder(ad)
    prog = {t: program_greens(t) for t in ad.agents}
    rng = np.random.default_rng(0)
    step = ad.reset(2)
    while not step.ended:
        assert all(mask_of(a).all() for a in step.agents), "fixed-time masks allow every phase"
        step = ad.step(rng.integers(0, 2, size=4).astype(np.float32))
    for t in ad.agents:
        _, _, _, states, durs = prog[t]
        cycle = sum(durs)
        for time_after, shown in zip(rec.times, rec.states[t], strict=True):
            tt = (time_after - 1.0) % cycle  # the step that began at time_after - 1 s
            acc, expect = 0.0, None
            for s, dd in zip(states, durs, strict=True):
                if tt < acc + dd:
                    expect = s
                    break
                acc += dd
            assert shown == expect, f"{t} at {time_after - 1.0:g} s shows {shown}, program says {expect}"
        assert libsumo.trafficlight.getProgram(t) == "0", "program kept"
    keys = set(step.metrics)
    ad.close()
    ad = adapters(grid_cfg(simulation={"warmup": 37.0, "horizon": 20.0}))
    step = ad.reset(2)
    while not step.ended:
        step = ad.step(random_allowed(rng, step.agents))
    assert set(step.metrics) == keys, f"metrics differ: {sorted(keys ^ set(step.metrics))}"


def test_movement_matrices_by_hand() -> None:
    """A T junction by hand: lanes w (west in: links 0 to e, 1 to s), e (east in: link 2 to w),
    s (south in: links 3 to w, 4 to e) and the outgoing e', w', s'. Green 0 serves links 0, 1,
    2 (the main road), green 1 links 3, 4 (the side road). With vehicles (or queues) w 4, e 1,
    s 6, e' 2, w' 0, s' 1: pressure of green 0 = (4 - 2) + (4 - 1) + (1 - 0) = 6 and of green
    1 = (6 - 0) + (6 - 2) = 10; wave 4 + 1 = 5 and 6."""
    index = {"w": 0, "e": 1, "s": 2, "e'": 3, "w'": 4, "s'": 5}
    links = [[("w", "e'", ":c0")], [("w", "s'", ":c1")], [("e", "w'", ":c2")],
             [("s", "w'", ":c3")], [("s", "e'", ":c4")]]
    greens = ["GGGrr", "rrrGG"]
    pressure, wave = movement_matrices(greens, links, index)
    queues = np.array([4.0, 1.0, 6.0, 2.0, 0.0, 1.0])
    assert (pressure @ queues).tolist() == [6.0, 10.0]
    assert (wave @ queues).tolist() == [5.0, 6.0]
    # A lane served by only some of its movements counts in each green that serves one.
    part, part_wave = movement_matrices(["GrGrr", "rGrGG"], links, index)
    assert (part @ queues).tolist() == [(4 - 2) + (1 - 0), (4 - 1) + (6 - 0) + (6 - 2)]
    assert (part_wave @ queues).tolist() == [4 + 1, 4 + 6]


@pytest.mark.parametrize("control", ["max-pressure", "max-wave"])
def test_rule_baselines_pick_the_highest_value(adapters: Make, control: str) -> None:
    """Max-pressure and max-wave: at each decision the adapter picks the allowed green of
    highest value, counted here with libsumo's lane getters (max-pressure: per green link the
    vehicles on its incoming lane minus on its outgoing lane; max-wave: the halting vehicles of
    each incoming lane with a green link, once), the current one on ties."""
    flows = [dict(f) for f in GRID_FLOWS]
    flows[0]["vehicles_per_hour"] = 1200
    ad = adapters(grid_cfg(demand={"flows": flows}, simulation={"warmup": 60.0, "horizon": 400.0},
                           signals={"control": control, "min_green": 5.0, "max_green": 40.0,
                                    "observation": ["phase"]}))
    prog = {t: program_greens(t)[0] for t in ad.agents}
    links = {t: libsumo.trafficlight.getControlledLinks(t) for t in ad.agents}
    queue = libsumo.lane.getLastStepHaltingNumber
    count = libsumo.lane.getLastStepVehicleNumber
    step = ad.reset(4)
    checked = changes = 0
    while not step.ended:
        expected = []
        for a, t in enumerate(ad.agents):
            mask = mask_of(step.agents[a])
            cur = int(np.argmax(obs_of(step.agents[a])[:len(prog[t])]))
            values = []
            for st in prog[t]:
                green = [(lin, lout) for i, c in enumerate(st) if c in "Gg" for lin, lout, _via in links[t][i]]
                if control == "max-pressure":
                    values.append(sum(count(lin) - count(lout) for lin, lout in green))
                else:
                    values.append(sum(queue(lin) for lin in {lin for lin, _ in green}))
            allowed = [k for k in range(len(prog[t])) if mask[k]]
            best = max(values[k] for k in allowed)
            choice = cur if (mask[cur] and values[cur] >= best - 1e-9) else \
                min(k for k in allowed if values[k] >= best - 1e-9)
            expected.append((choice, cur))
        step = ad.step(np.zeros(4, dtype=np.float32))  # actions are ignored
        for a, t in enumerate(ad.agents):
            got = int(np.argmax(obs_of(step.agents[a])[:len(prog[t])]))
            assert got == expected[a][0], f"{t}: {control} picked {got}, expected {expected[a][0]}"
            assert libsumo.trafficlight.getRedYellowGreenState(t) == prog[t][got], f"{t}: SUMO shows another green"
            checked += 1
            changes += got != expected[a][1]
    assert changes >= 10, f"only {changes} phase changes: not a test of the choice"


def test_actuated_runs_sumos_actuated_logic_within_min_and_max_green(adapters: Make) -> None:
    """Actuated: after the warm-up SUMO's actuated logic runs the program's phases: each green
    shown lasts min_green to max_green (a green whose lanes keep filling is extended, so not
    every green lasts the same), yellows last yellow_time; the actions are ignored."""
    flows = [dict(f) for f in GRID_FLOWS]
    flows[0]["vehicles_per_hour"] = 1200
    ad = adapters(grid_cfg(demand={"flows": flows}, simulation={"warmup": 30.0, "horizon": 900.0},
                           signals={"control": "actuated", "min_green": 8.0, "max_green": 30.0,
                                    "yellow_time": 2.0, "observation": ["phase"]}))
    rec = Recorder(ad)
    step = ad.reset(3)
    while not step.ended:
        step = ad.step(np.zeros(4, dtype=np.float32))
    for t in ad.agents:
        assert libsumo.trafficlight.getProgram(t) == "macrpo-actuated"
        inner = [(st, n) for st, _first, n in runs(rec.states[t])[1:-1]]  # the first and last are cut
        greens = [n for st, n in inner if "y" not in st.lower() and ("G" in st or "g" in st)]
        yellows = [n for st, n in inner if "y" in st]
        assert greens and all(8 <= n <= 30 for n in greens), f"{t}: greens last {greens} s"
        assert yellows and all(n == 2 for n in yellows), f"{t}: yellows last {yellows} s"
        assert len(set(greens)) > 1, f"{t}: every green lasts {greens[0]} s: nothing actuated"
