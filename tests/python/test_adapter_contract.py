"""The adapter contract (adapters/python-worker/src/macrpo_adapter.py) and the worker's use of it.

The TRANSITION bytes are checked against the format of adapters/python/src/protocol.rs, written
out here field by field rather than through the encoder under test.
"""

from __future__ import annotations

import json
import math
import os
import struct
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import macrpo_config
import worker
from macrpo_adapter import (
    ACTIVE,
    EMPTY,
    JOINED,
    TERMINATED,
    TRUNCATED,
    Agent,
    AgentError,
    ConfigError,
    ConfigFileError,
    HookError,
    Step,
    box,
    discrete,
    encode_step,
    load_hook,
)
from macrpo_test_envs import InfoMasks

# -- TRANSITION bodies --------------------------------------------------------------------------


def u32(n: int) -> bytes:
    return struct.pack("<I", n)


def decode(body: bytes) -> tuple[list[tuple[int, float, list[float], list[int] | None, str | None]],
                                 dict[str, float], bool]:
    """A TRANSITION body read as protocol.rs specifies: (agents, metrics, ended)."""
    at = 0

    def take(fmt: str) -> tuple[Any, ...]:
        nonlocal at
        values = struct.unpack_from(fmt, body, at)
        at += struct.calcsize(fmt)
        return values

    def text() -> str:
        nonlocal at
        (n,) = take("<I")
        at += n
        return body[at - n:at].decode()

    agents = []
    for _ in range(take("<I")[0]):
        flags, reward, width = take("<BfI")
        obs = list(take(f"<{width}f"))
        mask = list(take(f"<{take('<I')[0]}B")) if flags & 16 else None
        life = text() if flags & 32 else None
        agents.append((flags & ~(16 | 32), reward, obs, mask, life))
    metrics = {}
    for _ in range(take("<I")[0]):
        name = text()
        metrics[name] = take("<d")[0]
    (ended,) = take("<B")
    assert at == len(body), "bytes after the ended flag"
    return agents, metrics, bool(ended)


def test_a_step_is_encoded_as_protocol_rs_specifies() -> None:
    """agents:u32, then per agent `flags:u8 reward:f32 width:u32 obs:f32*width [n:u32 mask:u8*n]
    [len:u32 life:utf8]` (16: a mask follows, 32: a life name follows), then metrics:u32 and per
    metric `len:u32 name:utf8 value:f64`, then ended:u8."""
    step = Step(
        [
            Agent(ACTIVE, 1.5, np.array([1.0, -2.0], dtype=np.float32), np.array([True, False, True])),
            EMPTY,
            Agent(ACTIVE | JOINED, 0.0, np.array([[0.25], [4.0]], dtype=np.float64), life="veh.7"),
            Agent(ACTIVE | TERMINATED, -3.0, np.zeros(0, dtype=np.float32), np.array([0, 1], dtype=np.int8), "é"),
        ],
        {"arrival_rate": 0.5, "time_s": math.inf},
        True,
    )
    want = b"".join([
        u32(4),
        bytes([ACTIVE | 16]), struct.pack("<f", 1.5), u32(2), struct.pack("<2f", 1.0, -2.0), u32(3), bytes([1, 0, 1]),
        bytes([0]), struct.pack("<f", 0.0), u32(0),
        bytes([ACTIVE | JOINED | 32]), struct.pack("<f", 0.0), u32(2), struct.pack("<2f", 0.25, 4.0),
        u32(5), b"veh.7",
        bytes([ACTIVE | TERMINATED | 16 | 32]), struct.pack("<f", -3.0), u32(0), u32(2), bytes([0, 1]),
        u32(2), "é".encode(),
        u32(2), u32(12), b"arrival_rate", struct.pack("<d", 0.5), u32(6), b"time_s", struct.pack("<d", math.inf),
        bytes([1]),
    ])
    assert encode_step(step) == want
    assert decode(want) == ([(ACTIVE, 1.5, [1.0, -2.0], [1, 0, 1], None), (0, 0.0, [], None, None),
                             (ACTIVE | JOINED, 0.0, [0.25, 4.0], None, "veh.7"),
                             (ACTIVE | TERMINATED, -3.0, [], [0, 1], "é")],
                            {"arrival_rate": 0.5, "time_s": math.inf}, True)


def test_a_step_without_metrics_ends_with_no_metrics_and_not_ended() -> None:
    body = encode_step(Step([Agent(TRUNCATED | ACTIVE, 2.0, np.array([7.0], dtype=np.float32))], {}))
    assert body == u32(1) + bytes([ACTIVE | TRUNCATED]) + struct.pack("<fIf", 2.0, 1, 7.0) + u32(0) + bytes([0])


@pytest.mark.parametrize("flags", [16, 32, 64, 128, ACTIVE | 16])
def test_flags_outside_the_agent_flags_are_refused(flags: int) -> None:
    """MASK and LIFE are the encoder's, from `mask` and `life`; other bits mean nothing."""
    with pytest.raises(ValueError, match=f"bad agent flags {flags:#x}"):
        encode_step(Step([Agent(flags, 0.0, np.zeros(1, dtype=np.float32))], {}))


def test_spaces_are_written_as_the_trainer_reads_them() -> None:
    assert box([-math.inf, 0.0], np.array([1.0, math.inf])) == {
        "kind": "box", "shape": [2], "low": ["-inf", 0.0], "high": [1.0, "inf"]}
    assert box(np.zeros((2, 3)), np.ones((2, 3)), [2, 3])["shape"] == [2, 3]
    assert len(box(np.zeros((2, 3)), np.ones((2, 3)))["low"]) == 6
    assert discrete(5) == {"kind": "discrete", "n": 5}
    assert json.dumps(box([-math.inf], [math.inf])) == '{"kind": "box", "shape": [1], "low": ["-inf"], "high": ["inf"]}'


# -- hooks ----------------------------------------------------------------------------------------


@pytest.fixture
def hooks(tmp_path: Path) -> Path:
    (tmp_path / "good.py").write_text("calls = []\n\ndef count(env):\n    calls.append(env)\n    return len(calls)\n\n"
                                      "def again(env):\n    return len(calls)\n\n"
                                      "def broken(env):\n    raise KeyError('speed')\n\nnot_a_function = 3\n")
    (tmp_path / "raises.py").write_text("import math\nraise RuntimeError('no network ' + str(math.pi)[:4])\n")
    return tmp_path


def test_a_hook_is_called_and_the_hooks_of_one_file_share_it(hooks: Path) -> None:
    count = load_hook(f"{hooks}/good.py:count", "episode_metrics")
    again = load_hook(f"{hooks}/good.py:again", "scene")
    assert (count("env"), count("env"), again(None)) == (1, 2, 2)


@pytest.mark.parametrize(("spec", "error", "words"), [
    ("good.py", ConfigError, "is not FILE.py:FUNCTION"),
    (":count", ConfigError, "is not FILE.py:FUNCTION"),
    ("{dir}/good.py:", ConfigError, "is not FILE.py:FUNCTION"),
    ("{dir}/missing.py:count", ConfigFileError, "no file {dir}/missing.py"),
    ("{dir}/raises.py:f", ConfigError, "{dir}/raises.py failed to load: RuntimeError: no network 3.14"),
    ("{dir}/good.py:nope", ConfigError, "{dir}/good.py has no function `nope`"),
    ("{dir}/good.py:not_a_function", ConfigError, "{dir}/good.py has no function `not_a_function`"),
], ids=["no-colon", "no-file", "no-function", "missing-file", "raises-on-import", "missing-function", "not-callable"])
def test_a_bad_hook_is_an_error_of_its_field(spec: str, error: type[Exception], words: str, hooks: Path) -> None:
    with pytest.raises(error) as caught:
        load_hook(spec.format(dir=hooks), "env.scene_hook")
    assert type(caught.value) is error
    assert getattr(caught.value, "field", None) == "env.scene_hook"
    assert getattr(caught.value, "agent", "unset") is None
    assert words.format(dir=hooks) in str(caught.value)


def test_a_hook_that_raises_is_a_hook_error_naming_its_field_and_function(hooks: Path) -> None:
    broken = load_hook(f"{hooks}/good.py:broken", "episode_metrics")
    with pytest.raises(HookError) as caught:
        broken(None)
    assert str(caught.value) == f"episode_metrics ({hooks}/good.py:broken) raised KeyError: 'speed'"
    assert isinstance(caught.value.__cause__, KeyError)


# -- what the worker sends ------------------------------------------------------------------------


def test_an_error_sends_its_field_and_agent_as_data() -> None:
    config = json.loads(worker._error("create", ConfigError("signals.ids", "no signal `J9`", agent="J9")))
    assert (config["phase"], config["exception"], config["message"]) == ("create", "ConfigError", "no signal `J9`")
    assert (config["field"], config["agent"], config["missing_module"]) == ("signals.ids", "J9", None)
    agent = json.loads(worker._error("step", AgentError("car_1", "action 3 is masked out")))
    assert (agent["field"], agent["agent"], agent["exception"]) == (None, "car_1", "AgentError")
    other = json.loads(worker._error("step", ValueError("agent_1 lost its vehicle")))
    assert (other["field"], other["agent"]) == (None, None), "an agent is never guessed from a message"
    missing = json.loads(worker._error("create", ModuleNotFoundError("No module named 'mpe3'", name="mpe3")))
    assert missing["missing_module"] == "mpe3"
    assert "ModuleNotFoundError" in missing["traceback"]


def test_a_hook_error_sends_the_hooks_own_traceback_or_none(hooks: Path) -> None:
    """What a user's hook raised shows its own lines, not the adapter's around it; a hook error
    raised for what the hook returned has no traceback at all (its message says it)."""
    broken = load_hook(f"{hooks}/good.py:broken", "episode_metrics")
    try:
        broken(None)
    except HookError as e:
        sent = json.loads(worker._error("step", e))
    assert sent["exception"] == "HookError" and "raised KeyError: 'speed'" in sent["message"]
    assert sent["traceback"].startswith("Traceback") and "good.py" in sent["traceback"]
    assert "macrpo_adapter" not in sent["traceback"].split("good.py")[-1]
    bare = json.loads(worker._error("step", HookError("hooks.reward: returned a list ([1.0]), not a dict")))
    assert bare["traceback"] == ""


def test_the_worker_speaks_the_protocol_with_a_shipped_adapter() -> None:
    """worker.py run as the env worker runs it: HELLO, then CREATE of the PettingZoo adapter
    (its source shipped in the message), RESET, a STEP, a refused STEP and CLOSE."""
    root = Path(macrpo_config.ROOT)
    seed = 2**40 + 5
    # The pilots' masks at the reset, from the env itself: the STEP takes an allowed action.
    reference = InfoMasks()
    _, infos = reference.reset(seed=seed & 0xFFFFFFFF)
    allowed = [int(np.flatnonzero(infos[p]["action_mask"])[0]) for p in ("pilot_0", "pilot_1")]
    source = (root / "adapters/python/python/macrpo_pettingzoo.py").read_text()
    config = macrpo_config.resolved("pettingzoo", {"module": "macrpo_test_envs", "constructor": "info_masks_env",
                                                   "python_path": [str(root / "tests/python")]})
    create = json.dumps({"adapter": {"module": "macrpo_pettingzoo", "class": "PettingZooAdapter", "source": source,
                                     "modules": []}, "config": config}).encode()

    def frame(tag: int, body: bytes) -> bytes:
        return struct.pack("<IB", len(body) + 1, tag) + body

    requests = b"".join([
        frame(worker.CREATE, create),
        frame(worker.RESET, struct.pack("<IBQ", 0, 1, seed)),
        frame(worker.STEP, struct.pack("<I6f", 0, allowed[0], 0, allowed[1], 0, 0.5, -0.5)),
        frame(worker.STEP, struct.pack("<I6f", 0, 7, 0, 0, 0, 0.0, 0.0)),
        frame(worker.CLOSE, b""),
    ])
    env = dict(os.environ, PYTHONPATH=str(root / "adapters/python-worker/src"))
    done = subprocess.run([sys.executable, "-c", "import pathlib, sys, worker; "
                           "sys.exit(worker.main(None, pathlib.Path(sys.argv[1]).read_text()))",
                           str(root / "adapters/python-worker/src/macrpo_adapter.py")], input=requests,
                          capture_output=True, env=env, timeout=120, check=True)
    out, replies = done.stdout, []
    while out:
        length, tag = struct.unpack_from("<IB", out)
        replies.append((tag, out[5:4 + length]))
        out = out[4 + length:]
    assert [tag for tag, _ in replies] == [worker.HELLO, worker.SPEC, worker.TRANSITION, worker.TRANSITION,
                                           worker.ERROR], done.stderr.decode()
    hello = replies[0][1]
    version = struct.unpack_from("<I", hello, len(worker.MAGIC))
    assert hello.startswith(worker.MAGIC) and version == (worker.PROTOCOL_VERSION,)
    spec = json.loads(replies[1][1])
    assert spec["agents"] == ["pilot_0", "pilot_1", "drone_0"] and spec["name"] == "macrpo_test_envs"
    reset_obs, _ = reference.reset(seed=seed & 0xFFFFFFFF)
    agents, metrics, ended = decode(replies[2][1])
    assert [a[0] for a in agents] == [ACTIVE] * 3 and (metrics, ended) == ({}, False)
    assert [a[2] for a in agents] == [reset_obs[p].tolist() for p in spec["agents"]]
    assert [a[3] for a in agents] == [infos["pilot_0"]["action_mask"].tolist(),
                                      infos["pilot_1"]["action_mask"].tolist(), None]
    agents, _, _ = decode(replies[3][1])
    # The env's rewards for the actions as sent: 0.5 * action, the drone -(a0 - 0.5)^2 - (a1 + 0.5)^2.
    assert [a[1] for a in agents] == [0.5 * allowed[0], 0.5 * allowed[1], 0.0]
    error = json.loads(replies[4][1])
    assert (error["phase"], error["exception"], error["agent"]) == ("step", "AgentError", "pilot_0")
    assert error["message"] == "action 7.0 is not in Discrete(3)"
