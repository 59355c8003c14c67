"""What the SUMO adapter's tests share (tests/python/test_sumo_*.py): the three networks they
run, configs as the trainer resolves them (macrpo_config), and readers of what SUMO shows.

libsumo allows one simulation per process and pytest runs every test in one process, so each
test closes its adapters (the `adapters` fixture of each module closes what is left).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import libsumo
import numpy as np
import numpy.typing as npt

from macrpo_adapter import Agent
from macrpo_config import ROOT, resolved
from macrpo_sumo import SumoAdapter

SCEN = os.path.join(ROOT, "scenarios", "sumo")

Config = dict[str, Any]
Make = Callable[[Config], SumoAdapter]
"""Makes an adapter of a config (the `adapters` fixture of each test module)."""


def adapter_pool() -> Iterator[Make]:
    """The body of each module's `adapters` fixture: makes adapters and closes, at the end of
    the test, those still open (libsumo runs one simulation per process)."""
    made: list[SumoAdapter] = []

    def make(cfg: Config) -> SumoAdapter:
        ad = SumoAdapter(cfg)
        made.append(ad)
        return ad

    yield make
    for ad in made:
        ad.close()

GRID_ARGS = ["--grid", "--grid.number=2", "--grid.length=200", "--grid.attach-length=200",
             "--default.lanenumber=2", "--tls.set=A0,A1,B0,B1"]
# Edge ids netgenerate gives: `left0A0` enters A0 from the west fringe node left0, `B0right0`
# leaves B0 to the east fringe node right0, etc.
GRID_FLOWS: list[dict[str, Any]] = [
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


def _override(cfg: dict[str, Any], sections: dict[str, Any]) -> dict[str, Any]:
    """`cfg` with each of `sections` merged into its section (one level), `network` replaced
    (a network has one source)."""
    for k, v in sections.items():
        if k != "network" and isinstance(v, dict) and isinstance(cfg.get(k), dict):
            cfg[k] = {**cfg[k], **v}
        else:
            cfg[k] = v
    return cfg


def grid_cfg(**sections: Any) -> dict[str, Any]:
    """The 2x2 grid (netgenerate, four signals of two greens) with GRID_FLOWS."""
    cfg = {
        "name": "grid2x2",
        "network": {"netgenerate": list(GRID_ARGS)},
        "demand": {"flows": [dict(f) for f in GRID_FLOWS]},
        "simulation": {"step_length": 1.0, "warmup": 60.0, "horizon": 300.0, "time_to_teleport": -1.0},
        "signals": {"decision_interval": 5.0, "min_green": 5.0, "max_green": 50.0},
    }
    return resolved("sumo", _override(cfg, sections))


def intersection_network() -> dict[str, str]:
    d = os.path.join(SCEN, "intersection")
    return {"nodes": os.path.join(d, "intersection.nod.xml"), "edges": os.path.join(d, "intersection.edg.xml"),
            "connections": os.path.join(d, "intersection.con.xml")}


def intersection_cfg(**sections: Any) -> dict[str, Any]:
    """The four-arm intersection of scenarios/sumo/intersection (one signal of four greens)."""
    cfg = {
        "name": "intersection",
        "network": intersection_network(),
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
    return resolved("sumo", _override(cfg, sections))


def random_allowed(rng: np.random.Generator, agents: Sequence[Agent]) -> npt.NDArray[np.float32]:
    """A random allowed action per agent (signals: their masks)."""
    return np.array([rng.choice(np.flatnonzero(mask_of(a))) for a in agents], dtype=np.float32)


def obs_of(agent: Agent) -> npt.NDArray[np.float32]:
    """An active agent's observation."""
    assert agent.obs is not None, "no observation"
    return agent.obs


def mask_of(agent: Agent) -> npt.NDArray[np.bool_]:
    """A masked agent's mask."""
    assert agent.mask is not None, "no mask"
    return agent.mask


def program_greens(tls: str) -> tuple[list[str], list[float | None], list[float], list[str], list[float]]:
    """The green phases of a signal's program, read from SUMO (not from the adapter):
    distinct states with G/g and no y, in program order; per green the following yellow's and
    all-red's durations (s); the program's states and durations."""
    program = libsumo.trafficlight.getProgram(tls)
    logic = next(l for l in libsumo.trafficlight.getAllProgramLogics(tls) if l.programID == program)
    states = [p.state for p in logic.phases]
    durs = [p.duration for p in logic.phases]
    greens: list[str] = []
    yellow: list[float | None] = []
    allred: list[float] = []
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


def expected_yellow(a: str, b: str) -> str:
    return "".join("y" if c in "Gg" and b[i] not in "Gg" else c for i, c in enumerate(a))


def expected_allred(a: str, b: str) -> str:
    return "".join("r" if c in "Gg" and b[i] not in "Gg" else c for i, c in enumerate(a))


class Recorder:
    """Records what SUMO shows (getRedYellowGreenState) after every SUMO step of agent time."""

    def __init__(self, adapter: SumoAdapter) -> None:
        self.ids = list(adapter.agents)
        self.states: dict[str, list[str]] = {t: [] for t in self.ids}
        self.times: list[float] = []
        adapter.sumo_step_listener = self

    def __call__(self, adapter: SumoAdapter) -> None:
        self.times.append(libsumo.simulation.getTime())
        for t in self.ids:
            self.states[t].append(libsumo.trafficlight.getRedYellowGreenState(t))

    def clear(self) -> None:
        self.times.clear()
        for t in self.ids:
            self.states[t].clear()


def runs(seq: list[str]) -> list[tuple[str, int, int]]:
    """[(state, first index, length)] of consecutive equal states."""
    out: list[list[Any]] = []
    for i, s in enumerate(seq):
        if out and out[-1][0] == s:
            out[-1][2] += 1
        else:
            out.append([s, i, 1])
    return [(r[0], r[1], r[2]) for r in out]
