"""The Python half of the macrpo env worker (adapters/python-worker).

The Rust binary initialises the interpreter with the project's venv and calls `main()`. From
then on this module speaks the worker protocol on the process's stdin and stdout; the format
is specified in adapters/python/src/protocol.rs, the trainer's side. Everything a simulator
prints goes to stderr: fd 1 is moved away before any simulator is imported.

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

Adapters of other crates (e.g. SUMO's, adapters/sumo/python/macrpo_sumo.py): a CREATE body of
the form `{"adapter": {"module", "class", "source", "modules"}, "config": {...}}` makes the env
as `module.class(config)`, the module being `source` run once per process under the name
`module` (its tracebacks show its lines), after the modules it imports (`modules`: a list of
`{name, source}`, run the same way). Such a class has `spec()` (the SPEC dict, optionally with
`groups` and `idle_steps`), `reset(seed)` and `step(actions)` returning `(agents, metrics)` or
`(agents, metrics, ended)`: per possible agent `(flags, reward, obs, mask)` or
`(flags, reward, obs, mask, life)` (flags ACTIVE/TERMINATED/TRUNCATED/JOINED, obs a float32
array or None, mask a bool array or None, life the name of a life that starts here or None),
the episode metrics dict (empty until the episode ends) and whether the adapter ended the
episode at this step (the protocol's `ended`, needed by an adapter with `idle_steps`),
`scene()` (a dict or None), `close()`, and the list `active` (agents named in errors).
"""

import importlib
import importlib.util
import json
import linecache
import os
import struct
import sys
import traceback
import types

PROTOCOL_VERSION = 3
MAGIC = b"MACRPO-ENV-WORKER\x00"

# Trainer -> worker.
CREATE, RESET, STEP, CLOSE, SCENE_REQUEST = 0x01, 0x02, 0x03, 0x04, 0x05
# Worker -> trainer.
HELLO, SPEC, TRANSITION, SCENE, ERROR = 0x81, 0x82, 0x83, 0x84, 0x8F

ACTIVE, TERMINATED, TRUNCATED, JOINED, MASK, LIFE = 1, 2, 4, 8, 16, 32


class AgentError(Exception):
    """A problem the adapter can pin on one agent (a bad action, a missing observation)."""

    def __init__(self, agent, message):
        super().__init__(message)
        self.agent = agent


def _read_exact(fd, n):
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


def _write_frame(fd, tag, body):
    data = struct.pack("<IB", len(body) + 1, tag) + body
    view = memoryview(data)
    try:
        while view:
            view = view[os.write(fd, view):]
    except BrokenPipeError:
        raise TrainerGone from None


def _bound(x):
    x = float(x)
    if x == float("inf"):
        return "inf"
    if x == -float("inf"):
        return "-inf"
    return x


def _describe_space(space, agent, what):
    import numpy as np
    from gymnasium import spaces

    if isinstance(space, spaces.Box):
        low = np.broadcast_to(space.low, space.shape).astype(np.float64).ravel()
        high = np.broadcast_to(space.high, space.shape).astype(np.float64).ravel()
        return {"kind": "box", "shape": list(space.shape), "low": [_bound(v) for v in low], "high": [_bound(v) for v in high]}
    if isinstance(space, spaces.Discrete):
        if int(space.start) != 0:
            raise AgentError(agent, f"{what} space {space} starts at {space.start}; only Discrete(n) from 0 is supported")
        return {"kind": "discrete", "n": int(space.n)}
    raise AgentError(agent, f"{what} space {space!r} is not supported (Box and Discrete are)")


def _observation_entry(space, agent, action_space):
    """(the space observations are read from, whether observations are PettingZoo's
    `{"observation", "action_mask"}` dicts); checks the mask entry against the action space."""
    from gymnasium import spaces

    if not isinstance(space, spaces.Dict):
        return space, False
    keys = set(space.spaces)
    if "observation" not in keys or not keys <= {"observation", "action_mask"}:
        raise AgentError(agent, f"Dict observation space with entries {sorted(keys)}: only PettingZoo's "
                                "{'observation', 'action_mask'} is supported")
    if "action_mask" in keys:
        if not isinstance(action_space, spaces.Discrete):
            raise AgentError(agent, f"an action mask for the action space {action_space} (only Discrete ones take masks)")
        shape = tuple(space["action_mask"].shape or ())
        if shape != (int(action_space.n),):
            raise AgentError(agent, f"action mask space of shape {shape}, its action space {action_space} "
                                    f"needs ({int(action_space.n)},)")
    return space["observation"], True


def _load_hook(spec, what):
    """`FILE.py:FUNCTION` -> the function."""
    path, _, name = spec.rpartition(":")
    if not path or not name:
        raise ValueError(f"{what} hook `{spec}` is not FILE.py:FUNCTION")
    module_spec = importlib.util.spec_from_file_location(f"macrpo_hook_{abs(hash(path))}", path)
    if module_spec is None or module_spec.loader is None:
        raise FileNotFoundError(f"{what} hook file {path} cannot be loaded")
    module = importlib.util.module_from_spec(module_spec)
    module_spec.loader.exec_module(module)
    function = getattr(module, name, None)
    if function is None:
        raise AttributeError(f"{what} hook file {path} has no function `{name}`")
    return function


class PettingZooAdapter:
    """One PettingZoo Parallel env, mapped onto the trainer's env trait."""

    def __init__(self, cfg):
        import numpy as np

        self.np = np
        for entry in cfg.get("python_path", []):
            if entry not in sys.path:
                sys.path.insert(0, entry)
        module = importlib.import_module(cfg["module"])
        constructor = getattr(module, cfg.get("constructor") or "parallel_env", None)
        if constructor is None:
            raise AttributeError(f"module {cfg['module']} has no `{cfg.get('constructor') or 'parallel_env'}`")
        self.env = constructor(**cfg.get("kwargs", {}))
        for needed in ("possible_agents", "reset", "step", "observation_space", "action_space"):
            if not hasattr(self.env, needed):
                raise TypeError(f"{cfg['module']}.{cfg.get('constructor')}(...) is not a PettingZoo Parallel env (no `{needed}`)")
        self.agents = list(self.env.possible_agents)
        self.index = {a: k for k, a in enumerate(self.agents)}
        entries = [_observation_entry(self.env.observation_space(a), a, self.env.action_space(a)) for a in self.agents]
        self.dict_obs = [d for _, d in entries]
        self.obs_spaces = [_describe_space(space, a, "observation") for (space, _), a in zip(entries, self.agents)]
        self.act_spaces = [_describe_space(self.env.action_space(a), a, "action") for a in self.agents]
        self.agent_index = bool(cfg.get("append_agent_index"))
        if self.agent_index:
            for k, s in enumerate(self.obs_spaces):
                if s["kind"] != "box":
                    raise AgentError(self.agents[k], "append_agent_index needs a Box observation space")
                s["shape"] = [int(np.prod(s["shape"])) + 1]
                s["low"].append(0.0)
                s["high"].append(1.0)
        self.obs_width = [int(np.prod(s["shape"])) if s["kind"] == "box" else 1 for s in self.obs_spaces]
        self.act_width = [int(np.prod(s["shape"])) if s["kind"] == "box" else 1 for s in self.act_spaces]
        # Numbers per slot in a STEP's actions (the trainer's EnvSpec::action_stride).
        self.stride = max(self.act_width)
        self.mask_n = [s["n"] if s["kind"] == "discrete" else 0 for s in self.act_spaces]
        # Per slot: the mask its next action must respect (None: every action allowed).
        self.masks = [None] * len(self.agents)
        self.act_low = [np.array(s["low"], dtype=np.float32) if s["kind"] == "box" else None for s in self.act_spaces]
        self.act_high = [np.array(s["high"], dtype=np.float32) if s["kind"] == "box" else None for s in self.act_spaces]
        self.act_shape = [tuple(s["shape"]) if s["kind"] == "box" else None for s in self.act_spaces]
        self.index_value = [np.float32(k / len(self.agents)) for k in range(len(self.agents))]
        self.hook = _load_hook(cfg["episode_metrics"], "episode_metrics") if cfg.get("episode_metrics") else None
        self.scene_hook = _load_hook(cfg["scene"], "scene") if cfg.get("scene") else None
        self.name = cfg.get("name") or cfg["module"].rsplit(".", 1)[-1]
        self.active = []

    def spec(self):
        return {"name": self.name, "agents": self.agents, "observation_spaces": self.obs_spaces, "action_spaces": self.act_spaces}

    def _obs(self, agent, value):
        k = self.index[agent]
        if self.dict_obs[k]:
            if not hasattr(value, "keys") or "observation" not in value:
                raise AgentError(agent, "observation is not a dict with an `observation` entry, its space says it is")
            value = value["observation"]
        flat = self.np.asarray(value, dtype="<f4").ravel()
        width = flat.size + 1 if self.agent_index else flat.size
        if width != self.obs_width[k]:
            raise AgentError(agent, f"observation of {width} numbers, its space has {self.obs_width[k]}")
        if self.agent_index:
            return flat.tobytes() + self.index_value[k].tobytes()
        return flat.tobytes()

    def reset(self, seed):
        # The trainer's seeds are 64-bit; simulators that hand them to np.random.seed or to
        # SUMO's --seed accept 32 bits only.
        result = self.env.reset(seed=None if seed is None else seed & 0xFFFFFFFF)
        obs, infos = (result[0], result[1]) if isinstance(result, tuple) else (result, {})
        self._known(obs)
        self.active = [a for a in self.agents if a in obs]
        self.masks = [None] * len(self.agents)
        parts = [struct.pack("<I", len(self.agents))]
        for k, agent in enumerate(self.agents):
            if agent in obs:
                mask = self._mask(agent, k, obs[agent], infos)
                parts.append(struct.pack("<BfI", ACTIVE | (MASK if mask else 0), 0.0, self.obs_width[k]))
                parts.append(self._obs(agent, obs[agent]))
                parts.append(mask)
            else:
                parts.append(struct.pack("<BfI", 0, 0.0, 0))
        parts.append(struct.pack("<IB", 0, 0))  # no metrics, not ended
        return b"".join(parts)

    def _known(self, obs):
        for agent in obs:
            if agent not in self.index:
                raise AgentError(agent, f"is not one of possible_agents {self.agents}")

    def _mask(self, agent, k, value, infos):
        """The wire bytes of the agent's action mask (empty without one); remembers it for
        checking its next action."""
        mask = None
        if self.dict_obs[k] and hasattr(value, "keys") and "action_mask" in value:
            mask = value["action_mask"]
        else:
            info = infos.get(agent) if infos else None
            if isinstance(info, dict):
                mask = info.get("action_mask")
        if mask is None:
            self.masks[k] = None
            return b""
        np = self.np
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
        return struct.pack("<I", n) + m.astype(np.uint8).tobytes()

    def _actions(self, flat):
        np = self.np
        width = self.stride
        if flat.size != width * len(self.agents):
            raise ValueError(f"{flat.size} action numbers for {len(self.agents)} agents of stride {width}")
        actions = {}
        finite = bool(np.isfinite(flat).all())
        for agent in self.active:
            k = self.index[agent]
            a = flat[k * width:k * width + self.act_width[k]]
            if not finite and not np.isfinite(a).all():
                raise AgentError(agent, f"action {a.tolist()} is not finite")
            if self.act_spaces[k]["kind"] == "discrete":
                v = float(a[0])
                if v != int(v) or not 0 <= v < self.act_spaces[k]["n"]:
                    raise AgentError(agent, f"action {v} is not in Discrete({self.act_spaces[k]['n']})")
                mask = self.masks[k]
                if mask is not None and not mask[int(v)]:
                    raise AgentError(agent, f"action {int(v)} is masked out (allowed: {np.flatnonzero(mask).tolist()})")
                actions[agent] = int(v)
            else:
                # Gaussian policies are unbounded; the space's bounds are the simulator's contract.
                actions[agent] = np.clip(a, self.act_low[k], self.act_high[k]).reshape(self.act_shape[k])
        return actions

    def step(self, flat):
        actions = self._actions(flat)
        obs, rewards, terminations, truncations, infos = self.env.step(actions)
        # The returned dicts say who is in the episode (reading env.agents would go through
        # PettingZoo's wrapper chain at every step).
        acted = set(self.active)
        self._known(obs)
        parts = [struct.pack("<I", len(self.agents))]
        remaining = []
        for k, agent in enumerate(self.agents):
            terminated = bool(terminations.get(agent, False))
            truncated = bool(truncations.get(agent, False))
            if agent not in acted:
                if agent not in obs or terminated or truncated:
                    # Empty; or a life that ends where it starts (it never acts): left out.
                    self.masks[k] = None
                    parts.append(struct.pack("<BfI", 0, 0.0, 0))
                    continue
                # A new life joins this slot; its reward is for no action of its own.
                mask = self._mask(agent, k, obs[agent], infos)
                parts.append(struct.pack("<BfI", ACTIVE | JOINED | (MASK if mask else 0), 0.0, self.obs_width[k]))
                parts.append(self._obs(agent, obs[agent]))
                parts.append(mask)
                remaining.append(agent)
                continue
            mask = b""
            if not (terminated or truncated):
                if agent not in obs:
                    raise AgentError(agent, "left the episode without being terminated or truncated")
                remaining.append(agent)
                mask = self._mask(agent, k, obs[agent], infos)
            else:
                self.masks[k] = None
            flags = ACTIVE | (TERMINATED if terminated else 0) | (TRUNCATED if truncated else 0) | (MASK if mask else 0)
            if agent in obs:
                data = self._obs(agent, obs[agent])
            elif terminated:
                data = bytes(4 * self.obs_width[k])  # nothing is bootstrapped from it
            else:
                raise AgentError(agent, "no observation returned for an agent that goes on or is truncated")
            parts.append(struct.pack("<BfI", flags, float(rewards.get(agent, 0.0)), self.obs_width[k]))
            parts.append(data)
            parts.append(mask)
        self.active = remaining
        metrics = {}
        if not remaining and self.hook is not None:
            metrics = self.hook(self.env) or {}
        parts.append(_encode_metrics(metrics))
        parts.append(b"\x00")  # not `ended`: a PettingZoo episode ends when its agents are gone
        return b"".join(parts)

    def scene(self):
        return json.dumps(self.scene_hook(self.env) if self.scene_hook is not None else None).encode()

    def close(self):
        close = getattr(self.env, "close", None)
        if close is not None:
            close()


def _encode_metrics(metrics):
    """The metrics part of a TRANSITION body."""
    parts = [struct.pack("<I", len(metrics))]
    for name, value in metrics.items():
        encoded = str(name).encode()
        parts.append(struct.pack("<I", len(encoded)) + encoded + struct.pack("<d", float(value)))
    return b"".join(parts)


def encode_transition(agents, metrics, ended=False):
    """A TRANSITION body from an adapter's `(agents, metrics)` or `(agents, metrics, ended)`
    (see the module docstring)."""
    import numpy as np

    parts = [struct.pack("<I", len(agents))]
    for entry in agents:
        flags, reward, obs, mask = entry[:4]
        life = entry[4] if len(entry) > 4 else None
        if flags & ~(ACTIVE | TERMINATED | TRUNCATED | JOINED):
            raise ValueError(f"bad agent flags {flags:#x}")
        obs = b"" if obs is None else np.ascontiguousarray(obs, dtype="<f4").ravel().tobytes()
        flags |= (MASK if mask is not None else 0) | (LIFE if life is not None else 0)
        parts.append(struct.pack("<BfI", flags, float(reward), len(obs) // 4))
        parts.append(obs)
        if mask is not None:
            m = np.asarray(mask, dtype=np.bool_).ravel()
            parts.append(struct.pack("<I", m.size) + m.astype(np.uint8).tobytes())
        if life is not None:
            name = str(life).encode()
            parts.append(struct.pack("<I", len(name)) + name)
    parts.append(_encode_metrics(metrics))
    parts.append(struct.pack("<B", 1 if ended else 0))
    return b"".join(parts)


def _adapter_module(name, source):
    """The module `name` made from `source`, run once per process."""
    module = sys.modules.get(name)
    if module is not None and getattr(module, "__macrpo_source__", None) == source:
        return module
    filename = f"<{name}>"
    linecache.cache[filename] = (len(source), None, source.splitlines(True), filename)
    module = types.ModuleType(name)
    module.__file__ = filename
    module.__macrpo_source__ = source
    sys.modules[name] = module
    exec(compile(source, filename, "exec"), module.__dict__)  # noqa: S102 - the kind's own adapter
    return module


class HostedAdapter:
    """An env of an adapter shipped by another crate (see the module docstring)."""

    def __init__(self, cfg):
        adapter = cfg["adapter"]
        for dep in adapter.get("modules", []):
            _adapter_module(dep["name"], dep["source"])
        module = _adapter_module(adapter["module"], adapter["source"])
        cls = getattr(module, adapter["class"], None)
        if cls is None:
            raise AttributeError(f"adapter module {adapter['module']} has no class `{adapter['class']}`")
        self.inner = cls(cfg["config"])

    @property
    def active(self):
        return list(getattr(self.inner, "active", []))

    def spec(self):
        return self.inner.spec()

    def reset(self, seed):
        return encode_transition(*self.inner.reset(seed))

    def step(self, flat):
        return encode_transition(*self.inner.step(flat))

    def scene(self):
        return json.dumps(self.inner.scene()).encode()

    def close(self):
        self.inner.close()


def _error(phase, exc, adapter):
    info = {
        "phase": phase,
        "exception": type(exc).__name__,
        "message": str(exc),
        "traceback": "".join(traceback.format_exception(exc)),
        "agent": getattr(exc, "agent", None),
        "missing_module": exc.name if isinstance(exc, ModuleNotFoundError) else None,
        # A config error of an adapter: the field of the env's settings it concerns.
        "field": getattr(exc, "field", None),
    }
    if info["agent"] is None and adapter is not None:
        named = [a for a in adapter.active if a in info["message"]]
        if len(named) == 1:
            info["agent"] = named[0]
    return json.dumps(info).encode()


def doctor():
    """A JSON report of this interpreter and the simulator packages (for `macrpo doctor`)."""
    import ctypes.util
    from importlib import metadata

    packages = {}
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


def main(cpu=None):
    if cpu is not None:
        # Share a core with the trainer thread that steps this worker's envs: a round trip
        # between processes on one core costs a few microseconds, across cores of a VM tens.
        os.sched_setaffinity(0, {cpu})
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    out_fd = os.dup(1)
    os.dup2(2, 1)
    in_fd = 0
    info = json.dumps({"python": sys.version.split()[0], "prefix": sys.prefix, "pid": os.getpid()}).encode()
    _write_frame(out_fd, HELLO, MAGIC + struct.pack("<I", PROTOCOL_VERSION) + info)
    envs = []
    np = None
    while True:
        header = _read_exact(in_fd, 5)
        if header is None:
            return 0  # the trainer closed the pipe
        length, tag = struct.unpack("<IB", header)
        body = _read_exact(in_fd, length - 1) if length > 1 else b""
        if body is None:
            return 0
        adapter = None
        phase = {CREATE: "create", RESET: "reset", STEP: "step", CLOSE: "close", SCENE_REQUEST: "scene"}.get(tag, f"message {tag:#x}")
        try:
            if tag == CREATE:
                cfg = json.loads(body)
                adapter = HostedAdapter(cfg) if "adapter" in cfg else PettingZooAdapter(cfg)
                envs.append(adapter)
                _write_frame(out_fd, SPEC, json.dumps(adapter.spec()).encode())
            elif tag == RESET:
                slot, has_seed, seed = struct.unpack("<IBQ", body)
                adapter = envs[slot]
                _write_frame(out_fd, TRANSITION, adapter.reset(seed if has_seed else None))
            elif tag == STEP:
                if np is None:
                    import numpy as np
                (slot,) = struct.unpack_from("<I", body)
                adapter = envs[slot]
                _write_frame(out_fd, TRANSITION, adapter.step(np.frombuffer(body, dtype="<f4", offset=4)))
            elif tag == SCENE_REQUEST:
                (slot,) = struct.unpack("<I", body)
                adapter = envs[slot]
                _write_frame(out_fd, SCENE, adapter.scene())
            elif tag == CLOSE:
                for env in envs:
                    env.close()
                return 0
            else:
                raise ValueError(f"unknown message tag {tag:#x}")
        except TrainerGone:
            return 0  # the trainer was killed: nobody is left to answer
        except BaseException as exc:  # noqa: BLE001 - every failure goes back to the trainer
            try:
                _write_frame(out_fd, ERROR, _error(phase, exc, adapter))
            except TrainerGone:
                return 0
