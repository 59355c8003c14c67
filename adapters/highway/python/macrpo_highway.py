"""highway-env's multi-agent intersection for the macrpo trainer (`kind = "highway"`).

Run by the env workers (adapters/python-worker/src/worker.py, "Adapters of other crates"): the
worker runs this source as module `macrpo_highway` and makes each env as
`HighwayAdapter(config)`, `config` being the serde form of the Rust `HighwayConfig`
(adapters/highway/src/config.rs, `[env.highway]`).

How highway-env's API maps onto the trainer's env trait (adapters/env/src/lib.rs):
- the env is `gymnasium.make(env_id, config=...)` with the env's own defaults, then
  `controlled_vehicles = vehicles`, `MultiAgentAction` over the chosen meta-action and
  `MultiAgentObservation` over the env's single-agent observation (Kinematics for the
  intersection), then the scenario's `config` table merged in, nested tables key by key;
- controlled vehicle k is agent `vehicle_k`; its observation is highway-env's for it,
  flattened; its reward is `info["agents_rewards"][k]`;
- an agent is terminated at the first step where `info["agents_terminated"][k]` is true
  (it crashed or arrived; with highway-env's `offroad_terminal`, also when it is off the road)
  and leaves while the others drive on: highway-env's global `terminated` (any crash, or
  all arrived) is not used. The agents still driving are truncated together when the
  episode's time reaches `duration`;
- with `remove_on_leave` a vehicle that leaves is taken off the road at once, and so is every
  other crashed vehicle (highway-env leaves crashed vehicles standing where they crashed, which
  never mattered to it because a crash ended the episode); without, the road is highway-env's
  own (arrived agents drive on, crashed ones stand) and a whole episode equals highway-env's
  stepped past its own end with the same actions;
- a vehicle that has left is sent the do-nothing action (IDLE, or zeros) while the others drive.
"""

import copy
import math
import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import numpy as np  # noqa: E402

ACTIVE, TERMINATED, TRUNCATED, JOINED = 1, 2, 4, 8

# The meta-actions `action` picks, as highway-env's intersection configures them
# (MultiAgentIntersectionEnv and ContinuousIntersectionEnv, highway-env 1.12).
ACTIONS = {
    "discrete": {"type": "DiscreteMetaAction", "longitudinal": True, "lateral": False, "target_speeds": [0, 4.5, 9]},
    "continuous": {"type": "ContinuousAction", "steering_range": [-math.pi / 3, math.pi / 3], "longitudinal": True,
                   "lateral": True, "dynamical": True},
}


class HighwayConfigError(ValueError):
    """A bad setting; `field` is relative to `[env.highway]` (`config.duration`)."""

    def __init__(self, field, message):
        super().__init__(message)
        self.field = field
        self.agent = None


class AgentError(Exception):
    """A problem one agent caused (a bad action)."""

    def __init__(self, agent, message):
        super().__init__(message)
        self.agent = agent


def merge(base, given):
    """`base` with `given` merged in: nested dicts key by key, anything else replaced."""
    out = copy.deepcopy(base)
    for k, v in given.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def _env_class(env_id):
    import gymnasium as gym

    try:
        spec = gym.spec(env_id)
    except gym.error.Error as exc:
        known = sorted(k for k, s in gym.registry.items() if str(s.entry_point).startswith("highway_env."))
        raise HighwayConfigError("env_id", f"`{env_id}` is not a highway-env env ({exc}); highway-env has "
                                           + ", ".join(known)) from None
    entry = spec.entry_point
    if not isinstance(entry, str) or not entry.startswith("highway_env."):
        raise HighwayConfigError("env_id", f"`{env_id}` is not one of highway-env's envs (entry point {entry})")
    module, _, name = entry.partition(":")
    import importlib

    return getattr(importlib.import_module(module), name)


def _class_parameters(cls):
    """The keyword parameters of `cls` and its bases' constructors (highway-env's observation
    and action types take their settings as keyword arguments, and ignore unknown ones)."""
    import inspect

    names = set()
    for c in cls.__mro__:
        init = c.__dict__.get("__init__")
        if init is None:
            continue
        for p in inspect.signature(init).parameters.values():
            if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY) and p.name not in ("self", "env"):
                names.add(p.name)
    return names


def _type_class(kind, name):
    """highway-env's observation (`kind` "observation") or action class for a config `type`."""
    import highway_env.envs.common.action as action
    import highway_env.envs.common.observation as observation

    module = observation if kind == "observation" else action
    for candidate in (name, f"{name}Observation", f"{name.removesuffix('s')}Observation"):
        cls = getattr(module, candidate, None)
        if isinstance(cls, type):
            return cls
    return None


def _check_type_settings(settings, given, kind, field):
    """Keys of `given` (the scenario's part of the observation or action config `settings`)
    that its type does not take are errors (highway-env would ignore them)."""
    cls = _type_class(kind, settings.get("type", ""))
    if cls is None:
        raise HighwayConfigError(f"{field}.type", f"highway-env has no {kind} type `{settings.get('type')}`")
    known = _class_parameters(cls) | {"type"}
    for k in given:
        if k not in known:
            raise HighwayConfigError(f"{field}.{k}", f"highway-env's {cls.__name__} has no setting `{k}`; its "
                                                     "settings are " + ", ".join(sorted(known)))


def _check_timing(config):
    for key in ("duration", "policy_frequency", "simulation_frequency"):
        v = config.get(key)
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not v > 0 or not math.isfinite(v):
            raise HighwayConfigError(f"config.{key}", f"must be a positive number, not {v!r}")
    if config["simulation_frequency"] < config["policy_frequency"]:
        raise HighwayConfigError("config.policy_frequency", f"{config['policy_frequency']} decisions per second is more "
                                 f"than simulation_frequency ({config['simulation_frequency']} Hz): no simulation "
                                 "step would apply an action")


def build_config(cfg):
    """(env class, the highway-env config dict) for the adapter's settings `cfg` (already
    checked by `HighwayConfig::validate`: `config` sets none of the adapter's own keys, and its
    `observation` and `action` tables hold only `observation_config` and `action_config`)."""
    import highway_env  # noqa: F401 - registers the envs

    cls = _env_class(cfg["env_id"])
    defaults = cls.default_config()
    given = cfg.get("config") or {}
    for k in given:
        if k not in defaults:
            raise HighwayConfigError(f"config.{k}", f"{cfg['env_id']} has no setting `{k}`; its settings are "
                                                    + ", ".join(sorted(defaults)))
    d_obs = defaults.get("observation", {})
    single = d_obs.get("observation_config") if d_obs.get("type") == "MultiAgentObservation" else d_obs
    given_obs = given.get("observation", {}).get("observation_config", {})
    if given_obs.get("type", single.get("type")) != single.get("type"):
        # Another observation type: its own defaults, none of the env's Kinematics settings.
        single = {}
    d_act = defaults.get("action", {})
    d_single = d_act.get("action_config") if d_act.get("type") == "MultiAgentAction" else d_act
    act = ACTIONS[cfg["action"]]
    if d_single and d_single.get("type") == act["type"]:
        act = merge(act, d_single)
    base = dict(defaults)
    base["controlled_vehicles"] = int(cfg["vehicles"])
    base["action"] = {"type": "MultiAgentAction", "action_config": act}
    base["observation"] = {"type": "MultiAgentObservation", "observation_config": copy.deepcopy(single)}
    config = merge(base, given)
    _check_type_settings(config["observation"]["observation_config"], given_obs, "observation",
                         "config.observation.observation_config")
    _check_type_settings(config["action"]["action_config"], given.get("action", {}).get("action_config", {}),
                         "action", "config.action.action_config")
    _check_timing(config)
    return cls, config


class HighwayAdapter:
    """One highway-env env whose controlled vehicles are the agents (see the module docstring)."""

    def __init__(self, cfg):
        import gymnasium as gym
        from gymnasium import spaces

        self.np = np
        self.cfg = cfg
        self.env_id = cfg["env_id"]
        self.name = f"highway {cfg.get('name') or self.env_id}"
        self.n = int(cfg["vehicles"])
        self.remove_on_leave = bool(cfg.get("remove_on_leave", True))
        _, config = build_config(cfg)
        self.config = config
        try:
            self.env = gym.make(self.env_id, config=config)
            obs, info = self.env.reset(seed=0)
        except (TypeError, ValueError, KeyError, AssertionError, AttributeError, NotImplementedError,
                ZeroDivisionError) as exc:
            raise HighwayConfigError("config", f"highway-env refuses the settings: {type(exc).__name__}: {exc}") from exc
        self.u = self.env.unwrapped
        if "agents_rewards" not in info or "agents_terminated" not in info:
            raise HighwayConfigError("env_id", f"{self.env_id} does not report per-agent rewards and terminations "
                                               "(info[\"agents_rewards\"], info[\"agents_terminated\"]); highway-env's "
                                               "intersection envs do")
        self.agents = [f"vehicle_{k}" for k in range(self.n)]
        o_space, a_space = self.env.observation_space, self.env.action_space
        if not isinstance(o_space, spaces.Tuple) or len(o_space) != self.n:
            raise HighwayConfigError("config.observation", f"expected one observation per vehicle, got {o_space}")
        self._obs_spaces, self._act_spaces, self._idle = [], [], []
        for k in range(self.n):
            o = o_space[k]
            if not isinstance(o, spaces.Box):
                raise HighwayConfigError("config.observation.observation_config",
                                         f"observation space {o} is not a Box (only array observations are supported)")
            lo = np.broadcast_to(o.low, o.shape).astype(np.float64).ravel()
            hi = np.broadcast_to(o.high, o.shape).astype(np.float64).ravel()
            self._obs_spaces.append({"kind": "box", "shape": [int(lo.size)], "low": [_bound(v) for v in lo],
                                     "high": [_bound(v) for v in hi]})
            a = a_space[k]
            if isinstance(a, spaces.Discrete):
                self._act_spaces.append({"kind": "discrete", "n": int(a.n)})
                types = self.u.action_type.agents_action_types[k]
                self._idle.append(int(getattr(types, "actions_indexes", {}).get("IDLE", 0)))
            elif isinstance(a, spaces.Box):
                self._act_spaces.append({"kind": "box", "shape": [int(np.prod(a.shape))],
                                         "low": [float(v) for v in np.broadcast_to(a.low, a.shape).ravel()],
                                         "high": [float(v) for v in np.broadcast_to(a.high, a.shape).ravel()]})
                self._idle.append(np.zeros(a.shape, dtype=np.float32))
            else:
                raise HighwayConfigError("action", f"action space {a} is not supported")
        self.active = []
        self._terms = [[] for _ in range(self.n)]
        self._episode_open = False

    def spec(self):
        return {"name": self.name, "agents": list(self.agents), "observation_spaces": self._obs_spaces,
                "action_spaces": self._act_spaces, "groups": ["vehicle"] * self.n}

    # -- episodes ----------------------------------------------------------------------------

    def reset(self, seed=None):
        obs, _ = self.env.reset(seed=None if seed is None else int(seed))
        self._driving = [True] * self.n
        self._arrived = [None] * self.n  # arrival time, s
        self._crashed = [False] * self.n
        self._offroad = [False] * self.n
        self._terms = [[] for _ in range(self.n)]
        self.active = list(self.agents)
        self._episode_open = True
        return [(ACTIVE, 0.0, self._obs(obs, k), None) for k in range(self.n)], {}

    def _obs(self, obs, k):
        return np.asarray(obs[k], dtype=np.float32).ravel()

    def _actions(self, flat):
        stride = max(s["shape"][0] if s["kind"] == "box" else 1 for s in self._act_spaces)
        if flat.size != stride * self.n:
            raise ValueError(f"{flat.size} action numbers for {self.n} vehicles of stride {stride}")
        out = []
        for k, space in enumerate(self._act_spaces):
            if not self._driving[k]:
                out.append(self._idle[k])
                continue
            a = flat[k * stride:k * stride + (space["shape"][0] if space["kind"] == "box" else 1)]
            if not np.isfinite(a).all():
                raise AgentError(self.agents[k], f"action {a.tolist()} is not finite")
            if space["kind"] == "discrete":
                v = float(a[0])
                if v != int(v) or not 0 <= v < space["n"]:
                    raise AgentError(self.agents[k], f"action {v} is not in Discrete({space['n']})")
                out.append(int(v))
            else:
                # Gaussian policies are unbounded; highway-env's continuous actions are in [-1, 1].
                out.append(np.clip(a, space["low"], space["high"]).astype(np.float32))
        return tuple(out)

    def step(self, flat):
        if not self._episode_open:
            raise RuntimeError("step before reset, or after every vehicle left")
        actions = self._actions(flat)
        for k, driving in enumerate(self._driving):
            if not driving:
                self._terms[k] = []  # its last step's terms were shown with that step
        obs, _, _, truncated, info = self.env.step(actions)
        rewards, done = info["agents_rewards"], info["agents_terminated"]
        offroad_ends = bool(self.config.get("offroad_terminal", False))
        vehicles = self.u.controlled_vehicles
        agents, leaving = [], []
        for k, v in enumerate(vehicles):
            if not self._driving[k]:
                agents.append((0, 0.0, None, None))
                continue
            if hasattr(self.u, "_agent_rewards"):
                terms = self.u._agent_rewards(actions[k], v)
                self._terms[k] = [(name, float(x)) for name, x in terms.items()]
            off = offroad_ends and not v.on_road
            if done[k] or off:
                flags = ACTIVE | TERMINATED
                self._driving[k] = False
                self._crashed[k] = bool(v.crashed)
                self._offroad[k] = off and not v.crashed
                if not v.crashed and not off:
                    self._arrived[k] = float(self.u.time)
                leaving.append(v)
            elif truncated:
                flags = ACTIVE | TRUNCATED
                self._driving[k] = False
            else:
                flags = ACTIVE
            agents.append((flags, float(rewards[k]), self._obs(obs, k), None))
        if self.remove_on_leave:
            road = self.u.road
            road.vehicles = [v for v in road.vehicles if not (v.crashed or any(v is w for w in leaving))]
        self.active = [a for a, d in zip(self.agents, self._driving) if d]
        metrics = {}
        if not self.active:
            self._episode_open = False
            metrics = self._episode_metrics()
        return agents, metrics

    def _episode_metrics(self):
        times = [t for t in self._arrived if t is not None]
        return {"arrival_rate": len(times) / self.n, "crash_rate": sum(self._crashed) / self.n,
                "offroad_rate": sum(self._offroad) / self.n,
                "time_to_arrive_s": float(np.mean(times)) if times else math.nan}

    # -- recordings --------------------------------------------------------------------------

    def scene(self):
        """Road and vehicles (highway-env metres, y flipped so that north is up as in its
        renderings; yaw in radians about z from +x)."""
        road = getattr(self.u, "road", None)
        if road is None:
            return None
        objects = []
        for frm, tos in road.network.graph.items():
            for to, lanes in tos.items():
                for i, lane in enumerate(lanes):
                    n = 2 if type(lane).__name__ == "StraightLane" else 16
                    pts = []
                    for s in np.linspace(0.0, lane.length, n):
                        x, y = lane.position(float(s), 0.0)
                        pts.append([float(x), -float(y), 0.0])
                    objects.append({"id": f"lane/{frm}/{to}/{i}", "shape": {"Line": {
                        "points": pts, "thickness": float(lane.width_at(0.0)) * 0.9, "closed": False}},
                        "position": [0.0, 0.0, 0.0], "yaw": 0.0, "color": [0.3, 0.3, 0.3, 1.0], "label": None})
        names = {id(v): self.agents[k] for k, v in enumerate(self.u.controlled_vehicles)}
        for v in road.vehicles:
            if not hasattr(v, "_macrpo_id"):
                HighwayAdapter._next_id = getattr(HighwayAdapter, "_next_id", 0) + 1
                v._macrpo_id = HighwayAdapter._next_id
            name = names.get(id(v))
            if v.crashed:
                color = [0.9, 0.1, 0.1, 1.0]
            elif name is not None:
                color = [0.2, 0.8, 0.0, 1.0]  # highway-env's ego colour
            else:
                color = [0.25, 0.45, 0.95, 1.0]
            x, y = v.position
            objects.append({"id": f"agent/{name}" if name else f"veh/{v._macrpo_id}",
                            "shape": {"Box": {"length": float(v.LENGTH), "width": float(v.WIDTH), "height": 1.5}},
                            "position": [float(x), -float(y), 0.75], "yaw": -float(v.heading), "color": color,
                            "label": name})
        return {"time_s": float(self.u.time), "objects": objects,
                "reward_terms": [list(t) for t in self._terms]}

    def close(self):
        self.active = []
        self._episode_open = False
        env = getattr(self, "env", None)
        if env is not None:
            env.close()


def _bound(x):
    """A space bound in JSON: infinities as strings."""
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return float(x)
