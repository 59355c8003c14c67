"""The traffic of the SUMO adapter (`[env.sumo.demand]`, `[env.sumo.parameters]`): route files
checked against the network, flows written as a route file, random trips from SUMO's
randomTrips.py, and the parameters drawn anew for every episode.

Time line: flow `begin`/`end` are on the simulation clock (they include the warm-up).
"""

from __future__ import annotations

import gzip
import itertools
import math
import os
import re
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple
from xml.sax.saxutils import quoteattr

import libsumo
import numpy as np

from macrpo_adapter import ConfigError
from macrpo_sumo_common import Config, fmt, python_tool, read_xml, resolve, run_tool
from macrpo_sumo_network import Network

#: SUMO's own vehicle types, which every route file may name.
SUMO_VTYPES = frozenset({"DEFAULT_VEHTYPE", "DEFAULT_PEDTYPE", "DEFAULT_BIKETYPE", "DEFAULT_TAXITYPE",
                         "DEFAULT_RAILTYPE", "DEFAULT_CONTAINERTYPE"})
#: randomTrips.py options the adapter sets (the seed from the episode, the rest from fields).
_RANDOM_TRIPS_OWNED = ("--seed", "-s", "-o", "--output-trip-file", "-n", "--net-file", "-b", "--begin", "-e", "--end",
                       "-p", "--period", "--fringe-factor", "--min-distance", "--prefix")


def flows_to_routes(flows: Sequence[Config], params: Mapping[str, float], horizon_end: float) -> str:
    """The SUMO route-file XML of `flows` (the config's `demand.flows` entries).

    params: {parameter name: value} of the episode, for number-or-param fields.
    horizon_end: the simulation clock (s) where the episode ends; a flow `end` of 0 means it.
    Flows are sorted by `begin` (SUMO needs sorted route files); a flow whose [begin, end) is
    empty (it would begin after the episode) is left out. A flow with `route` gets an embedded
    `<route edges=...>`; one with from/to (and `via`) is routed by SUMO at insertion.
    """
    items = []
    for i, f in enumerate(flows):
        vph = resolve(f["vehicles_per_hour"], params)
        begin = resolve(f["begin"], params)
        end = resolve(f["end"], params) or float(horizon_end)
        if end <= begin:
            continue
        attrs: list[tuple[str, Any]] = [("id", f["id"]), ("begin", fmt(begin)), ("end", fmt(end)),
                                        ("vehsPerHour", repr(float(vph)))]
        if f["vehicle_type"]:
            attrs.append(("type", f["vehicle_type"]))
        attrs += [("departLane", str(f["depart_lane"])), ("departSpeed", str(f["depart_speed"]))]
        body = None
        if f["route"]:
            body = f'        <route edges={quoteattr(" ".join(f["route"]))}/>\n'
        else:
            attrs += [("from", f["from"]), ("to", f["to"])]
            if f["via"]:
                attrs.append(("via", " ".join(f["via"])))
        head = "    <flow " + " ".join(f"{k}={quoteattr(str(v))}" for k, v in attrs)
        text = head + (">\n" + body + "    </flow>\n" if body else "/>\n")
        items.append((begin, i, text))
    items.sort(key=lambda x: (x[0], x[1]))
    return '<?xml version="1.0" encoding="UTF-8"?>\n<routes>\n' + "".join(t for _, _, t in items) + "</routes>\n"


class Departures(NamedTuple):
    """How many vehicles the route files make depart in a window of SUMO's clock."""

    vehicles: float
    """Vehicles departing in the window (flows counted by their rate over its overlap)."""
    first: float | None
    """The earliest departure of any vehicle or flow in the files, s (None: none)."""
    last: float | None
    """The latest departure (a flow's end), s (None: none)."""


def _flow_rate(el: ET.Element) -> float:
    """Vehicles per second of a `<flow>` (its `vehsPerHour`, `period`, `probability` per
    second, or `number` over [begin, end)); 0 when it says none of these."""
    get = el.get
    try:
        if get("vehsPerHour") is not None:
            return float(get("vehsPerHour") or 0) / 3600.0
        if get("period") is not None:
            period = str(get("period"))
            period = period[len("exp("):-1] if period.startswith("exp(") else period
            return 1.0 / float(period) if float(period) > 0 else 0.0
        if get("probability") is not None:
            return float(get("probability") or 0)
        if get("number") is not None:
            span = float(get("end") or 0) - float(get("begin") or 0)
            return float(get("number") or 0) / span if span > 0 else 0.0
    except ValueError:
        return 0.0
    return 0.0


def departures(paths: Sequence[str], t0: float, t1: float) -> Departures:
    """The vehicles (`<vehicle>`, `<trip>`, `<flow>`) of route files `paths` departing in
    [t0, t1) of SUMO's clock; departures that are not times (`triggered`) are left out."""
    count = 0.0
    first: float | None = None
    last: float | None = None
    for path in paths:
        for _, el in ET.iterparse(path):
            if el.tag in ("vehicle", "trip"):
                try:
                    t = float(el.get("depart") or "nan")
                except ValueError:
                    t = math.nan
                if math.isfinite(t):
                    count += 1.0 if t0 <= t < t1 else 0.0
                    first = t if first is None else min(first, t)
                    last = t if last is None else max(last, t)
            elif el.tag == "flow":
                try:
                    b, e = float(el.get("begin") or 0), float(el.get("end") or math.inf)
                except ValueError:
                    continue
                count += _flow_rate(el) * max(0.0, min(e, t1) - max(b, t0))
                first = b if first is None else min(first, b)
                last = e if last is None else max(last, e)
            if el.tag in ("vehicle", "trip", "flow", "person", "container"):
                el.clear()
    return Departures(count, first, last)


def route_file_facts(path: str, field: str) -> tuple[set[str], list[tuple[str, str]]]:
    """(vType ids, [(edge, what uses it)]) of a route or additional file; errors name `field`."""
    root = read_xml(path, field)
    vtypes: set[str] = set()
    used: list[tuple[str, str]] = []
    # SUMO reads route files in one pass and drops a vehicle that departs before the one above
    # it (with a warning at run time): an unsorted file is an error here.
    last: tuple[float, str] | None = None
    for el in root:
        if el.tag not in ("vehicle", "trip", "flow", "person", "container"):
            continue
        depart = el.get("depart") if el.tag != "flow" else el.get("begin")
        try:
            t = float(depart) if depart is not None else None
        except ValueError:
            t = None  # "triggered" and the like: not ordered by time
        if t is not None:
            if last is not None and t < last[0]:
                raise ConfigError(field,
                                  f"{path} is not sorted by departure time: {el.tag} `{el.get('id')}` "
                                  f"departs at {t:g} s after {last[1]} at {last[0]:g} s (SUMO would drop it); "
                                  "sort it, e.g. with SUMO's tools/route/sort_routes.py")
            last = (t, f"{el.tag} `{el.get('id')}`")
    for el in root.iter():
        el_id = el.get("id")
        if el.tag in ("vType", "vTypeDistribution") and el_id:
            vtypes.add(el_id)
        edges = el.get("edges")
        if el.tag == "route" and edges:
            used += [(e, f"route `{el_id or '(embedded)'}`") for e in edges.split()]
        if el.tag in ("trip", "flow", "vehicle"):
            for key in ("from", "to"):
                edge = el.get(key)
                if edge:
                    used.append((edge, f"{el.tag} `{el_id}` {key}"))
            for e in (el.get("via") or "").split():
                used.append((e, f"{el.tag} `{el_id}` via"))
    return vtypes, used


class Demand:
    """The demand of one adapter: its route files, flows, random trips and parameters."""

    def __init__(self, cfg: Config, parameters: Config) -> None:
        self.route_files: list[str] = [str(p) for p in cfg["route_files"]]
        self.flows: list[Config] = list(cfg["flows"])
        self.random_trips: Config | None = cfg.get("random_trips")
        self.scale: float | str = cfg["scale"]
        self._params = {name: parameters[name] for name in sorted(parameters)}
        self.vtypes = set(SUMO_VTYPES)
        """Vehicle types the route files define, and SUMO's own."""
        if self.random_trips is not None:
            for a in self.random_trips["args"]:
                if str(a).split("=", 1)[0] in _RANDOM_TRIPS_OWNED:
                    raise ConfigError("demand.random_trips.args",
                                      f"{a} is set by the adapter (the seed from the episode, the rest from the "
                                      "random_trips fields); leave it out")

    def check(self, net: Network) -> None:
        """What only the network can tell: the edges and vehicle types the demand names exist,
        and a flow's edges lead from one to the next (libsumo runs the network)."""
        for i, p in enumerate(self.route_files):
            field = f"demand.route_files[{i}]"
            vt, used = route_file_facts(p, field)
            self.vtypes |= vt
            for e, what in used:
                if e not in net.edges:
                    raise ConfigError(field, f"{os.path.basename(p)}: {what} uses edge `{e}`, which the network "
                                             "does not have")
        for p in net.cfg_routes + net.cfg_additionals:
            if os.path.isfile(p):
                self.vtypes |= route_file_facts(p, "network.sumocfg")[0]
        for i, f in enumerate(self.flows):
            where = f"demand.flows[{i}]"
            if f["vehicle_type"] and f["vehicle_type"] not in self.vtypes:
                raise ConfigError(f"{where}.vehicle_type", f"no vType `{f['vehicle_type']}` in the route files")
            if f["route"]:
                for e in f["route"]:
                    if e not in net.edges:
                        raise ConfigError(f"{where}.route", f"no edge `{e}` in the network")
                for a, b in itertools.pairwise(f["route"]):
                    if b not in net.successors(a):
                        raise ConfigError(f"{where}.route", f"edge `{a}` does not lead to `{b}`")
                continue
            chain = [("from", f["from"]), *((f"via[{k}]", e) for k, e in enumerate(f["via"])), ("to", f["to"])]
            for key, e in chain:
                if e not in net.edges:
                    raise ConfigError(f"{where}.{key}", f"no edge `{e}` in the network")
            for (_, a), (kb, b) in itertools.pairwise(chain):
                if not libsumo.simulation.findRoute(a, b).edges:
                    raise ConfigError(f"{where}.{kb}", f"no route from `{a}` to `{b}` in the network")

    def blame(self, message: str) -> str | None:
        """The `[env.sumo.demand]` field a message of SUMO's that refused an episode is about
        (None: none of them), from the file or the ids it names: a flow of `flows` (its rate when
        SUMO says the rate is wrong), or the route file that names the file, vehicle, flow or
        route."""
        ids = set(re.findall(r"'([^']+)'", message))
        for k, f in enumerate(self.flows):
            if f["id"] in ids:
                rate = any(w in message for w in ("repetition rate", "vehsPerHour", "period", "probability"))
                return f"demand.flows[{k}]" + (".vehicles_per_hour" if rate else "")
        for i, p in enumerate(self.route_files):
            if p in message or os.path.basename(p) in message:
                return f"demand.route_files[{i}]"
        for i, p in enumerate(self.route_files):
            try:
                opener = gzip.open if p.endswith(".gz") else open
                with opener(p, "rt", errors="replace") as fh:
                    text = fh.read()
            except OSError:
                continue
            if any(f'id="{x}"' in text or f"id='{x}'" in text for x in ids):
                return f"demand.route_files[{i}]"
        return None

    def draw(self, rng: np.random.Generator) -> tuple[dict[str, float], int]:
        """An episode's parameters ({name: value}, drawn in name order) and its random trips'
        seed (0 without random trips), from `rng`."""
        out: dict[str, float] = {}
        for name, p in self._params.items():
            rng_range = p.get("range")
            if rng_range is not None:
                out[name] = float(rng.uniform(rng_range[0], rng_range[1]))
            else:
                choice = p["choice"]
                out[name] = choice[int(rng.integers(len(choice)))]
        rt_seed = int(rng.integers(0, 2**31)) if self.random_trips else 0
        return out, rt_seed

    def files(self, net: Network, tmp: str, params: Mapping[str, float], rt_seed: int, begin: float,
              horizon_end: float) -> list[str]:
        """The route files of one episode (the sumocfg's, the scenario's, then the flows and
        random trips written into `tmp`)."""
        routes = list(net.cfg_routes) + list(self.route_files)
        if self.flows:
            path = os.path.join(tmp, "flows.rou.xml")
            with open(path, "w") as fh:
                fh.write(flows_to_routes(self.flows, params, horizon_end))
            routes.append(path)
        if self.random_trips:
            routes.append(self._random_trips_file(net, tmp, rt_seed, begin, horizon_end))
        return routes

    def scale_of(self, params: Mapping[str, float]) -> float:
        """`demand.scale` in an episode."""
        return resolve(self.scale, params)

    def _random_trips_file(self, net: Network, tmp: str, seed: int, begin: float, horizon_end: float) -> str:
        rt = self.random_trips
        assert rt is not None
        out = os.path.join(tmp, "random.trips.xml")
        cmd = [*python_tool("randomTrips.py"), "-n", net.net_file, "-o", out, "--seed", str(seed),
               "-b", fmt(begin), "-e", fmt(horizon_end), "-p", repr(float(rt["period"])),
               "--fringe-factor", repr(float(rt["fringe_factor"])),
               "--min-distance", repr(float(rt["min_distance"])),
               "--prefix", "rt"]
        extra = [str(a) for a in rt["args"]]
        if "--validate" not in extra:
            cmd.append("--validate")  # drops trips without a route (SUMO would stop on them)
        run_tool(cmd + extra, "demand.random_trips", tmp)
        return out
