"""PettingZoo Parallel envs for the macrpo trainer (`kind = "pettingzoo"`).

Run by the env workers like every adapter (adapters/python-worker/src/macrpo_adapter.py is the
contract): the worker makes each env as `PettingZooAdapter(config)`, `config` being the serde
form of the Rust `PettingZooConfig` (adapters/python/src/config.rs, `[env.pettingzoo]`).

How PettingZoo's Parallel API maps onto the trainer's env trait (adapters/env/src/lib.rs):
- each of `possible_agents` is a slot; an agent acts while it is in the returned dicts and
  leaves when terminated or truncated; agents absent at a reset are empty slots;
- an agent that appears in a step's observations without having acted *joins*: a new life in
  its slot (flag JOINED), also when it had left earlier in the episode (PettingZoo names a
  returning agent as before, so a reused slot is the same agent name reappearing). Its reward
  at that step is not sent (0: it took no action to earn it). One that appears already
  terminated or truncated never acts: its slot stays empty;
- action masks (discrete agents only): the `action_mask` entry of a Dict observation
  `{"observation": ..., "action_mask": ...}` (whose `observation` entry is then the agent's
  observation space), else `infos[agent]["action_mask"]`; n flags of 0/1 with one allowed, sent
  for the agents that act next; an action the last mask forbids is an error;
- actions arrive `stride` numbers per slot (the widest action of any agent), agent k's first
  `width_k` of them at `k * stride`.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
from gymnasium import spaces

from macrpo_adapter import (
    ACTIVE,
    EMPTY,
    JOINED,
    TERMINATED,
    TRUNCATED,
    Actions,
    Agent,
    AgentError,
    ConfigError,
    Mask,
    Observation,
    Space,
    Spec,
    Step,
    box,
    discrete,
    load_hook,
)


def describe_space(space: spaces.Space[Any], agent: str, what: str) -> Space:
    """The trainer's form of a Box or Discrete space (`what`: "observation" or "action")."""
    if isinstance(space, spaces.Box):
        low = np.broadcast_to(space.low, space.shape)
        high = np.broadcast_to(space.high, space.shape)
        return box(low, high, list(space.shape))
    if isinstance(space, spaces.Discrete):
        if int(space.start) != 0:
            raise AgentError(agent, f"{what} space {space} starts at {space.start}; only Discrete(n) from 0 is "
                                    "supported")
        return discrete(int(space.n))
    raise AgentError(agent, f"{what} space {space!r} is not supported (Box and Discrete are)")


def observation_entry(space: spaces.Space[Any], agent: str,
                      action_space: spaces.Space[Any]) -> tuple[spaces.Space[Any], bool]:
    """(the space observations are read from, whether observations are PettingZoo's
    `{"observation", "action_mask"}` dicts); checks the mask entry against the action space."""
    if not isinstance(space, spaces.Dict):
        return space, False
    keys = set(space.spaces)
    if "observation" not in keys or not keys <= {"observation", "action_mask"}:
        raise AgentError(agent, f"Dict observation space with entries {sorted(keys)}: only PettingZoo's "
                                "{'observation', 'action_mask'} is supported")
    if "action_mask" in keys:
        if not isinstance(action_space, spaces.Discrete):
            raise AgentError(agent, f"an action mask for the action space {action_space} (only Discrete ones take "
                                    "masks)")
        shape = tuple(space["action_mask"].shape or ())
        if shape != (int(action_space.n),):
            raise AgentError(agent, f"action mask space of shape {shape}, its action space {action_space} "
                                    f"needs ({int(action_space.n)},)")
    return space["observation"], True


def _width(space: Space) -> int:
    return int(np.prod(space["shape"])) if space["kind"] == "box" else 1


class PettingZooAdapter:
    """One PettingZoo Parallel env, mapped onto the trainer's env trait."""

    def __init__(self, cfg: Mapping[str, Any]) -> None:
        for entry in cfg["python_path"]:
            if entry not in sys.path:
                sys.path.insert(0, entry)
        module = importlib.import_module(cfg["module"])
        constructor_name = cfg["constructor"]
        constructor = getattr(module, constructor_name, None)
        if constructor is None:
            raise ConfigError("constructor", f"module {cfg['module']} has no `{constructor_name}`")
        self.env = constructor(**cfg["kwargs"])
        for needed in ("possible_agents", "reset", "step", "observation_space", "action_space"):
            if not hasattr(self.env, needed):
                raise ConfigError("module", f"{cfg['module']}.{constructor_name}(...) is not a PettingZoo Parallel "
                                            f"env (no `{needed}`)")
        self.agents: list[str] = list(self.env.possible_agents)
        self.index = {a: k for k, a in enumerate(self.agents)}
        entries = [observation_entry(self.env.observation_space(a), a, self.env.action_space(a)) for a in self.agents]
        self.dict_obs = [d for _, d in entries]
        self.obs_spaces = [describe_space(space, a, "observation")
                           for (space, _), a in zip(entries, self.agents, strict=True)]
        self.act_spaces = [describe_space(self.env.action_space(a), a, "action") for a in self.agents]
        self.agent_index = bool(cfg["append_agent_index"])
        if self.agent_index:
            for k, s in enumerate(self.obs_spaces):
                if s["kind"] != "box":
                    raise AgentError(self.agents[k], "append_agent_index needs a Box observation space")
                s["shape"] = [int(np.prod(s["shape"])) + 1]
                s["low"].append(0.0)
                s["high"].append(1.0)
        self.obs_width = [_width(s) for s in self.obs_spaces]
        self.act_width = [_width(s) for s in self.act_spaces]
        # Numbers per slot in a STEP's actions (the trainer's EnvSpec::action_stride).
        self.stride = max(self.act_width)
        self.mask_n = [s["n"] if s["kind"] == "discrete" else 0 for s in self.act_spaces]
        # Per slot: the mask its next action must respect (None: every action allowed).
        self.masks: list[Mask | None] = [None] * len(self.agents)
        boxes = [s if s["kind"] == "box" else None for s in self.act_spaces]
        self.act_low = [None if s is None else np.array(s["low"], dtype=np.float32) for s in boxes]
        self.act_high = [None if s is None else np.array(s["high"], dtype=np.float32) for s in boxes]
        self.act_shape = [None if s is None else tuple(s["shape"]) for s in boxes]
        self.index_value = [np.array([k / len(self.agents)], dtype=np.float32) for k in range(len(self.agents))]
        self.hook: Callable[..., Any] | None = (
            load_hook(cfg["episode_metrics"], "episode_metrics") if cfg["episode_metrics"] else None)
        self.scene_hook: Callable[..., Any] | None = load_hook(cfg["scene"], "scene") if cfg["scene"] else None
        self.name: str = cfg["name"] or cfg["module"].rsplit(".", 1)[-1]
        self.active: list[str] = []

    def spec(self) -> Spec:
        return {"name": self.name, "agents": self.agents, "observation_spaces": self.obs_spaces,
                "action_spaces": self.act_spaces}

    def _obs(self, agent: str, value: Any) -> Observation:
        k = self.index[agent]
        if self.dict_obs[k]:
            if not hasattr(value, "keys") or "observation" not in value:
                raise AgentError(agent, "observation is not a dict with an `observation` entry, its space says it is")
            value = value["observation"]
        flat = np.asarray(value, dtype="<f4").ravel()
        width = flat.size + 1 if self.agent_index else flat.size
        if width != self.obs_width[k]:
            raise AgentError(agent, f"observation of {width} numbers, its space has {self.obs_width[k]}")
        if self.agent_index:
            return np.concatenate((flat, self.index_value[k]))
        return flat

    def reset(self, seed: int | None) -> Step:
        # The trainer's seeds are 64-bit; simulators that hand them to np.random.seed or to
        # SUMO's --seed accept 32 bits only.
        result = self.env.reset(seed=None if seed is None else seed & 0xFFFFFFFF)
        obs, infos = (result[0], result[1]) if isinstance(result, tuple) else (result, {})
        self._known(obs)
        self.active = [a for a in self.agents if a in obs]
        self.masks = [None] * len(self.agents)
        agents = []
        for k, agent in enumerate(self.agents):
            if agent in obs:
                agents.append(Agent(ACTIVE, 0.0, self._obs(agent, obs[agent]), self._mask(agent, k, obs[agent], infos)))
            else:
                agents.append(EMPTY)
        return Step(agents, {})

    def _known(self, obs: Mapping[str, Any]) -> None:
        for agent in obs:
            if agent not in self.index:
                raise AgentError(agent, f"is not one of possible_agents {self.agents}")

    def _mask(self, agent: str, k: int, value: Any, infos: Mapping[str, Any] | None) -> Mask | None:
        """The agent's action mask (None without one); remembered for checking its next action."""
        mask = None
        if self.dict_obs[k] and hasattr(value, "keys") and "action_mask" in value:
            mask = value["action_mask"]
        else:
            info = infos.get(agent) if infos else None
            if isinstance(info, dict):
                mask = info.get("action_mask")
        if mask is None:
            self.masks[k] = None
            return None
        n = self.mask_n[k]
        if n == 0:
            raise AgentError(agent, "an action mask for a Box action space (only Discrete ones take masks)")
        m = np.asarray(mask).ravel()
        if m.size != n:
            raise AgentError(agent, f"action mask of {m.size} flags, its action space Discrete({n}) has {n} actions")
        if m.dtype != np.bool_:
            if not np.isin(m, (0, 1)).all():
                raise AgentError(agent, f"action mask {m.tolist()} has values other than 0 and 1")
            m = m.astype(np.bool_)
        if not m.any():
            raise AgentError(agent, "action mask allows no action")
        self.masks[k] = m
        return m

    def _actions(self, flat: Actions) -> dict[str, Any]:
        width = self.stride
        if flat.size != width * len(self.agents):
            raise ValueError(f"{flat.size} action numbers for {len(self.agents)} agents of stride {width}")
        actions: dict[str, Any] = {}
        finite = bool(np.isfinite(flat).all())
        for agent in self.active:
            k = self.index[agent]
            a = flat[k * width:k * width + self.act_width[k]]
            if not finite and not np.isfinite(a).all():
                raise AgentError(agent, f"action {a.tolist()} is not finite")
            space = self.act_spaces[k]
            if space["kind"] == "discrete":
                v = float(a[0])
                if v != int(v) or not 0 <= v < space["n"]:
                    raise AgentError(agent, f"action {v} is not in Discrete({space['n']})")
                mask = self.masks[k]
                if mask is not None and not mask[int(v)]:
                    raise AgentError(agent, f"action {int(v)} is masked out (allowed: {np.flatnonzero(mask).tolist()})")
                actions[agent] = int(v)
            else:
                # Gaussian policies are unbounded; the space's bounds are the simulator's contract.
                actions[agent] = np.clip(a, self.act_low[k], self.act_high[k]).reshape(self.act_shape[k] or ())
        return actions

    def step(self, actions: Actions) -> Step:
        obs, rewards, terminations, truncations, infos = self.env.step(self._actions(actions))
        # The returned dicts say who is in the episode (reading env.agents would go through
        # PettingZoo's wrapper chain at every step).
        acted = set(self.active)
        self._known(obs)
        agents = []
        remaining = []
        for k, agent in enumerate(self.agents):
            terminated = bool(terminations.get(agent, False))
            truncated = bool(truncations.get(agent, False))
            if agent not in acted:
                if agent not in obs or terminated or truncated:
                    # Empty; or a life that ends where it starts (it never acts): left out.
                    self.masks[k] = None
                    agents.append(EMPTY)
                    continue
                # A new life joins this slot; its reward is for no action of its own.
                agents.append(Agent(ACTIVE | JOINED, 0.0, self._obs(agent, obs[agent]),
                                    self._mask(agent, k, obs[agent], infos)))
                remaining.append(agent)
                continue
            mask = None
            if not (terminated or truncated):
                if agent not in obs:
                    raise AgentError(agent, "left the episode without being terminated or truncated")
                remaining.append(agent)
                mask = self._mask(agent, k, obs[agent], infos)
            else:
                self.masks[k] = None
            flags = ACTIVE | (TERMINATED if terminated else 0) | (TRUNCATED if truncated else 0)
            if agent in obs:
                data = self._obs(agent, obs[agent])
            elif terminated:
                data = np.zeros(self.obs_width[k], dtype=np.float32)  # nothing is bootstrapped from it
            else:
                raise AgentError(agent, "no observation returned for an agent that goes on or is truncated")
            agents.append(Agent(flags, float(rewards.get(agent, 0.0)), data, mask))
        self.active = remaining
        metrics: dict[str, float] = {}
        if not remaining and self.hook is not None:
            metrics = self.hook(self.env) or {}
        # Not `ended`: a PettingZoo episode ends when its agents are gone.
        return Step(agents, metrics)

    def scene(self) -> dict[str, Any] | None:
        if self.scene_hook is None:
            return None
        scene: dict[str, Any] | None = self.scene_hook(self.env)
        return scene

    def close(self) -> None:
        close = getattr(self.env, "close", None)
        if close is not None:
            close()
