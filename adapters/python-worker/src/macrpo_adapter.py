"""The contract between the env worker and the adapters it hosts.

The worker (`worker.py`) loads this module first, as `macrpo_adapter`, so every adapter imports
it by that name: PettingZoo's (adapters/python/python/macrpo_pettingzoo.py), SUMO's
(adapters/sumo/python/) and highway-env's (adapters/highway/python/) alike. An adapter is a
class made from the resolved config dict of its kind (the serde form of the Rust config, every
default written out: Rust owns the settings, the adapter checks only what the simulator alone
can know) that implements `Adapter`; its `reset` and `step` return a `Step`, which the worker
encodes for the trainer (adapters/python/src/protocol.rs is the wire format). Errors an adapter
can pin on a setting or an agent are `ConfigError` and `AgentError`: the worker sends their
`field` and `agent` to the trainer as data, which names them under the scenario's env table.
"""

from __future__ import annotations

import importlib.util
import math
import os
import struct
from collections.abc import Callable, Mapping, Sequence
from types import ModuleType
from typing import Any, NamedTuple, NotRequired, Protocol, TypedDict

import numpy as np
import numpy.typing as npt

# An agent's flags in a `Step` (a slot with none of them is empty: no agent there now).
ACTIVE = 1
"""The agent is in the episode at this step (it acts next unless it is also done)."""
TERMINATED = 2
"""The agent's life ended at this step for a reason of the task (its last value is 0)."""
TRUNCATED = 4
"""The agent's life was cut off at this step (the time limit; its value is bootstrapped)."""
JOINED = 8
"""A new life starts in this slot at this step (its reward is not for an action of its own)."""
# Wire-only flags: the worker sets them from an `Agent`'s `mask` and `life`.
MASK = 16
LIFE = 32
AGENT_FLAGS = ACTIVE | TERMINATED | TRUNCATED | JOINED

Observation = npt.NDArray[np.float32]
Mask = npt.NDArray[np.bool_]
Actions = npt.NDArray[np.float32]
"""A STEP's actions: `spec()`'s action stride numbers per slot, slot k's at `k * stride`
(discrete actions as indices)."""


class Agent(NamedTuple):
    """One possible agent's part of a `Step`."""

    flags: int
    """ACTIVE, TERMINATED, TRUNCATED, JOINED or'ed (0: an empty slot)."""
    reward: float
    """The reward for the agent's last action (0 where it joins or is empty)."""
    obs: Observation | None
    """The flat float32 observation of an active agent (None for an empty slot)."""
    mask: Mask | None = None
    """A discrete agent's allowed actions for its next step (None: all allowed)."""
    life: str | None = None
    """The name of the life that starts here, where the simulator has one (a vehicle id)."""


EMPTY = Agent(0, 0.0, None)
"""The entry of a slot with no agent in it."""


class Step(NamedTuple):
    """What `Adapter.reset` and `Adapter.step` return."""

    agents: Sequence[Agent]
    """One entry per possible agent, in `spec()["agents"]` order."""
    metrics: Mapping[str, float]
    """The episode's metrics, given once at the step where it ends (else empty)."""
    ended: bool = False
    """The adapter ended the episode at this step (needed by an adapter with `idle_steps`,
    whose episodes may end with nobody active)."""


class Space(TypedDict, total=False):
    """A space as the trainer reads it: `{"kind": "box", "shape", "low", "high"}` or
    `{"kind": "discrete", "n"}`; bounds are numbers or the strings "inf" and "-inf"."""

    kind: str
    shape: list[int]
    low: list[float | str]
    high: list[float | str]
    n: int


class Spec(TypedDict):
    """What `Adapter.spec` returns."""

    name: str
    agents: list[str]
    observation_spaces: list[Space]
    action_spaces: list[Space]
    groups: NotRequired[list[str]]
    """Each agent's group, in `agents` order, where agents of different kinds have different
    spaces (without: the groups of the agent names, as PettingZoo names them)."""
    idle_steps: NotRequired[bool]
    """Steps with no active agent may happen (vehicles not yet on the road)."""
    notes: NotRequired[list[str]]
    """Facts for someone checking a scenario, one sentence each (`macrpo scenario check`
    prints them)."""


class Adapter(Protocol):
    """An env as the worker hosts it; made as `Class(config)` from the resolved config dict."""

    def spec(self) -> Spec:
        """The env's agents and their spaces."""
        ...

    def reset(self, seed: int | None) -> Step:
        """Starts an episode (the seed is the trainer's, 64 bits)."""
        ...

    def step(self, actions: Actions) -> Step:
        """Applies the active agents' actions and advances one decision."""
        ...

    def scene(self) -> dict[str, Any] | None:
        """The scene for recordings (a JSON-able dict), or None where the env draws none."""
        ...

    def close(self) -> None:
        """Releases the simulator."""
        ...


class ConfigError(ValueError):
    """A setting the simulator refuses. `field` is dotted and relative to the kind's table
    (`signals.ids` under `[env.sumo]`); `agent` names the agent it concerns, if one."""

    def __init__(self, field: str, message: str, agent: str | None = None) -> None:
        super().__init__(message)
        self.field = field
        self.agent = agent


class ConfigFileError(ConfigError, FileNotFoundError):
    """A setting names a file that does not exist or cannot be used (`field` as for
    `ConfigError`)."""


class AgentError(Exception):
    """A problem one agent caused at run time (an action its mask forbids, a bad observation)."""

    def __init__(self, agent: str, message: str) -> None:
        super().__init__(message)
        self.agent = agent


class HookError(RuntimeError):
    """A user's hook raised: the message names the hook's field and function; the hook's own
    traceback is chained."""


_HOOK_MODULES: dict[str, ModuleType] = {}


def load_hook(spec: str, field: str) -> Callable[..., Any]:
    """`/abs/file.py:function` -> a function calling it, whose exceptions become `HookError`s
    naming `field`. One module per file and process: the hooks of one file share its state."""
    path, sep, name = spec.rpartition(":")
    if not sep or not path or not name:
        raise ConfigError(field, f"`{spec}` is not FILE.py:FUNCTION")
    if not os.path.isfile(path):
        raise ConfigFileError(field, f"no file {path}")
    module = _HOOK_MODULES.get(path)
    if module is None:
        module_spec = importlib.util.spec_from_file_location(f"macrpo_hook_{abs(hash(path))}", path)
        if module_spec is None or module_spec.loader is None:
            raise ConfigFileError(field, f"{path} cannot be loaded as a Python file")
        module = importlib.util.module_from_spec(module_spec)
        try:
            module_spec.loader.exec_module(module)
        except Exception as e:  # a hook file that does not run is a config error
            raise ConfigError(field, f"{path} failed to load: {type(e).__name__}: {e}") from e
        _HOOK_MODULES[path] = module
    function = getattr(module, name, None)
    if not callable(function):
        raise ConfigError(field, f"{path} has no function `{name}`")

    def call(*args: Any) -> Any:
        try:
            return function(*args)
        except Exception as e:
            raise HookError(f"{field} ({path}:{name}) raised {type(e).__name__}: {e}") from e

    return call


def bound(x: float) -> float | str:
    """A space bound for JSON: infinities as the strings "inf" and "-inf"."""
    x = float(x)
    if x == math.inf:
        return "inf"
    if x == -math.inf:
        return "-inf"
    return x


def box(low: Sequence[float] | npt.NDArray[Any], high: Sequence[float] | npt.NDArray[Any],
        shape: Sequence[int] | None = None) -> Space:
    """A Box space of flat bounds (`shape` defaults to their length)."""
    lows = [bound(v) for v in np.asarray(low, dtype=np.float64).ravel()]
    highs = [bound(v) for v in np.asarray(high, dtype=np.float64).ravel()]
    return {"kind": "box", "shape": list(shape) if shape is not None else [len(lows)], "low": lows, "high": highs}


def discrete(n: int) -> Space:
    """A Discrete(n) space (actions 0..n-1)."""
    return {"kind": "discrete", "n": int(n)}


def encode_metrics(metrics: Mapping[str, float]) -> bytes:
    """The metrics part of a TRANSITION body."""
    parts = [struct.pack("<I", len(metrics))]
    for name, value in metrics.items():
        encoded = str(name).encode()
        parts.append(struct.pack("<I", len(encoded)) + encoded + struct.pack("<d", float(value)))
    return b"".join(parts)


def encode_step(step: Step) -> bytes:
    """The TRANSITION body of a `Step`."""
    agents, metrics, ended = step
    parts = [struct.pack("<I", len(agents))]
    for flags, reward, obs, mask, life in agents:
        if flags & ~AGENT_FLAGS:
            raise ValueError(f"bad agent flags {flags:#x}")
        data = b"" if obs is None else np.ascontiguousarray(obs, dtype="<f4").ravel().tobytes()
        flags |= (MASK if mask is not None else 0) | (LIFE if life is not None else 0)
        parts.append(struct.pack("<BfI", flags, float(reward), len(data) // 4))
        parts.append(data)
        if mask is not None:
            m = np.asarray(mask, dtype=np.bool_).ravel()
            parts.append(struct.pack("<I", m.size) + m.astype(np.uint8).tobytes())
        if life is not None:
            name = str(life).encode()
            parts.append(struct.pack("<I", len(name)) + name)
    parts.append(encode_metrics(metrics))
    parts.append(struct.pack("<B", 1 if ended else 0))
    return b"".join(parts)
