"""Configs only SUMO can refuse (files it cannot load, ids and edges the network lacks,
programs a signal cannot learn with, options the adapter sets itself): each raises a
ConfigError naming the field under `[env.sumo]` (and the signal where there is one), and
leaves libsumo closed. The settings the trainer checks (ranges, term names, unknown fields)
are tests/sumo.rs's and the Rust config's tests."""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

import libsumo
import numpy as np
import pytest
from sumo_support import GRID_ARGS, GRID_FLOWS, grid_cfg

import macrpo_sumo as ms
from macrpo_adapter import ACTIVE, ConfigError, ConfigFileError


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> Callable[[str], str]:
    """Bad inputs, by name."""
    d = tmp_path_factory.mktemp("bad")
    texts = {
        "broken.net.xml": "<net><edge id='x' from='a'></net>",
        # Well-formed, but SUMO crashes on it.
        "nolane.net.xml": '<net version="1.20"><edge id="x" from="a" to="b"/></net>',
        "notanet.net.xml": "<routes/>",
        "bad.rou.xml": '<routes><route id="r1" edges="left0A0 A0B0 E9"/>'
                       '<vehicle id="v" route="r1" depart="0"/></routes>',
        "late.rou.xml": '<routes><route id="r1" edges="left0A0 A0B0"/>'
                        '<vehicle id="a" route="r1" depart="25300"/><vehicle id="b" route="r1" depart="25400"/>'
                        '<flow id="f" route="r1" begin="25500" end="26100" vehsPerHour="360"/></routes>',
        "unsorted.rou.xml": '<routes><route id="r1" edges="left0A0 A0B0"/>'
                            '<vehicle id="a" route="r1" depart="10"/><vehicle id="b" route="r1" depart="5"/></routes>',
        "novtype.rou.xml": '<routes><route id="r1" edges="left0A0 A0B0"/>'
                           '<vehicle id="v" type="bus" route="r1" depart="0"/></routes>',
        "notgzip.net.xml.gz": "<net/> but not gzip",
        "nonet.sumocfg": '<configuration><input><route-files value="x.rou.xml"/></input></configuration>',
        "h.py": "def reward(state):\n    return {}\n",
        "add.py": "def reset(sumo, episode):\n    sumo.route.add('hr', ['left0A0', 'A0B0'])\n"
                  "    sumo.vehicle.add('hooked', 'hr')\n",
    }
    for name, text in texts.items():
        with open(os.path.join(d, name), "w") as f:
            f.write(text)
    return lambda name: os.path.join(d, name)


def flow(**kw: Any) -> dict[str, Any]:
    return {"id": "x", "vehicles_per_hour": 10, **kw}


# (sections of grid_cfg, from the bad inputs `f`; the field; the agent, if one)
CASES: dict[str, tuple[Callable[[Callable[[str], str]], dict[str, Any]], str, str | None]] = {
    "missing net file": (lambda f: {"network": {"net_file": f("missing.net.xml")}}, "network.net_file", None),
    "broken net XML": (lambda f: {"network": {"net_file": f("broken.net.xml")}}, "network.net_file", None),
    "not a network": (lambda f: {"network": {"net_file": f("notanet.net.xml")}}, "network.net_file", None),
    "net SUMO cannot read": (lambda f: {"network": {"net_file": f("nolane.net.xml")}}, "network.net_file", None),
    "missing sumocfg": (lambda f: {"network": {"sumocfg": f("x.sumocfg")}}, "network.sumocfg", None),
    "sumocfg without a network": (lambda f: {"network": {"sumocfg": f("nonet.sumocfg")}}, "network.sumocfg", None),
    "bad netgenerate args": (lambda f: {"network": {"netgenerate": ["--grid", "--no-such-option"]}},
                             "network.netgenerate", None),
    "netgenerate output": (lambda f: {"network": {"netgenerate": [*GRID_ARGS, "-o", f("x.net.xml")]}},
                           "network.netgenerate", None),
    "route over a missing edge": (lambda f: {"demand": {"route_files": [f("bad.rou.xml")], "flows": []}},
                                  "demand.route_files[0]", None),
    "unsorted route file": (lambda f: {"demand": {"route_files": [f("unsorted.rou.xml")], "flows": []}},
                            "demand.route_files[0]", None),
    "route file naming a missing vType": (lambda f: {"demand": {"route_files": [f("novtype.rou.xml")], "flows": []}},
                                          "demand.route_files[0]", None),
    "flow rate SUMO refuses": (lambda f: {"demand": {"flows": [dict(GRID_FLOWS[0], vehicles_per_hour=1e9)]}},
                               "demand.flows[0].vehicles_per_hour", None),
    "gzip network that is not gzip": (lambda f: {"network": {"net_file": f("notgzip.net.xml.gz")}},
                                      "network.net_file", None),
    "missing route file": (lambda f: {"demand": {"route_files": [f("none.rou.xml")]}}, "demand.route_files[0]", None),
    "unknown signal": (lambda f: {"signals": {"ids": ["A0", "Q9"]}}, "signals.ids", "Q9"),
    "flow from missing edge": (lambda f: {"demand": {"flows": [flow(**{"from": "E9", "to": "B0right0"})]}},
                               "demand.flows[0].from", None),
    "flow to missing edge": (lambda f: {"demand": {"flows": [GRID_FLOWS[0],
                                                            flow(**{"from": "left0A0", "to": "nowhere"})]}},
                             "demand.flows[1].to", None),
    "flow via missing edge": (lambda f: {"demand": {"flows": [flow(**{"from": "left0A0", "to": "B0right0",
                                                                      "via": ["Z1"]})]}},
                              "demand.flows[0].via[0]", None),
    "flow not connected": (lambda f: {"network": {"netgenerate": [*GRID_ARGS, "--no-turnarounds"]},
                                      "demand": {"flows": [flow(**{"from": "A0left0", "to": "B0right0"})]}},
                           "demand.flows[0].to", None),
    "route not connected": (lambda f: {"demand": {"flows": [flow(route=["left0A0", "B1right1"])]}},
                            "demand.flows[0].route", None),
    "unknown vType": (lambda f: {"demand": {"flows": [dict(GRID_FLOWS[0], vehicle_type="bus")]}},
                      "demand.flows[0].vehicle_type", None),
    "random trips option the adapter sets": (lambda f: {"demand": {"random_trips": {"args": ["--seed", "3"]}}},
                                             "demand.random_trips.args", None),
    "hook file missing": (lambda f: {"hooks": {"reward": f("nope.py") + ":reward"}}, "hooks.reward", None),
    "hook function missing": (lambda f: {"hooks": {"observation": f("h.py") + ":observation", "observation_width": 2}},
                              "hooks.observation", None),
    "decision_interval <= the program's yellow": (lambda f: {"signals": {"decision_interval": 3.0}},
                                                  "signals.decision_interval", "A0"),
    "decision_interval <= yellow + all-red": (lambda f: {"network": {"netgenerate": [*GRID_ARGS,
                                                                                      "--tls.allred.time=2"]},
                                                         "signals": {"decision_interval": 5.0}},
                                              "signals.decision_interval", "A0"),
    "bad sumo_args": (lambda f: {"simulation": {"sumo_args": ["--no-such-sumo-option", "1"]}}, "simulation.sumo_args",
                      None),
    "no departure in the window": (lambda f: {"simulation": {"begin": 5000.0}, "demand": {"flows": [
        flow(**{"from": "left0A0", "to": "B0right0"}, begin=0.0, end=600.0)]}},
                                   "simulation.begin", None),
}


@pytest.mark.parametrize("name", list(CASES))
def test_config_error_names_the_field(files: Callable[[str], str], name: str) -> None:
    sections, field, agent = CASES[name]
    cfg = grid_cfg(**sections(files))
    try:
        with pytest.raises((ConfigError, ConfigFileError)) as e:
            ms.SumoAdapter(cfg).close()
        error = e.value
        assert isinstance(error, (ConfigError, ConfigFileError))
        assert error.field == field, f"{name}: {error.field}: {error}"
        assert error.agent == agent, f"{name}: agent {error.agent!r}"
        assert not libsumo.isLoaded(), f"{name}: libsumo left running"
    finally:
        if libsumo.isLoaded():
            libsumo.close()


def test_a_good_adapter_runs_after_errors(files: Callable[[str], str]) -> None:
    """After a failed start, the process still runs an adapter."""
    with pytest.raises(ConfigError):
        ms.SumoAdapter(grid_cfg(network={"net_file": files("nolane.net.xml")}))
    ad = ms.SumoAdapter(grid_cfg(simulation={"warmup": 0.0, "horizon": 10.0}))
    try:
        first = ad.reset(0)
        assert libsumo.isLoaded()
        assert [a.flags for a in first.agents] == [ACTIVE] * 4
        after = ad.step(np.zeros(4, dtype=np.float32))
        assert [a.flags for a in after.agents] == [ACTIVE] * 4 and not after.ended
        assert all(a.obs is not None and np.isfinite(a.obs).all() for a in after.agents)
    finally:
        ad.close()


def test_the_window_starts_at_simulation_begin_and_counts_its_departures(files: Callable[[str], str]) -> None:
    """Route files that depart late in the day: outside the default window they are an error
    naming simulation.begin and the departures' span; from simulation.begin on they run, and
    the notes count them (2 vehicles and a flow of 360 veh/h over 600 s: 62)."""
    late = {"demand": {"route_files": [files("late.rou.xml")], "flows": []}}
    with pytest.raises(ConfigError) as err:
        ms.SumoAdapter(grid_cfg(**late))
    assert err.value.field == "simulation.begin"
    assert "0-360 s" in str(err.value) and "25300-26100 s" in str(err.value), str(err.value)
    assert not libsumo.isLoaded()
    ad = ms.SumoAdapter(grid_cfg(simulation={"begin": 25200.0, "warmup": 0.0, "horizon": 1000.0}, **late))
    try:
        notes = ad.spec()["notes"]
        assert notes[0].startswith("simulated window: 25200-26200 s of SUMO's clock"), notes
        assert "about 62 vehicles" in notes[1], notes
        step = ad.reset(0)
        assert libsumo.simulation.getTime() == 25200.0
        for _ in range(50):  # 250 s: both vehicles have departed
            allowed = [int(np.flatnonzero(a.mask)[0]) for a in step.agents if a.mask is not None]
            step = ad.step(np.array(allowed, dtype=np.float32))
        assert ad._traffic.trips.keys() >= {"a", "b"}
    finally:
        ad.close()


def test_a_reset_hook_may_fill_an_empty_window(files: Callable[[str], str]) -> None:
    """No departure from the demand in the window is no error when hooks.reset may add the
    vehicles: the notes say so, and the hook's vehicle runs."""
    late = {"demand": {"route_files": [files("late.rou.xml")], "flows": []},
            "hooks": {"reset": f"{files('add.py')}:reset"}}
    ad = ms.SumoAdapter(grid_cfg(**late))
    try:
        assert "hooks.reset may add vehicles" in ad.spec()["notes"][1], ad.spec()["notes"]
        step = ad.reset(0)
        allowed = [int(np.flatnonzero(a.mask)[0]) for a in step.agents if a.mask is not None]
        ad.step(np.array(allowed, dtype=np.float32))
        assert "hooked" in libsumo.vehicle.getIDList()
    finally:
        ad.close()

