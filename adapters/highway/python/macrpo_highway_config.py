"""The highway-env config of a `[env.highway]` table, and the checks only highway-env can make.

`HighwayConfig::validate` (adapters/highway/src/config.rs) has checked the table already: the
adapter's own keys are not in `config`, its `observation` and `action` tables hold only
`observation_config` and `action_config`, and the timing settings given are positive numbers.
What is left needs highway-env itself: its env ids, the settings each env and each observation
or action type has, and its defaults. Errors are `ConfigError`s whose field is relative to
`[env.highway]` (`config.duraton`).
"""

from __future__ import annotations

import copy
import importlib
import inspect
import math
import os
from collections.abc import Mapping
from typing import Any

# highway-env imports pygame, which would greet on stdout and look for a display.
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import gymnasium as gym
import highway_env  # noqa: F401 - registers highway-env's envs with gymnasium
import highway_env.envs.common.action as action_types
import highway_env.envs.common.observation as observation_types

from macrpo_adapter import ConfigError

# The meta-actions `action` picks, as highway-env's intersection configures them
# (MultiAgentIntersectionEnv and ContinuousIntersectionEnv, highway-env 1.12).
ACTIONS: dict[str, dict[str, Any]] = {
    "discrete": {"type": "DiscreteMetaAction", "longitudinal": True, "lateral": False, "target_speeds": [0, 4.5, 9]},
    "continuous": {"type": "ContinuousAction", "steering_range": [-math.pi / 3, math.pi / 3], "longitudinal": True,
                   "lateral": True, "dynamical": True},
}


def merge(base: Mapping[str, Any], given: Mapping[str, Any]) -> dict[str, Any]:
    """`base` with `given` merged in: nested dicts key by key, anything else replaced."""
    out = copy.deepcopy(dict(base))
    for k, v in given.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def env_class(env_id: str) -> type[Any]:
    """The class of highway-env's env `env_id`."""
    try:
        spec = gym.spec(env_id)
    except gym.error.Error as exc:
        known = sorted(k for k, s in gym.registry.items() if str(s.entry_point).startswith("highway_env."))
        raise ConfigError("env_id", f"`{env_id}` is not a highway-env env ({exc}); highway-env has "
                                    + ", ".join(known)) from None
    entry = spec.entry_point
    if not isinstance(entry, str) or not entry.startswith("highway_env."):
        raise ConfigError("env_id", f"`{env_id}` is not one of highway-env's envs (entry point {entry})")
    module, _, name = entry.partition(":")
    cls: type[Any] = getattr(importlib.import_module(module), name)
    return cls


def class_parameters(cls: type[Any]) -> set[str]:
    """The keyword parameters of `cls` and its bases' constructors (highway-env's observation
    and action types take their settings as keyword arguments, and ignore unknown ones)."""
    names = set()
    for c in cls.__mro__:
        init = c.__dict__.get("__init__")
        if init is None:
            continue
        for p in inspect.signature(init).parameters.values():
            if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY) and p.name not in ("self", "env"):
                names.add(p.name)
    return names


def type_class(kind: str, name: str) -> type[Any] | None:
    """highway-env's observation (`kind` "observation") or action class for a config `type`."""
    module = observation_types if kind == "observation" else action_types
    for candidate in (name, f"{name}Observation", f"{name.removesuffix('s')}Observation"):
        cls = getattr(module, candidate, None)
        if isinstance(cls, type):
            return cls
    return None


def check_type_settings(settings: Mapping[str, Any], given: Mapping[str, Any], kind: str, field: str) -> None:
    """Keys of `given` (the scenario's part of the observation or action config `settings`)
    that its type does not take are errors (highway-env would ignore them)."""
    cls = type_class(kind, settings.get("type", ""))
    if cls is None:
        raise ConfigError(f"{field}.type", f"highway-env has no {kind} type `{settings.get('type')}`")
    known = class_parameters(cls) | {"type"}
    for k in given:
        if k not in known:
            raise ConfigError(f"{field}.{k}", f"highway-env's {cls.__name__} has no setting `{k}`; its "
                                              "settings are " + ", ".join(sorted(known)))


def check_timing(config: Mapping[str, Any]) -> None:
    """The decision rate against the simulation rate, one of them possibly the env's default."""
    if config["simulation_frequency"] < config["policy_frequency"]:
        raise ConfigError("config.policy_frequency", f"{config['policy_frequency']} decisions per second is more "
                          f"than simulation_frequency ({config['simulation_frequency']} Hz): no simulation "
                          "step would apply an action")


def build_config(cfg: Mapping[str, Any]) -> tuple[type[Any], dict[str, Any]]:
    """(env class, the highway-env config dict) for the resolved `[env.highway]` table `cfg`."""
    cls = env_class(cfg["env_id"])
    defaults: dict[str, Any] = cls.default_config()
    given: dict[str, Any] = cfg["config"]
    for k in given:
        if k not in defaults:
            raise ConfigError(f"config.{k}", f"{cfg['env_id']} has no setting `{k}`; its settings are "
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
    check_type_settings(config["observation"]["observation_config"], given_obs, "observation",
                        "config.observation.observation_config")
    check_type_settings(config["action"]["action_config"], given.get("action", {}).get("action_config", {}),
                        "action", "config.action.action_config")
    check_timing(config)
    return cls, config
