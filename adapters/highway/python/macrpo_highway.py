"""highway-env's multi-agent intersection for the macrpo trainer (`kind = "highway"`).

Run by the env workers like every adapter (adapters/python-worker/src/macrpo_adapter.py is the
contract): the worker runs this source as module `macrpo_highway`, after
`macrpo_highway_config` (the highway-env config of the settings and its checks), and makes each
env as `HighwayAdapter(config)`, `config` being the serde form of the Rust `HighwayConfig`
(adapters/highway/src/config.rs, `[env.highway]`) with every default written out.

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

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, ClassVar, cast

import gymnasium as gym
import numpy as np
import numpy.typing as npt
from gymnasium import spaces

from macrpo_adapter import (
    ACTIVE,
    EMPTY,
    TERMINATED,
    TRUNCATED,
    Actions,
    Agent,
    AgentError,
    ConfigError,
    Observation,
    Space,
    Spec,
    Step,
    box,
    discrete,
)
from macrpo_highway_config import build_config

# One vehicle's action as highway-env takes it: a meta-action index, or acceleration and steering.
VehicleAction = int | npt.NDArray[np.float32]


class HighwayAdapter:
    """One highway-env env whose controlled vehicles are the agents (see the module docstring)."""

    _next_id: ClassVar[int] = 0
    """The last id given to a vehicle in a scene (ids stay with a vehicle across scenes)."""

    def __init__(self, cfg: Mapping[str, Any]) -> None:
        self.env_id: str = cfg["env_id"]
        self.name = f"highway {cfg['name'] or self.env_id}"
        self.n = int(cfg["vehicles"])
        self.remove_on_leave = bool(cfg["remove_on_leave"])
        _, config = build_config(cfg)
        self.config = config
        try:
            self.env: gym.Env[Any, Any] = gym.make(self.env_id, config=config)
            _, info = self.env.reset(seed=0)
        except (TypeError, ValueError, KeyError, AssertionError, AttributeError, NotImplementedError,
                ZeroDivisionError) as exc:
            raise ConfigError("config", f"highway-env refuses the settings: {type(exc).__name__}: {exc}") from exc
        # highway-env's AbstractEnv (road, vehicles, time) under gymnasium's wrappers.
        self.u = cast(Any, self.env.unwrapped)
        if "agents_rewards" not in info or "agents_terminated" not in info:
            raise ConfigError("env_id", f"{self.env_id} does not report per-agent rewards and terminations "
                                        "(info[\"agents_rewards\"], info[\"agents_terminated\"]); highway-env's "
                                        "intersection envs do")
        self.agents = [f"vehicle_{k}" for k in range(self.n)]
        o_space, a_space = self.env.observation_space, self.env.action_space
        if not isinstance(o_space, spaces.Tuple) or len(o_space) != self.n:
            raise ConfigError("config.observation", f"expected one observation per vehicle, got {o_space}")
        if not isinstance(a_space, spaces.Tuple) or len(a_space) != self.n:
            raise ConfigError("action", f"expected one action per vehicle, got {a_space}")
        self._obs_spaces: list[Space] = []
        self._act_spaces: list[Space] = []
        self._idle: list[VehicleAction] = []
        # Per vehicle: numbers of its action, and a continuous one's bounds (it is clipped to them).
        self._act_width: list[int] = []
        self._act_low: list[npt.NDArray[np.float64] | None] = []
        self._act_high: list[npt.NDArray[np.float64] | None] = []
        for k in range(self.n):
            o = o_space[k]
            if not isinstance(o, spaces.Box):
                raise ConfigError("config.observation.observation_config",
                                  f"observation space {o} is not a Box (only array observations are supported)")
            self._obs_spaces.append(box(np.broadcast_to(o.low, o.shape), np.broadcast_to(o.high, o.shape)))
            a = a_space[k]
            if isinstance(a, spaces.Discrete):
                self._act_spaces.append(discrete(int(a.n)))
                types = self.u.action_type.agents_action_types[k]
                self._idle.append(int(getattr(types, "actions_indexes", {}).get("IDLE", 0)))
                self._act_width.append(1)
                self._act_low.append(None)
                self._act_high.append(None)
            elif isinstance(a, spaces.Box):
                low = np.broadcast_to(a.low, a.shape).astype(np.float64).ravel()
                high = np.broadcast_to(a.high, a.shape).astype(np.float64).ravel()
                self._act_spaces.append(box(low, high))
                self._idle.append(np.zeros(a.shape, dtype=np.float32))
                self._act_width.append(int(low.size))
                self._act_low.append(low)
                self._act_high.append(high)
            else:
                raise ConfigError("action", f"action space {a} is not supported")
        # Numbers per slot in a STEP's actions (the trainer's EnvSpec::action_stride).
        self._stride = max(self._act_width)
        self.active: list[str] = []
        self._driving = [False] * self.n
        self._arrived: list[float | None] = [None] * self.n  # arrival time, s
        self._crashed = [False] * self.n
        self._offroad = [False] * self.n
        # Per vehicle: the reward terms of its last step, (name, value).
        self._terms: list[list[tuple[str, float]]] = [[] for _ in range(self.n)]
        self._episode_open = False

    def spec(self) -> Spec:
        return {"name": self.name, "agents": list(self.agents), "observation_spaces": self._obs_spaces,
                "action_spaces": self._act_spaces, "groups": ["vehicle"] * self.n}

    # -- episodes ----------------------------------------------------------------------------

    def reset(self, seed: int | None) -> Step:
        obs, _ = self.env.reset(seed=None if seed is None else int(seed))
        self._driving = [True] * self.n
        self._arrived = [None] * self.n
        self._crashed = [False] * self.n
        self._offroad = [False] * self.n
        self._terms = [[] for _ in range(self.n)]
        self.active = list(self.agents)
        self._episode_open = True
        return Step([Agent(ACTIVE, 0.0, self._obs(obs, k)) for k in range(self.n)], {})

    def _obs(self, obs: Any, k: int) -> Observation:
        return np.asarray(obs[k], dtype=np.float32).ravel()

    def _actions(self, flat: Actions) -> tuple[VehicleAction, ...]:
        """highway-env's actions from a STEP's: the do-nothing action for a vehicle that left."""
        stride = self._stride
        if flat.size != stride * self.n:
            raise ValueError(f"{flat.size} action numbers for {self.n} vehicles of stride {stride}")
        out: list[VehicleAction] = []
        for k, space in enumerate(self._act_spaces):
            if not self._driving[k]:
                out.append(self._idle[k])
                continue
            a = flat[k * stride:k * stride + self._act_width[k]]
            if not np.isfinite(a).all():
                raise AgentError(self.agents[k], f"action {a.tolist()} is not finite")
            if space["kind"] == "discrete":
                v = float(a[0])
                if v != int(v) or not 0 <= v < space["n"]:
                    raise AgentError(self.agents[k], f"action {v} is not in Discrete({space['n']})")
                out.append(int(v))
            else:
                # Gaussian policies are unbounded; highway-env's continuous actions are in [-1, 1].
                out.append(np.clip(a, self._act_low[k], self._act_high[k]).astype(np.float32))
        return tuple(out)

    def step(self, actions: Actions) -> Step:
        if not self._episode_open:
            raise RuntimeError("step before reset, or after every vehicle left")
        vehicle_actions = self._actions(actions)
        for k, driving in enumerate(self._driving):
            if not driving:
                self._terms[k] = []  # its last step's terms were shown with that step
        obs, _, _, truncated, info = self.env.step(vehicle_actions)
        rewards, done = info["agents_rewards"], info["agents_terminated"]
        offroad_ends = bool(self.config.get("offroad_terminal", False))
        agents: list[Agent] = []
        leaving = []
        for k, v in enumerate(self.u.controlled_vehicles):
            if not self._driving[k]:
                agents.append(EMPTY)
                continue
            if hasattr(self.u, "_agent_rewards"):
                terms = self.u._agent_rewards(vehicle_actions[k], v)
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
            agents.append(Agent(flags, float(rewards[k]), self._obs(obs, k)))
        if self.remove_on_leave:
            road = self.u.road
            road.vehicles = [v for v in road.vehicles if not (v.crashed or any(v is w for w in leaving))]
        self.active = [a for a, d in zip(self.agents, self._driving, strict=True) if d]
        metrics: dict[str, float] = {}
        if not self.active:
            self._episode_open = False
            metrics = self._episode_metrics()
        return Step(agents, metrics)

    def _episode_metrics(self) -> dict[str, float]:
        times = [t for t in self._arrived if t is not None]
        return {"arrival_rate": len(times) / self.n, "crash_rate": sum(self._crashed) / self.n,
                "offroad_rate": sum(self._offroad) / self.n,
                "time_to_arrive_s": float(np.mean(times)) if times else math.nan}

    # -- recordings --------------------------------------------------------------------------

    def scene(self) -> dict[str, Any] | None:
        """Road and vehicles (highway-env metres, y flipped so that north is up as in its
        renderings; yaw in radians about z from +x)."""
        road = getattr(self.u, "road", None)
        if road is None:
            return None
        objects: list[dict[str, Any]] = []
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
                HighwayAdapter._next_id += 1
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

    def close(self) -> None:
        self.active = []
        self._episode_open = False
        env = getattr(self, "env", None)
        if env is not None:
            env.close()
