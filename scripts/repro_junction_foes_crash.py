"""A plain-libsumo reproduction of a crash in `vehicle.getJunctionFoes`, ready to report upstream.

On a 5-arm spider network from `netgenerate --spider` with `randomTrips.py` demand, calling
`libsumo.vehicle.getJunctionFoes(v, 100.0)` for every vehicle on the road after each step
kills the process with a segmentation fault (SUMO 1.28, measured), with no TraCIException to
catch. The learning vehicles' shield and their `conflicts` observation make that call.

The simulation runs in a child process, which prints the call it is about to make (vehicle,
lane, position, time) before making it, so the last line before the crash names the call that
crashed. The parent prints the network, the SUMO version, the child's exit and that call.

    .venv/bin/python scripts/repro_junction_foes_crash.py [--arms 5] [--seed 1] [--end 600]
    .venv/bin/python scripts/repro_junction_foes_crash.py --net city.net.xml --routes city.rou.xml

Exit status: 0 when the child crashed (reproduced), 1 when the whole simulation ran cleanly.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile


def sumo_home() -> str:
    """SUMO's installation: the eclipse-sumo wheel of the venv, else $SUMO_HOME."""
    try:
        import sumo  # type: ignore[import-not-found,import-untyped,unused-ignore]

        home: str = sumo.SUMO_HOME
        return home
    except ImportError:
        return os.environ["SUMO_HOME"]


def build(workdir: str, arms: int, seed: int, end: int) -> tuple[str, str]:
    """The spider network and its random trips, written into `workdir`."""
    home = sumo_home()
    net = os.path.join(workdir, "spider.net.xml")
    trips = os.path.join(workdir, "trips.rou.xml")
    subprocess.run([os.path.join(home, "bin", "netgenerate"), "--spider", f"--spider.arm-number={arms}",
                    "-o", net], check=True, capture_output=True)
    subprocess.run([sys.executable, os.path.join(home, "tools", "randomTrips.py"), "-n", net, "-o", trips,
                    "--seed", str(seed), "-e", str(end), "-p", "2", "--validate"],
                   check=True, capture_output=True, env=dict(os.environ, SUMO_HOME=home))
    return net, trips


def child(net: str, trips: str, end: int, distance: float) -> None:
    """The simulation: getJunctionFoes for every vehicle on the road after every step."""
    import libsumo

    libsumo.start(["sumo", "-n", net, "-r", trips, "--no-step-log", "--no-warnings", "--end", str(end)])
    print(f"sumo {libsumo.getVersion()[1]}", flush=True)
    calls = 0
    while libsumo.simulation.getMinExpectedNumber() > 0 and libsumo.simulation.getTime() < end:
        libsumo.simulationStep()
        t = libsumo.simulation.getTime()
        for v in libsumo.vehicle.getIDList():
            lane = libsumo.vehicle.getLaneID(v)
            if not lane:
                continue
            pos = libsumo.vehicle.getLanePosition(v)
            print(f"call getJunctionFoes({v!r}, {distance}) on lane {lane} at {pos:.1f} m, t = {t:.0f} s", flush=True)
            libsumo.vehicle.getJunctionFoes(v, distance)
            calls += 1
    print(f"ran to t = {libsumo.simulation.getTime():.0f} s with {calls} calls and no crash", flush=True)
    libsumo.close()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--arms", type=int, default=5, help="arms of the spider network")
    parser.add_argument("--seed", type=int, default=1, help="randomTrips.py's seed")
    parser.add_argument("--end", type=int, default=600, help="simulated seconds")
    parser.add_argument("--distance", type=float, default=100.0, help="getJunctionFoes' distance (m)")
    parser.add_argument("--net", help="a network of your own instead of the spider (with --routes)")
    parser.add_argument("--routes", help="its route file")
    parser.add_argument("--child", nargs=2, metavar=("NET", "TRIPS"), help=argparse.SUPPRESS)
    a = parser.parse_args()
    if a.child:
        child(a.child[0], a.child[1], a.end, a.distance)
        return 0
    if bool(a.net) != bool(a.routes):
        parser.error("--net and --routes go together")
    with tempfile.TemporaryDirectory(prefix="junction-foes-") as d:
        net, trips = (os.path.abspath(a.net), os.path.abspath(a.routes)) if a.net else build(d, a.arms, a.seed, a.end)
        proc = subprocess.run([sys.executable, __file__, "--end", str(a.end), "--distance", str(a.distance),
                               "--child", net, trips], capture_output=True, text=True)
        lines = proc.stdout.strip().splitlines()
        version = lines[0] if lines else "sumo (did not start)"
        made = (f"netgenerate --spider --spider.arm-number={a.arms}; demand: randomTrips.py --seed {a.seed} "
                f"-e {a.end} -p 2")
        print(f"network: {f'{net}; routes: {trips}' if a.net else made}; {version}")
        if proc.returncode < 0:
            name = signal.Signals(-proc.returncode).name
            print(f"the simulation was killed by {name} in the last call it announced:")
            print(f"  {lines[-1] if len(lines) > 1 else '(none)'}")
            return 0
        print(lines[-1] if lines else proc.stderr.strip()[-500:])
        return 1


if __name__ == "__main__":
    sys.exit(main())
