"""The Python half of the macrpo env worker (adapters/python-worker).

The Rust binary initialises the interpreter with the project's venv, loads the adapter contract
(`macrpo_adapter.py`, as module `macrpo_adapter`) and this module, and calls `main()`. From then
on this module speaks the worker protocol on the process's stdin and stdout; the format is
specified in adapters/python/src/protocol.rs, the trainer's side. Everything a simulator prints
goes to stderr: fd 1 is moved away before any simulator is imported.

Every env is an adapter that its kind's crate ships: a CREATE body
`{"adapter": {"module", "class", "source", "modules"}, "config": {...}}` makes the env as
`module.class(config)`, the module being `source` run once per process under the name `module`
(its tracebacks show its lines), after the modules it imports (`modules`: a list of
`{name, source}`, run the same way, in order). The class implements `macrpo_adapter.Adapter`.
"""

from __future__ import annotations

import json
import linecache
import os
import struct
import sys
import traceback
import types
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import macrpo_adapter

PROTOCOL_VERSION = 5
MAGIC = b"MACRPO-ENV-WORKER\x00"

# Trainer -> worker.
CREATE, RESET, STEP, CLOSE, SCENE_REQUEST, TIME_STEPS = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
# Worker -> trainer.
HELLO, SPEC, TRANSITION, SCENE, RATE, ERROR = 0x81, 0x82, 0x83, 0x84, 0x85, 0x8F
# What the trainer asked for, as an ERROR's `phase` names it.
PHASES = {CREATE: "create", RESET: "reset", STEP: "step", CLOSE: "close", SCENE_REQUEST: "scene",
          TIME_STEPS: "timing"}


def _read_exact(fd: int, n: int) -> bytes | None:
    chunks, left = [], n
    while left:
        chunk = os.read(fd, left)
        if not chunk:
            return None
        chunks.append(chunk)
        left -= len(chunk)
    return b"".join(chunks)


class TrainerGone(Exception):
    """The trainer closed its end of the reply pipe (it was killed): the worker just exits."""


def _write_frame(fd: int, tag: int, body: bytes) -> None:
    data = struct.pack("<IB", len(body) + 1, tag) + body
    view = memoryview(data)
    try:
        while view:
            view = view[os.write(fd, view):]
    except BrokenPipeError:
        raise TrainerGone from None


def _adapter_module(name: str, source: str) -> types.ModuleType:
    """The module `name` made from `source`, run once per process."""
    module = sys.modules.get(name)
    if module is not None and getattr(module, "__macrpo_source__", None) == source:
        return module
    filename = f"<{name}>"
    linecache.cache[filename] = (len(source), None, source.splitlines(True), filename)
    module = types.ModuleType(name)
    module.__file__ = filename
    module.__dict__["__macrpo_source__"] = source
    sys.modules[name] = module
    exec(compile(source, filename, "exec"), module.__dict__)  # noqa: S102 - the kind's own adapter
    return module


def create(cfg: dict[str, Any]) -> macrpo_adapter.Adapter:
    """The env of a CREATE body."""
    adapter = cfg["adapter"]
    for dep in adapter["modules"]:
        _adapter_module(dep["name"], dep["source"])
    module = _adapter_module(adapter["module"], adapter["source"])
    cls = getattr(module, adapter["class"], None)
    if cls is None:
        raise AttributeError(f"adapter module {adapter['module']} has no class `{adapter['class']}`")
    env: macrpo_adapter.Adapter = cls(cfg["config"])
    return env


def _error(phase: str, exc: BaseException) -> bytes:
    """An ERROR body; a `ConfigError`'s field and an `AgentError`'s agent go as data."""
    contract = sys.modules.get("macrpo_adapter")
    config_errors = (contract.ConfigError, contract.ConfigFileError) if contract is not None else ()
    agent_errors = (contract.AgentError,) if contract is not None else ()
    hook_errors = (contract.HookError,) if contract is not None else ()
    if isinstance(exc, hook_errors):
        # A user's hook: the traceback of what it raised (its own lines), none when the hook
        # returned something unusable (the message says what).
        cause = exc.__cause__
        shown = "".join(traceback.format_exception(cause)) if cause is not None else ""
    else:
        shown = "".join(traceback.format_exception(exc))
    info = {
        "phase": phase,
        "exception": type(exc).__name__,
        "message": str(exc),
        "traceback": shown,
        # Only the contract's errors name an agent or a setting; a simulator's exception with
        # attributes of those names does not.
        "agent": exc.agent if isinstance(exc, config_errors + agent_errors) else None,
        "missing_module": exc.name if isinstance(exc, ModuleNotFoundError) else None,
        "field": exc.field if isinstance(exc, config_errors) else None,
    }
    return json.dumps(info).encode()


def doctor() -> str:
    """A JSON report of this interpreter and the simulator packages (for `macrpo doctor`)."""
    import ctypes.util
    from importlib import metadata

    packages: dict[str, str | None] = {}
    for name in ("pettingzoo", "mpe2", "gymnasium", "numpy", "Box2D", "pygame-ce", "highway-env",
                 "eclipse-sumo", "libsumo", "traci", "sumolib", "mcap", "foxglove-sdk"):
        try:
            packages[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            packages[name] = None
    sumo_home = os.environ.get("SUMO_HOME")
    try:
        import sumo

        sumo_home = sumo.SUMO_HOME
    except Exception:  # noqa: BLE001 - only reported
        pass
    libraries = {lib: ctypes.util.find_library(lib) for lib in ("X11", "Xext", "Xrender", "GL")}
    return json.dumps({
        "python": sys.version.split()[0],
        "executable": sys.executable,
        "prefix": sys.prefix,
        "base_prefix": sys.base_prefix,
        "path": sys.path,
        "packages": packages,
        "sumo_home": sumo_home,
        "libraries": libraries,
    })


class Host:
    """The envs of one worker and the answer to each request: the protocol without its
    transport. `main` serves it over stdin and stdout; a Ray actor (the trainer's cluster
    driver, `macrpo_ray.py`) serves it over Ray calls."""

    def __init__(self, contract: str) -> None:
        # Here, not at the module's top: `doctor` reports on a venv without numpy, and numpy's
        # threads start after the worker pinned itself.
        self.encode_step = _adapter_module("macrpo_adapter", contract).encode_step
        import numpy

        self.np = numpy
        self.envs: list[macrpo_adapter.Adapter] = []

    def handle(self, tag: int, body: bytes) -> tuple[int, bytes] | None:
        """The reply (tag, body) to one request; None after CLOSE (the worker then exits).
        Every exception becomes an ERROR reply."""
        phase = PHASES.get(tag, f"message {tag:#x}")
        try:
            if tag == CREATE:
                env = create(json.loads(body))
                self.envs.append(env)
                return SPEC, json.dumps(env.spec()).encode()
            if tag == RESET:
                slot, has_seed, seed = struct.unpack("<IBQ", body)
                return TRANSITION, self.encode_step(self.envs[slot].reset(seed if has_seed else None))
            if tag == STEP:
                (slot,) = struct.unpack_from("<I", body)
                step = self.envs[slot].step(self.np.frombuffer(body, dtype="<f4", offset=4))
                return TRANSITION, self.encode_step(step)
            if tag == SCENE_REQUEST:
                (slot,) = struct.unpack("<I", body)
                return SCENE, json.dumps(self.envs[slot].scene()).encode()
            if tag == TIME_STEPS:
                slot, steps, seed = struct.unpack("<IIQ", body)
                return RATE, json.dumps({"steps_per_s": self.time_steps(self.envs[slot], steps, seed)}).encode()
            if tag == CLOSE:
                self.close()
                return None
            raise ValueError(f"unknown message tag {tag:#x}")
        except BaseException as exc:  # noqa: BLE001 - every failure goes back to the trainer
            return ERROR, _error(phase, exc)

    def time_steps(self, env: macrpo_adapter.Adapter, steps: int, seed: int) -> float:
        """Steps per second of `env` stepped `steps` times here, with no trainer in the loop:
        uniformly random actions among those each agent's mask allows, a new episode (seeded
        from `seed`, then unseeded) whenever one ends, as the trainer's episode rule has it.
        The baseline `macrpo bench --bridge` compares the round trips with."""
        import time

        spec = env.spec()
        spaces = spec["action_spaces"]
        idle = bool(spec.get("idle_steps", False))
        widths = [int(self.np.prod(sp["shape"])) if sp["kind"] == "box" else 1 for sp in spaces]
        stride = max(widths, default=1)
        rng = self.np.random.default_rng(seed)
        actions = self.np.zeros(len(spaces) * stride, dtype="<f4")
        done = TERMINATED_OR_TRUNCATED
        step = env.reset(seed)
        start = time.perf_counter()
        for _ in range(steps):
            for k, agent in enumerate(step.agents):
                sp = spaces[k]
                if sp["kind"] == "discrete":
                    allowed = self.np.flatnonzero(agent.mask) if agent.mask is not None else None
                    choice = rng.choice(allowed) if allowed is not None and len(allowed) else rng.integers(sp["n"])
                    actions[k * stride] = float(choice)
                else:
                    actions[k * stride:k * stride + widths[k]] = rng.uniform(-1.0, 1.0, size=widths[k])
            step = env.step(actions)
            over = step.ended if idle else (step.ended or all(
                not (a.flags & ACTIVE) or a.flags & done for a in step.agents))
            if over:
                step = env.reset(None)
        return steps / (time.perf_counter() - start)

    def close(self) -> None:
        """Closes every env (their simulators)."""
        for env in self.envs:
            env.close()
        self.envs.clear()


# An agent's flags (macrpo_adapter's, which loads after this module).
ACTIVE, TERMINATED_OR_TRUNCATED = 1, 2 | 4


def hello(info: dict[str, Any]) -> bytes:
    """The HELLO body: the magic, the protocol version and `info` as JSON."""
    return MAGIC + struct.pack("<I", PROTOCOL_VERSION) + json.dumps(info).encode()


def main(cpu: int | None, contract: str) -> int:
    """Serves the trainer until it closes the pipe; `contract` is the source of
    `macrpo_adapter.py`, loaded (as module `macrpo_adapter`) once this process is pinned and
    fd 1 is moved away, so that numpy's threads start on the pinned CPU."""
    if cpu is not None:
        # Share a core with the trainer thread that steps this worker's envs: a round trip
        # between processes on one core costs a few microseconds, across cores of a VM tens.
        os.sched_setaffinity(0, {cpu})
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    out_fd = os.dup(1)
    os.dup2(2, 1)
    in_fd = 0
    _write_frame(out_fd, HELLO, hello({"python": sys.version.split()[0], "prefix": sys.prefix, "pid": os.getpid()}))
    host = Host(contract)
    while True:
        header = _read_exact(in_fd, 5)
        if header is None:
            return 0  # the trainer closed the pipe
        length, tag = struct.unpack("<IB", header)
        body = _read_exact(in_fd, length - 1) if length > 1 else b""
        if body is None:
            return 0
        reply = host.handle(tag, body)
        if reply is None:
            return 0
        try:
            _write_frame(out_fd, *reply)
        except TrainerGone:
            return 0  # the trainer was killed: nobody is left to answer
