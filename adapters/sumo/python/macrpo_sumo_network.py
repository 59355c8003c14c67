"""The road network of the SUMO adapter and SUMO's command line: where the network comes from
(`[env.sumo.network]`: a file, a sumocfg, or netgenerate or netconvert run into the adapter's
temp dir), the probe that loads it with SUMO before libsumo does, its facts (edges, which edge
leads to which), and the options the adapter sets on every load.

Choices made here where SUMO leaves the behaviour open:
- The adapter's simulation fields override the same options of a sumocfg; sumo_args may not
  set the options the adapter owns (--step-length, --seed, ...; error naming the field).
- SUMO's --waiting-time-memory is set to the episode length (unless sumo_args set it), so the
  accumulated waiting time is the whole episode's (SUMO forgets after 100 s by default).
"""

from __future__ import annotations

import os
import subprocess

import libsumo

from macrpo_adapter import ConfigError, ConfigFileError
from macrpo_sumo_common import (
    SUMO_HOME,
    Config,
    Stderr,
    binary,
    fmt,
    read_xml,
    run_tool,
    sumo_message,
    user_options,
)

_OUTPUT_OPTIONS = {"-o", "--output-file", "--output"}


def simulation_options(sim: Config, step_length: float, episode_s: float, quiet: bool) -> list[tuple[str, str]]:
    """The SUMO options of `[env.sumo.simulation]` (and the adapter's own) for every load, as
    (option, value); `episode_s`: warm-up plus horizon; `quiet`: SUMO's warnings off (learning
    vehicles collide and brake hard by design, and SUMO would warn of each)."""
    opts = [("--step-length", repr(step_length)),
            ("--time-to-teleport", repr(float(sim["time_to_teleport"]))),
            ("--collision.action", str(sim["collision_action"])),
            ("--collision.check-junctions", "true" if sim["collision_check_junctions"] else "false"),
            ("--max-depart-delay", repr(float(sim["max_depart_delay"]))),
            ("--no-step-log", "true"),
            # Arrived vehicles stay queryable for one step: their final time loss is exact.
            ("--keep-after-arrival", repr(step_length)),
            # Accumulated waiting time over the whole episode (SUMO's default forgets after 100 s).
            ("--waiting-time-memory", repr(max(100.0, episode_s + step_length)))]
    if quiet:
        # `--no-warnings false` in sumo_args brings them back.
        opts.append(("--no-warnings", "true"))
    return opts


def _split_files(value: str, base: str) -> list[str]:
    return [p if os.path.isabs(p) else os.path.normpath(os.path.join(base, p))
            for p in value.replace(",", " ").split() if p]


class Network:
    """The network of one adapter: made (netgenerate, netconvert) or read (net_file, sumocfg)
    when constructed; `start` loads it in libsumo and reads its facts."""

    def __init__(self, cfg: Config, tmp: str) -> None:
        self._tmp = tmp
        self.sumocfg: str | None = None
        """The sumocfg the scenario brings, whose own inputs are used, or None."""
        self.cfg_begin = 0.0
        """The sumocfg's begin time (s)."""
        self.cfg_routes: list[str] = []
        """The sumocfg's route files and additional files (vTypes)."""
        self.cfg_additionals: list[str] = []
        self.edges: set[str] = set()
        """The network's edge ids (internal edges left out), once started."""
        self._succ: dict[str, set[str]] = {}
        out = os.path.join(tmp, "net.net.xml")
        if cfg["net_file"]:
            self.net_file = str(cfg["net_file"])
            self.field = "network.net_file"
        elif cfg["sumocfg"]:
            self._read_sumocfg(str(cfg["sumocfg"]))
            self.field = "network.sumocfg"
        elif cfg["netgenerate"]:
            args = list(cfg["netgenerate"])
            if user_options(args) & _OUTPUT_OPTIONS:
                raise ConfigError("network.netgenerate", "leave out the output file; the adapter writes it")
            run_tool([binary("netgenerate"), *args, "-o", out], "network.netgenerate", tmp)
            self.net_file = out
            self.field = "network.netgenerate"
        else:
            extra = list(cfg["netconvert"])
            if user_options(extra) & _OUTPUT_OPTIONS:
                raise ConfigError("network.netconvert", "leave out the output file; the adapter writes it")
            cmd = [binary("netconvert"), "-n", str(cfg["nodes"]), "-e", str(cfg["edges"])]
            if cfg["connections"]:
                cmd += ["-x", str(cfg["connections"])]
            run_tool(cmd + extra + ["-o", out], "network.nodes", tmp)
            self.net_file = out
            self.field = "network.nodes"

    def _read_sumocfg(self, path: str) -> None:
        root = read_xml(path, "network.sumocfg")
        base = os.path.dirname(os.path.abspath(path))
        values: dict[str, str] = {}
        for el in root.iter():
            value = el.get("value")
            if value is not None:
                values[el.tag] = value
        net = _split_files(values.get("net-file", ""), base)
        if len(net) != 1:
            raise ConfigError("network.sumocfg", f"{path} names no net-file (or several)")
        if not os.path.isfile(net[0]):
            raise ConfigFileError("network.sumocfg", f"its net-file {net[0]} does not exist")
        self.net_file = net[0]
        self.cfg_routes = _split_files(values.get("route-files", ""), base)
        self.cfg_additionals = _split_files(values.get("additional-files", ""), base)
        self.sumocfg = path
        try:
            self.cfg_begin = float(values.get("begin", 0) or 0)
        except ValueError:
            raise ConfigError("network.sumocfg", f"begin `{values.get('begin')}` is not seconds") from None

    def base_args(self) -> list[str]:
        """SUMO's arguments for the network (the sumocfg, with its own inputs, or the net file)."""
        return ["-c", self.sumocfg] if self.sumocfg else ["-n", self.net_file]

    def _check_net_xml(self) -> None:
        """A user's network file is well-formed XML with a <net> root (SUMO crashes on some
        broken networks instead of reporting them)."""
        root = read_xml(self.net_file, self.field)
        if root.tag != "net":
            raise ConfigError(self.field,
                              f"{self.net_file} is not a SUMO network (its root is <{root.tag}>, not <net>)")

    def start(self) -> None:
        """Checks the network with the sumo binary in a subprocess (a network SUMO cannot read
        may crash the process that loads it), then libsumo.start on the network alone (a
        sumocfg with its own inputs): the network's facts are read from it."""
        what = self.sumocfg or self.net_file
        if self.field in ("network.net_file", "network.sumocfg"):
            self._check_net_xml()
        cmd = [binary("sumo"), *self.base_args(), "--no-step-log", "true", "--end", fmt(self.cfg_begin)]
        proc = subprocess.run(cmd, capture_output=True, text=True, env=dict(os.environ, SUMO_HOME=SUMO_HOME),
                              cwd=self._tmp)
        if proc.returncode != 0:
            text = proc.stderr or proc.stdout
            msg = sumo_message(text, "") or (f"SUMO crashed (signal {-proc.returncode})" if proc.returncode < 0
                                            else f"exit status {proc.returncode}")
            raise ConfigError(self.field, f"SUMO cannot load {what}: {msg}")
        exc: Exception | None = None
        with Stderr() as err:
            try:
                libsumo.start(["sumo", *self.base_args(), "--no-step-log", "true"])
            except Exception as e:  # noqa: BLE001 - reported with SUMO's own message
                exc = e
        if exc is not None:
            raise ConfigError(self.field, f"SUMO cannot load {what}: {sumo_message(err.text, exc)}")
        self.edges = {e for e in libsumo.edge.getIDList() if not e.startswith(":")}

    def restart(self) -> None:
        """Starts libsumo on the network again (a failed load leaves it unusable: a step would
        crash the process)."""
        with Stderr():
            try:
                libsumo.start(["sumo", *self.base_args(), "--no-step-log", "true"])
            except Exception:  # noqa: BLE001 - the load error is what is reported
                pass

    def successors(self, edge: str) -> set[str]:
        """The edges `edge` leads to."""
        s = self._succ.get(edge)
        if s is None:
            s = set()
            for k in range(libsumo.edge.getLaneNumber(edge)):
                for link in libsumo.lane.getLinks(f"{edge}_{k}"):
                    s.add(libsumo.lane.getEdgeID(link[0]))
            self._succ[edge] = s
        return s
