"""Checks of the highway-env adapter (adapters/highway/python/macrpo_highway.py).

Run: .venv/bin/python tests/python/highway_checks.py [check ...]   (no names: all checks)
Exits non-zero when a check fails and prints what failed. The reference in every comparison is
highway-env itself, made with `gymnasium.make` as its users make it.
"""

import math
import os
import sys
import traceback

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import numpy as np  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.normpath(os.path.join(HERE, "..", ".."))
sys.path.insert(0, os.path.join(ROOT, "adapters", "highway", "python"))

import gymnasium as gym  # noqa: E402
import highway_env  # noqa: E402,F401
import macrpo_highway as mh  # noqa: E402

ENV_ID = "intersection-multi-agent-v2"
ACTIVE, TERMINATED, TRUNCATED = mh.ACTIVE, mh.TERMINATED, mh.TRUNCATED
IDLE, FASTER = 1, 2


def adapter(n=3, action="discrete", remove_on_leave=True, config=None, env_id=ENV_ID):
    return mh.HighwayAdapter({"env_id": env_id, "vehicles": n, "action": action, "remove_on_leave": remove_on_leave,
                              "config": config or {}, "name": ""})


def require(cond, message):
    if not cond:
        raise AssertionError(message)


def flat(actions):
    return np.asarray(actions, dtype=np.float32).ravel()


def check_equals_highway_env():
    """With `remove_on_leave = false` a whole episode equals highway-env's own env (made as its
    users make it, stepped past its own end with the same actions: IDLE for a vehicle that
    left): observations, per-agent rewards (info["agents_rewards"]) and leaves
    (info["agents_terminated"], truncation at `duration`). With the default `remove_on_leave`
    it is equal up to and including the step of the first leave. Two, three and four vehicles."""
    compared = leaves = truncations = 0
    for remove, n, seed in [(r, n, seed) for r in (False, True) for n in (2, 3, 4) for seed in range(2)]:
        ad = adapter(n, remove_on_leave=remove)
        ref = gym.make(ENV_ID, config={"controlled_vehicles": n})
        require(ad.u.config == ref.unwrapped.config, "the adapter's highway-env config is not highway-env's default")
        rng = np.random.default_rng(seed)
        agents, _ = ad.reset(seed)
        obs, info = ref.reset(seed=seed)
        for k in range(n):
            require(np.array_equal(agents[k][2], np.asarray(obs[k], np.float32).ravel()), f"seed {seed}: reset obs {k}")
        driving = [True] * n
        first_leave = None
        for t in range(1, 40):
            acts = [int(rng.integers(3)) if driving[k] else IDLE for k in range(n)]
            agents, metrics = ad.step(flat(acts))
            obs, _, _, truncated, info = ref.step(tuple(acts))
            for k in range(n):
                if not driving[k]:
                    require(agents[k][0] == 0, f"seed {seed} step {t}: vehicle_{k} acts after leaving")
                    continue
                flags, reward, o, _ = agents[k]
                if first_leave is None or not remove:
                    require(reward == float(info["agents_rewards"][k]),
                            f"seed {seed} step {t}: vehicle_{k} reward {reward} != {info['agents_rewards'][k]}")
                    require(np.array_equal(o, np.asarray(obs[k], np.float32).ravel()),
                            f"seed {seed} step {t}: vehicle_{k} observation differs")
                    done = bool(info["agents_terminated"][k])
                    want = ACTIVE | (TERMINATED if done else TRUNCATED if truncated else 0)
                    require(flags == want, f"seed {seed} step {t}: vehicle_{k} flags {flags} != {want}")
                    compared += 1
                if flags & (TERMINATED | TRUNCATED):
                    driving[k] = False
                    leaves += bool(flags & TERMINATED)
                    truncations += bool(flags & TRUNCATED)
            if first_leave is None and not all(driving):
                first_leave = t
            if metrics:
                require(not any(driving), "metrics before the episode ended")
                break
        require(not any(driving), f"seed {seed}: the episode did not end")
        ad.close()
    require(leaves > 0 and truncations > 0, f"the episodes had {leaves} terminations and {truncations} truncations")
    print(f"  {compared} agent-steps equal to highway-env; {leaves} terminations, {truncations} truncations")


def _crash_first(n, remove_on_leave):
    """The first seed (of 0..199) whose all-FASTER episode has a vehicle crash while another
    drives on; (seed, transitions, the adapter) with the adapter still open."""
    for seed in range(200):
        ad = adapter(n, remove_on_leave=remove_on_leave)
        agents, _ = ad.reset(seed)
        steps = []
        for _ in range(40):
            vehicles = list(ad.u.controlled_vehicles)
            agents, metrics = ad.step(flat([FASTER] * n))
            road = list(ad.u.road.vehicles)
            require(not any(v.crashed for v in road), f"seed {seed}: a crashed vehicle is still on the road")
            steps.append((agents, metrics, [v.crashed for v in vehicles], [any(v is w for w in road) for v in vehicles],
                          float(ad.u.time)))
            if metrics:
                break
        crash = next(((t, k) for t, s in enumerate(steps) for k in range(n)
                      if s[0][k][0] & TERMINATED and s[2][k]), None)
        if crash is not None:
            t, k = crash
            others = [j for j in range(n) if j != k and steps[t][0][j][0] == ACTIVE]
            if others and t + 1 < len(steps):
                return seed, steps, crash, others, ad
        ad.close()
    raise AssertionError("no seed of 0..199 has a crash while another vehicle drives on")


def check_crash_leaves_the_others_driving():
    """A scripted episode (every vehicle always FASTER, the first seed where one crashes first):
    the crashed vehicle is terminated at that step with highway-env's collision reward and
    leaves (off the road, no more steps), while the others drive on and are rewarded until
    they arrive or are truncated; the episode metrics count it."""
    n = 3
    seed, steps, (t, k), others, ad = _crash_first(n, remove_on_leave=True)
    cfg = ad.u.config
    flags, reward, obs, _ = steps[t][0][k]
    require(flags == ACTIVE | TERMINATED, f"seed {seed}: the crashed vehicle's flags {flags}")
    require(obs is not None, "a terminated vehicle's last observation is sent")
    require(not steps[t][3][k], f"seed {seed}: the crashed vehicle is still on the road")
    for s in steps[t + 1:]:
        require(s[0][k] == (0, 0.0, None, None), f"seed {seed}: the crashed vehicle acts after leaving")
    for j in others:
        require(steps[t + 1][0][j][0] & ACTIVE, f"seed {seed}: vehicle_{j} stopped with the crash")
    for u, s in enumerate(steps):
        for j in range(n):
            if s[0][j][0] & TERMINATED and not s[2][j]:
                require(not s[3][j], f"seed {seed}: vehicle_{j} arrived at step {u + 1} and is still on the road")
    # highway-env alone ends everyone's episode at the crash.
    ref = gym.make(ENV_ID, config={"controlled_vehicles": n})
    ref.reset(seed=seed)
    for u in range(t + 1):
        _, _, terminated, _, info = ref.step(tuple([FASTER] * n))
    require(terminated and info["agents_terminated"][k], f"seed {seed}: highway-env did not end at the crash")
    # Its reward there is highway-env's for it: the collision penalty plus the speed term.
    require(reward == float(info["agents_rewards"][k]) and reward <= cfg["collision_reward"] + cfg["high_speed_reward"],
            f"seed {seed}: crash reward {reward}, highway-env's {info['agents_rewards'][k]}")
    metrics = steps[-1][1]
    crashed = sum(1 for j in range(n) if any(s[0][j][0] & TERMINATED and s[2][j] for s in steps))
    arrived = [s[4] for j in range(n) for s in steps if s[0][j][0] & TERMINATED and not s[2][j]]
    require(math.isclose(metrics["crash_rate"], crashed / n), f"crash_rate {metrics}")
    require(math.isclose(metrics["arrival_rate"], len(arrived) / n), f"arrival_rate {metrics}")
    if arrived:
        require(math.isclose(metrics["time_to_arrive_s"], float(np.mean(arrived))), f"time_to_arrive_s {metrics}")
    else:
        require(math.isnan(metrics["time_to_arrive_s"]), f"time_to_arrive_s {metrics}")
    ad.close()
    print(f"  seed {seed}: vehicle_{k} crashed at step {t + 1}; {len(steps) - t - 1} more steps for the others; {metrics}")


def check_scene_marks_the_learning_vehicles():
    """A scene has the lanes, every vehicle on the road as a box, the learning ones labelled by
    agent and the reward terms of each agent's last step."""
    ad = adapter(3)
    ad.reset(4)
    ad.step(flat([IDLE] * 3))
    s = ad.scene()
    ids = [o["id"] for o in s["objects"]]
    require(sum(i.startswith("lane/") for i in ids) == sum(len(ls) for tos in ad.u.road.network.graph.values()
                                                            for ls in tos.values()), "a lane is missing")
    boxes = [o for o in s["objects"] if "Box" in o["shape"]]
    require(len(boxes) == len(ad.u.road.vehicles), f"{len(boxes)} boxes for {len(ad.u.road.vehicles)} vehicles")
    labelled = sorted(o["label"] for o in boxes if o["label"])
    require(labelled == ["vehicle_0", "vehicle_1", "vehicle_2"], f"labels {labelled}")
    require(all(dict(t).keys() >= {"collision_reward", "high_speed_reward", "arrived_reward"}
                for t in s["reward_terms"]), f"reward terms {s['reward_terms']}")
    require(math.isclose(s["time_s"], 1.0), f"time {s['time_s']}")
    for k, v in enumerate(ad.u.controlled_vehicles):
        box = next(o for o in boxes if o["label"] == f"vehicle_{k}")
        require(np.allclose(box["position"][:2], [v.position[0], -v.position[1]]) and
                math.isclose(box["yaw"], -v.heading), f"vehicle_{k}: {box} against {v.position}, {v.heading}")
    before = {o["id"]: o["position"] for o in boxes}
    ad.step(flat([IDLE] * 3))
    after = {o["id"]: o["position"] for o in ad.scene()["objects"] if "Box" in o["shape"]}
    kept = [i for i in before if i in after]
    require(len(kept) >= len(before) - 2 and all(before[i] != after[i] for i in kept if i.startswith("agent/")),
            f"ids across a step: {sorted(before)} then {sorted(after)}")
    ad.close()


def check_settings_reach_highway_env():
    """The shipped scenario's `[env.highway]` reaches highway-env as written: every setting of
    its `config` table has its value in the env's config, and every other setting is
    highway-env's default; another observation type starts from that type's own defaults."""
    import tomllib

    with open(os.path.join(ROOT, "scenarios", "highway-intersection.toml"), "rb") as f:
        table = tomllib.load(f)["env"]["highway"]
    ad = adapter(table["vehicles"], action=table["action"], remove_on_leave=table["remove_on_leave"],
                 config=table["config"], env_id=table["env_id"])
    ref = gym.make(table["env_id"], config={"controlled_vehicles": table["vehicles"]}).unwrapped.config

    def walk(given, got, default, path):
        for k, v in given.items():
            if isinstance(v, dict):
                walk(v, got[k], default.get(k, {}), f"{path}.{k}")
            else:
                require(got[k] == v, f"{path}.{k}: {got[k]!r}, the scenario says {v!r}")
        for k in set(got) - set(given):
            if k in default:
                require(got[k] == default[k], f"{path}.{k}: {got[k]!r}, highway-env's default {default[k]!r}")
    walk(table["config"], ad.u.config, ref, "config")
    require(ad.u.config["duration"] == 20 and ad.u.config["controlled_vehicles"] == 3, "duration or vehicles")
    ad.close()
    grid = adapter(2, config={"observation": {"observation_config": {"type": "OccupancyGrid"}}})
    require(grid.u.config["observation"]["observation_config"] == {"type": "OccupancyGrid"}, "OccupancyGrid settings")
    agents, _ = grid.reset(1)
    require(agents[0][2].size == grid.spec()["observation_spaces"][0]["shape"][0], "OccupancyGrid observation width")
    grid.close()


def check_determinism():
    """The same seed and actions give the same transitions, in a new env and in the same one."""
    def episode(ad, seed):
        rng = np.random.default_rng(seed)
        out = [ad.reset(seed)]
        while True:
            r = ad.step(flat(rng.integers(0, 3, size=3)))
            out.append(r)
            if r[1]:
                return repr(out)

    a, b = adapter(3), adapter(3)
    first = episode(a, 7)
    require(first == episode(b, 7), "a new env gave another episode")
    require(first == episode(a, 7), "the same env gave another episode")
    require(first != episode(a, 8), "seeds 7 and 8 gave the same episode")
    a.close()
    b.close()


def check_continuous_actions():
    """`action = "continuous"`: acceleration and steering in [-1, 1]; out-of-range actions are
    clipped to the bounds (the policy is an unbounded Gaussian)."""
    a, b = adapter(2, action="continuous"), adapter(2, action="continuous")
    require(a.spec()["action_spaces"] == [{"kind": "box", "shape": [2], "low": [-1.0, -1.0], "high": [1.0, 1.0]}] * 2,
            f"spaces {a.spec()['action_spaces']}")
    a.reset(3)
    b.reset(3)
    clipped = a._actions(flat([[5.0, -3.0], [0.5, 0.1]]))
    require(np.array_equal(np.stack(clipped), np.float32([[1.0, -1.0], [0.5, 0.1]])), f"clipped {clipped}")
    for _ in range(3):
        x = a.step(flat([[5.0, -3.0], [0.5, 0.1]]))
        y = b.step(flat([[1.0, -1.0], [0.5, 0.1]]))
        require(repr(x) == repr(y), "clipped and in-range actions differ")
    a.close()
    b.close()


def check_offroad_ends_only_that_vehicle():
    """With highway-env's `offroad_terminal`, a vehicle that leaves the road (here: steering
    hard left from the start) is terminated alone; the others drive on and the episode's
    `offroad_rate` counts it."""
    for seed in range(20):
        ad = adapter(2, action="continuous", config={"offroad_terminal": True})
        ad.reset(seed)
        for t in range(1, 30):
            agents, metrics = ad.step(flat([[1.0, 1.0], [0.0, 0.0]]))
            v0 = ad.u.controlled_vehicles[0]
            if agents[0][0] & TERMINATED:
                break
        if agents[0][0] & TERMINATED and not v0.crashed and not v0.on_road and agents[1][0] == ACTIVE:
            while not metrics:
                agents, metrics = ad.step(flat([[0.0, 0.0], [0.0, 0.0]]))
            require(metrics["offroad_rate"] == 0.5, f"seed {seed}: {metrics}")
            ad.close()
            return
        ad.close()
    raise AssertionError("no seed of 0..19 sent vehicle_0 off the road alone")


def check_errors():
    """What only highway-env can tell, as config errors naming the field under [env.highway]."""
    cases = [
        (dict(env_id="intersection-v9"), "env_id", "not a highway-env env"),
        (dict(env_id="CartPole-v1"), "env_id", "not one of highway-env's envs"),
        (dict(env_id="highway-v0"), "env_id", "does not report per-agent rewards"),
        (dict(config={"duraton": 13}), "config.duraton", "has no setting `duraton`"),
        (dict(config={"observation": {"observation_config": {"type": "Nope"}}}),
         "config.observation.observation_config.type", "no observation type `Nope`"),
        (dict(config={"observation": {"observation_config": {"vehicle_count": 5}}}),
         "config.observation.observation_config.vehicle_count", "KinematicObservation has no setting `vehicle_count`"),
        (dict(config={"action": {"action_config": {"target_speed": [0, 5]}}}),
         "config.action.action_config.target_speed", "DiscreteMetaAction has no setting"),
        (dict(config={"policy_frequency": 0}), "config.policy_frequency", "must be a positive number"),
        (dict(config={"policy_frequency": 30}), "config.policy_frequency", "more than simulation_frequency"),
        (dict(config={"duration": -1}), "config.duration", "must be a positive number"),
    ]
    for kwargs, field, words in cases:
        try:
            adapter(2, **kwargs).close()
        except mh.HighwayConfigError as exc:
            require(exc.field == field and words in str(exc), f"{kwargs}: field {exc.field}: {exc}")
        else:
            raise AssertionError(f"{kwargs}: no error")
    ad = adapter(2)
    ad.reset(0)
    for bad, words in ((flat([3, 1]), "not in Discrete(3)"), (flat([math.nan, 1]), "not finite")):
        try:
            ad.step(bad)
        except mh.AgentError as exc:
            require(exc.agent == "vehicle_0" and words in str(exc), f"{bad}: {exc}")
        else:
            raise AssertionError(f"{bad}: no error")
    ad.close()


CHECKS = {name[len("check_"):]: f for name, f in sorted(globals().items()) if name.startswith("check_")}


def main(argv):
    names = argv or list(CHECKS)
    failed = []
    for name in names:
        print(f"check {name}", flush=True)
        try:
            CHECKS[name]()
        except Exception:  # noqa: BLE001 - report every failing check
            traceback.print_exc(file=sys.stdout)
            failed.append(name)
    if failed:
        print(f"FAILED: {', '.join(failed)}")
        return 1
    print(f"all {len(names)} checks passed")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
