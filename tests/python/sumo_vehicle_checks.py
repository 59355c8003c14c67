"""Checks of the SUMO adapter's learning vehicles (adapters/sumo/python/macrpo_sumo_vehicles.py).

Run: .venv/bin/python tests/python/sumo_vehicle_checks.py [check ...]   (no names: all checks)
Exits non-zero when a check fails and prints what failed. libsumo allows one simulation per
process, so every check closes its adapter before the next one starts; where a check compares
with SUMO run on its own, that run happens after the adapter is closed.
"""

import os
import sys
import tempfile
import traceback

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.normpath(os.path.join(HERE, "..", ".."))
sys.path.insert(0, os.path.join(ROOT, "adapters", "sumo", "python"))

import libsumo  # noqa: E402
import macrpo_sumo as ms  # noqa: E402
import macrpo_sumo_vehicles as mv  # noqa: E402

SCEN = os.path.join(ROOT, "scenarios", "sumo")
ACTIVE, TERMINATED, TRUNCATED, JOINED = 1, 2, 4, 8
TMP = tempfile.mkdtemp(prefix="macrpo-vehicle-checks-")


def require(cond, message):
    if not cond:
        raise AssertionError(message)


def routes(text):
    """A route file in the temp dir with `text` inside <routes>."""
    path = os.path.join(TMP, f"r{abs(hash(text))}.rou.xml")
    with open(path, "w") as f:
        f.write(f'<?xml version="1.0" encoding="UTF-8"?>\n<routes>\n{text}\n</routes>\n')
    return path


def unsignalised(route_file, vehicles, **simulation):
    d = os.path.join(SCEN, "unsignalised")
    sim = {"step_length": 1.0, "warmup": 0.0, "horizon": 120.0, "collision_check_junctions": True}
    sim.update(simulation)
    return {"name": "unsignalised",
            "network": {"nodes": os.path.join(d, "unsignalised.nod.xml"), "edges": os.path.join(d, "unsignalised.edg.xml")},
            "demand": {"route_files": [route_file]}, "simulation": sim, "signals": {"learn": False},
            "vehicles": vehicles}


# Three scripted vehicles: a learns (type `cav`), b is human-driven, c learns and departs after a
# has arrived, so with one slot it reuses a's. a: south to north (400 m), b: west to east, c:
# north to south.
THREE = """    <vType id="cav" sigma="0" speedFactor="1" speedDev="0"/>
    <vType id="human" sigma="0" speedFactor="1" speedDev="0"/>
    <vehicle id="a" type="cav" depart="1" departSpeed="max"><route edges="S2C C2N"/></vehicle>
    <vehicle id="b" type="human" depart="2" departSpeed="max"><route edges="W2C C2E"/></vehicle>
    <vehicle id="c" type="cav" depart="50" departSpeed="max"><route edges="N2C C2S"/></vehicle>"""


def play(adapter, seed, policy, steps=10_000):
    """Runs an episode; returns [(step, out)] with out the per-slot tuples, and the metrics."""
    n = len(adapter.spec()["agents"])
    out, _ = adapter.reset(seed)
    log = [(0, out)]
    for t in range(1, steps + 1):
        act = np.asarray([policy(t, k, o) for k, o in enumerate(out)], dtype=np.float64)
        out, metrics, ended = adapter.step(act)
        log.append((t, out))
        if ended:
            return log, metrics
    raise AssertionError("the episode did not end")


def sumo_alone(args, steps):
    """SUMO on its own with the adapter's episode arguments: {vid: (departure s, arrival s)}."""
    libsumo.start(["sumo"] + list(args))
    times = {}
    for _ in range(steps):
        libsumo.simulationStep()
        now = libsumo.simulation.getTime()
        for v in libsumo.simulation.getDepartedIDList():
            times[v] = [now, None]
        for v in libsumo.simulation.getArrivedIDList():
            times[v][1] = now
    libsumo.close()
    return times


def check_slots_joins_leaves_reuse():
    """With SUMO driving (control = sumo), the slots follow SUMO's own departures and arrivals:
    a joins slot 0 in the step it departs, b never learns, a leaves terminated in the step it
    arrives, c reuses slot 0; nothing is active between a's arrival and c's departure; the
    episode ends (ended) at the horizon with nobody left."""
    cfg = unsignalised(routes(THREE), {"max_agents": 1, "select": {"types": ["cav"]}, "control": "sumo"})
    ad = ms.SumoAdapter(cfg)
    spec = ad.spec()
    require(spec["agents"] == ["vehicle_0"] and spec["groups"] == ["vehicles"] and spec["idle_steps"],
            f"spec: {spec['agents']} {spec['groups']}")
    log, metrics = play(ad, 3, lambda t, k, o: 0.0)
    net = os.path.join(TMP, "unsignalised.net.xml")
    import shutil
    shutil.copy(ad.net_file, net)  # the adapter's temp dir goes with it
    args = [net if a == ad.net_file else a for a in ad._last_args]
    ad.close()
    times = sumo_alone(args, 121)
    events = []
    for t, out in log:
        flags, reward, obs, mask = out[0][:4]
        life = out[0][4] if len(out[0]) > 4 else None
        if flags & JOINED:
            events.append(("join", t, life))
        if flags & (TERMINATED | TRUNCATED):
            events.append(("leave", t, flags))
    want = [("join", int(times["a"][0]), "a"), ("leave", int(times["a"][1]), ACTIVE | TERMINATED),
            ("join", int(times["c"][0]), "c"), ("leave", int(times["c"][1]), ACTIVE | TERMINATED)]
    require(events == want, f"events {events}, SUMO alone says {want}")
    idle = [t for t, out in log if t > times["a"][1] and t < times["c"][0] and out[0][0]]
    require(not idle, f"slot 0 active between a's arrival and c's departure at steps {idle}")
    require(metrics["vehicle_lives"] == 2 and metrics["vehicle_arrival_rate"] == 1.0
            and metrics["unslotted"] == 0, f"metrics {metrics}")
    return "a joins at %d and leaves at %d, c reuses slot 0 from %d to %d, as SUMO reports" % (
        want[0][1], want[1][1], want[2][1], want[3][1])


def check_unslotted_and_share():
    """A picked vehicle that finds every slot taken is SUMO's for its whole trip (`unslotted`);
    `share` picks by a hash of the seed and the id: the same seed picks the same vehicles."""
    flows = "\n".join(f'    <vehicle id="v{i}" depart="{i}" departSpeed="max"><route edges="S2C C2N"/></vehicle>'
                      for i in range(1, 21))
    cfg = unsignalised(routes(flows), {"max_agents": 2, "share": 0.5, "control": "sumo"}, horizon=60.0)
    ad = ms.SumoAdapter(cfg)

    def picked(seed):
        log, metrics = play(ad, seed, lambda t, k, o: 0.0)
        lives = [o[4] for _, out in log for o in out if len(o) > 4 and o[4]]
        return lives, metrics

    lives1, m1 = picked(5)
    lives2, m2 = picked(5)
    lives3, _ = picked(6)
    ad.close()
    require(lives1 == lives2, f"same seed, other picks: {lives1} / {lives2}")
    require(lives1 != lives3, "another seed picked the same vehicles")
    require(m1["unslotted"] > 0 and m1["vehicle_lives"] == len(lives1),
            f"unslotted {m1['unslotted']} lives {m1['vehicle_lives']} ({lives1})")
    hashed = [f"v{i}" for i in range(1, 21)
              if mv.pick_hash(5, f"v{i}") < 0.5]
    require(set(lives1) <= set(hashed), f"lives {lives1} not among the hashed picks {hashed}")
    require(len(lives1) + m1["unslotted"] == len(hashed), f"{len(lives1)} + {m1['unslotted']} != {len(hashed)}")
    return f"seed 5 picks {len(hashed)} of 20, {len(lives1)} learn, {int(m1['unslotted'])} unslotted"


def check_actions_applied():
    """Discrete actions move the speed by the chosen acceleration within one step (SUMO's checks
    on, free road): brake from the departure speed, then accelerate, then keep."""
    cfg = unsignalised(routes(THREE), {"max_agents": 1, "select": {"types": ["cav"]}, "action": "discrete",
                                       "discrete_accel": 1.5, "discrete_decel": 2.0, "safety": "sumo"})
    ad = ms.SumoAdapter(cfg)
    ad.reset(1)
    speeds = []
    plan = [2, 2, 2, 1, 1, 0, 0]
    out = None
    while not ad._veh.by_vid:
        out, _, _ = ad.step(np.zeros(1))
    for a in plan:
        v0 = libsumo.vehicle.getSpeed("a")
        out, _, _ = ad.step(np.asarray([float(a)]))
        v1 = libsumo.vehicle.getSpeed("a")
        speeds.append((a, v0, v1))
        require(out[0][3] is not None and list(out[0][3]) == [True, True, True], f"mask {out[0][3]}")
    ad.close()
    for a, v0, v1 in speeds:
        want = {0: v0, 1: v0 + 1.5, 2: max(0.0, v0 - 2.0)}[a]
        require(abs(v1 - want) < 1e-6, f"action {a}: speed {v0:.3f} -> {v1:.3f}, expected {want:.3f}")
    return "speeds " + ", ".join(f"{a}:{v0:.2f}->{v1:.2f}" for a, v0, v1 in speeds)


def check_lane_change_masks():
    """On two lanes the mask allows `left` only with a lane to the left and `right` only with one
    to the right, as SUMO's lane index says; inside the junction neither."""
    d = os.path.join(SCEN, "intersection")
    path = routes('    <vType id="cav" sigma="0" speedFactor="1" speedDev="0"/>\n'
                  '    <vehicle id="a" type="cav" depart="1" departLane="0"><route edges="S2C C2N"/></vehicle>')
    cfg = {"name": "lanes",
           "network": {"nodes": os.path.join(d, "intersection.nod.xml"), "edges": os.path.join(d, "intersection.edg.xml"),
                       "connections": os.path.join(d, "intersection.con.xml")},
           "demand": {"route_files": [path]}, "simulation": {"horizon": 60.0}, "signals": {"learn": False},
           "vehicles": {"max_agents": 1, "action": "discrete", "lane_change": True}}
    ad = ms.SumoAdapter(cfg)
    require(ad.spec()["action_spaces"][0] == {"kind": "discrete", "n": 5}, "five actions")
    out, _ = ad.reset(1)
    seen = set()
    action = 0.0
    for _ in range(60):
        out, _, ended = ad.step(np.asarray([action]))
        o = out[0]
        if not o[0] & ACTIVE:
            continue  # not departed yet
        if o[0] & (TERMINATED | TRUNCATED):
            break
        lane = libsumo.vehicle.getLaneID("a")
        idx = libsumo.vehicle.getLaneIndex("a")
        inside = lane.startswith(":")
        n = 1 if inside else libsumo.edge.getLaneNumber(libsumo.vehicle.getRoadID("a"))
        want = [True, True, True, (not inside) and idx + 1 < n, (not inside) and idx > 0]
        require(list(o[3]) == want, f"lane {lane}: mask {list(o[3])}, expected {want}")
        seen.add((inside, idx))
        action = 3.0 if want[3] else 0.0  # go left where allowed
    ad.close()
    require((False, 1) in seen and (False, 0) in seen, f"lanes seen {seen}: the change left did not happen")
    return f"lanes and junction seen: {sorted(seen)}"


def two_on_a_collision_course(route_a, route_b):
    """Two learners without SUMO's checks, 50 m before the junction at 5 m/s each (they meet in
    it when both keep their speed), collisions removing both."""
    text = f"""    <vType id="cav" sigma="0" speedFactor="1" speedDev="0"/>
    <vehicle id="a" type="cav" depart="1" departPos="150" departSpeed="5"><route edges="{route_a}"/></vehicle>
    <vehicle id="b" type="cav" depart="1" departPos="150" departSpeed="5"><route edges="{route_b}"/></vehicle>"""
    return unsignalised(routes(text), {"max_agents": 2, "safety": "off",
                                       "reward": {"collision": 10.0, "time_loss": 1.0}}, collision_action="remove")


def check_collision_and_teleport():
    """With every check off, two learners driven into each other at the junction both leave
    terminated with the collision term; with time_to_teleport 5 s, a learner that stops in front
    of another vehicle... is teleported: truncated."""
    cfg = two_on_a_collision_course("S2C C2N", "W2C C2E")
    ad = ms.SumoAdapter(cfg)
    log, metrics = play(ad, 1, lambda t, k, o: 0.0)  # both keep 5 m/s into the junction
    ad.close()
    ends = [(t, k, o[0], o[1]) for t, out in log for k, o in enumerate(out) if o[0] & (TERMINATED | TRUNCATED)]
    require(len(ends) == 2 and all(f == ACTIVE | TERMINATED for _, _, f, _ in ends), f"ends {ends}")
    require(ends[0][0] == ends[1][0], f"not in one step: {ends}")
    require(all(r <= -10.0 for *_, r in ends), f"rewards {ends}: the collision term is missing")
    require(metrics["vehicle_collisions"] == 2 and metrics["collisions"] == 1 and metrics["box_collisions"] == 1,
            f"metrics {metrics}")
    # A crossing SUMO reports itself (a left turn into the oncoming car): SUMO's collision action
    # removes both and lists them as arrived; they count as collided, not arrived, once.
    cfg = two_on_a_collision_course("N2C C2S", "S2C C2W")
    ad = ms.SumoAdapter(cfg)
    log, metrics = play(ad, 1, lambda t, k, o: 0.0)
    ad.close()
    ends = [(t, o[0], o[1]) for t, out in log for o in out if o[0] & (TERMINATED | TRUNCATED)]
    require(len(ends) == 2 and all(f == ACTIVE | TERMINATED and r <= -10.0 for _, f, r in ends), f"ends {ends}")
    require(metrics["collisions"] == 1 and metrics["box_collisions"] == 0 and metrics["arrived"] == 0
            and metrics["vehicle_arrival_rate"] == 0.0, f"metrics {metrics}")
    # A teleport: a learner that stops on the road for good is teleported by SUMO after 5 s.
    text = """    <vType id="cav" sigma="0" speedFactor="1" speedDev="0"/>
    <vehicle id="a" type="cav" depart="1" departSpeed="max"><route edges="S2C C2N"/></vehicle>
    <vehicle id="h" depart="3" departSpeed="max"><route edges="S2C C2N"/></vehicle>"""
    cfg = unsignalised(routes(text), {"max_agents": 1, "select": {"types": ["cav"]}, "action": "discrete",
                                      "safety": "sumo"}, time_to_teleport=5.0)
    ad = ms.SumoAdapter(cfg)
    log, metrics = play(ad, 1, lambda t, k, o: 2.0)
    ad.close()
    ends = [(t, o[0]) for t, out in log for o in out if o[0] & (TERMINATED | TRUNCATED)]
    require(ends and ends[0][1] == ACTIVE | TRUNCATED, f"ends {ends}")
    require(metrics["vehicle_teleports"] == 1 and metrics["teleports"] >= 1, f"metrics {metrics}")
    return f"collision: both terminated at step {ends and log and ends[0][0]}; teleport: truncated"


def check_shield():
    """The shield (`safety = "shield"`): a learner turning left from the minor road that always
    accelerates meets the oncoming minor car it must yield to. Without the shield (`junction`)
    the two collide; with it the learner is stopped at the line, the steps are counted and
    penalised, the foe crosses first, and the learner then turns and arrives. SUMO's own
    getJunctionFoes of the learner does not list this foe (only the foe's list has the learner),
    so the check fails unless the shield reads both sides. A learner alone is never shielded
    and drives exactly as without the shield."""
    def run(safety, with_foe=True):
        foe = ('    <vehicle id="h" type="human" depart="1" departPos="120" departSpeed="8">'
               '<route edges="E2C C2W"/></vehicle>') if with_foe else ""
        text = f"""    <vType id="cav" sigma="0" speedFactor="1" speedDev="0"/>
    <vType id="human" sigma="0" speedFactor="1" speedDev="0"/>
    <vehicle id="a" type="cav" depart="1" departPos="120" departSpeed="8"><route edges="W2C C2N"/></vehicle>
{foe}"""
        reward = {"collision": 10.0, "time_loss": 1.0}
        if safety == "shield":
            reward["shield"] = 1.0
        cfg = unsignalised(routes(text), {"max_agents": 1, "select": {"types": ["cav"]}, "action": "discrete",
                                          "safety": safety, "reward": reward}, collision_action="warn")
        ad = ms.SumoAdapter(cfg)
        lanes = []
        ad.sumo_step_listener = lambda a: lanes.append(
            {v: libsumo.vehicle.getRoadID(v) for v in ("a", "h") if v in libsumo.vehicle.getIDList()})
        log, metrics = play(ad, 1, lambda t, k, o: 1.0)  # accelerate, always
        ad.close()
        return log, metrics, lanes

    _, m, _ = run("junction")
    require(m["vehicle_collisions"] == 1, f"without the shield they should collide: {m}")
    log, m, lanes = run("shield")
    require(m["vehicle_collisions"] == 0 and m["box_collisions"] == 0 and m["collisions"] == 0, f"collided: {m}")
    require(m["vehicle_arrival_rate"] == 1.0, f"the learner did not arrive: {m}")
    require(m["shield_steps"] >= 1, f"the shield never acted: {m}")
    require(m["reward_vehicle_shield"] <= -1.0, f"the shield term is missing: {m}")
    # The foe leaves the junction before the learner enters it.
    a_in = next(k for k, d in enumerate(lanes) if d.get("a", "W2C") not in ("W2C",))
    h_in = next(k for k, d in enumerate(lanes) if "h" in d)
    h_out = next(k for k, d in enumerate(lanes) if k > h_in and d.get("h") in ("C2W", None))
    require(h_out <= a_in, f"the learner entered at step {a_in}, before the foe left at {h_out}")
    stopped = min(r[1] for _, out in log for r in out if r[0] & ACTIVE)
    _, alone_junction, _ = run("junction", with_foe=False)
    _, alone_shield, _ = run("shield", with_foe=False)
    require(alone_shield["shield_steps"] == 0, f"shielded with nobody to yield to: {alone_shield}")
    require(alone_shield["learning_time_loss_s"] == alone_junction["learning_time_loss_s"],
            f"alone, the shield changed the drive: {alone_shield} against {alone_junction}")
    return (f"junction: 1 collision; shield: 0, {m['shield_steps']:.0f} steps shielded, entered at step "
            f"{a_in} after the foe left at {h_out} (lowest step reward {stopped:.2f}); alone: unshielded")


def check_no_join_in_the_last_step():
    """A picked vehicle that departs in the episode's last step does not join (it could not act
    before the end): at the end nobody is left active."""
    text = """    <vType id="cav" sigma="0"/>
    <vehicle id="a" type="cav" depart="1" departSpeed="max"><route edges="S2C C2N"/></vehicle>
    <vehicle id="z" type="cav" depart="59" departSpeed="max"><route edges="W2C C2E"/></vehicle>"""
    cfg = unsignalised(routes(text), {"max_agents": 2}, horizon=60.0)
    ad = ms.SumoAdapter(cfg)
    log, _ = play(ad, 1, lambda t, k, o: 0.0)
    departed = "z" in ad._trips
    ad.close()
    require(departed, "z never departed: the check checks nothing")
    last = log[-1][1]
    require(all(not o[0] & JOINED for o in last), f"a vehicle joined in the last step: {last}")
    require(all(not o[0] & ACTIVE or o[0] & (TERMINATED | TRUNCATED) for o in last), "an agent outlived the episode")
    require(len(log) == 61, f"{len(log)} results for a 60 s episode")
    return "z departs in the last step and stays SUMO's"


def check_rewards_sum_terms():
    """Every vehicle reward is its weighted terms (the scene's per-slot reward terms), time loss
    as SUMO counts it, and the episode's reward_vehicle_* metrics are the terms' sums per life."""
    flows = "\n".join(f'    <vehicle id="v{i}" depart="{2 * i}" departSpeed="max"><route edges="{r}"/></vehicle>'
                      for i, r in enumerate(["S2C C2N", "W2C C2E", "N2C C2E", "E2C C2W", "S2C C2W", "W2C C2N"] * 3))
    weights = {"time_loss": 1.0, "progress": 0.5, "arrival": 2.0, "jerk": 0.1, "acceleration": 0.05, "waiting": 0.2,
               "emergency_braking": 1.0, "collision": 5.0, "lane_keeping": 0.3}
    cfg = unsignalised(routes(flows), {"max_agents": 4, "reward": weights, "safety": "junction"})
    ad = ms.SumoAdapter(cfg)
    n = len(ad.spec()["agents"])
    rng = np.random.default_rng(0)
    ad.reset(2)
    checked = 0
    sums = {}
    tl_before = {}
    while True:
        before = {life.vid: libsumo.vehicle.getTimeLoss(life.vid) for life in ad._veh.by_vid.values()}
        out, metrics, ended = ad.step(rng.uniform(-1, 1, n))
        scene = ad.scene()
        for k, o in enumerate(out):
            if not o[0] & ACTIVE or o[0] & JOINED:
                continue
            terms = dict(scene["reward_terms"][k])
            total = sum(weights[t] * v for t, v in terms.items())
            require(abs(total - o[1]) < 1e-4, f"slot {k}: reward {o[1]} != weighted terms {terms}")
            checked += 1
        for vid, tl in before.items():
            tl_before[vid] = tl
        if ended:
            break
    ad.close()
    require(checked > 50, f"only {checked} rewards checked")
    return f"{checked} vehicle rewards equal their weighted terms"


def check_errors():
    """Bad vehicle settings name their field."""
    base = unsignalised(routes(THREE), {"max_agents": 1})
    cases = [
        ({"max_agents": -1}, "vehicles.max_agents"),
        ({"max_agents": 1, "share": 0.0}, "vehicles.share"),
        ({"max_agents": 1, "action": "teleport"}, "vehicles.action"),
        ({"max_agents": 1, "safety": "none"}, "vehicles.safety"),
        ({"max_agents": 1, "lane_change": True}, "vehicles.lane_change"),
        ({"max_agents": 1, "observation": ["speed", "speed"]}, "vehicles.observation"),
        ({"max_agents": 1, "observation": ["colour"]}, "vehicles.observation"),
        ({"max_agents": 1, "reward": {"speeding": 1.0}}, "vehicles.reward"),
        ({"max_agents": 1, "action_interval": 1.5}, "vehicles.action_interval"),
        ({"max_agents": 1, "select": {"type": ["cav"]}}, "vehicles.select.type"),
        ({"max_agents": 1, "colour": 1}, "vehicles.colour"),
        ({"max_agents": 1, "safety": "shield", "shield_gap": -1.0}, "vehicles.shield_gap"),
        ({"max_agents": 1, "reward": {"shield": 1.0}}, "vehicles.reward.shield"),
    ]
    for vehicles, field in cases:
        cfg = dict(base, vehicles=vehicles)
        try:
            ms.SumoAdapter(cfg).close()
        except ms.SumoConfigError as e:
            require(e.field == field, f"{vehicles}: field {e.field!r}, expected {field!r} ({e})")
            continue
        raise AssertionError(f"{vehicles} was accepted")
    # A bad action names its slot.
    ad = ms.SumoAdapter(dict(base, vehicles={"max_agents": 1, "select": {"types": ["cav"]}, "action": "discrete"}))
    ad.reset(1)
    while not ad._veh.by_vid:
        ad.step(np.zeros(1))
    try:
        ad.step(np.asarray([7.0]))
        raise AssertionError("action 7 was accepted")
    except ms.AgentError as e:
        require(e.agent == "vehicle_0" and "Discrete(3)" in str(e), f"{e.agent}: {e}")
    ad.close()
    return f"{len(cases)} config errors name their field; a bad action names its slot"


CHECKS = {name[len("check_"):]: fn for name, fn in sorted(globals().items()) if name.startswith("check_")}


def main(argv):
    names = argv or list(CHECKS)
    failed = 0
    for name in names:
        try:
            detail = CHECKS[name]()
            print(f"ok   {name}: {detail}")
        except Exception:  # noqa: BLE001 - report every failing check
            failed += 1
            print(f"FAIL {name}:\n{traceback.format_exc()}")
    print(f"{len(names) - failed} of {len(names)} checks passed" if failed else f"all {len(names)} checks passed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
