"""The PyTorch reference on trained weights: scripts/torch_reference.py's navigation case,
its maths and timing unchanged, with its actor, critic and both Adams set from a checkpoint of
ours (a run of scenarios/navigation.toml: one actor group, hidden 128, observation 18, 5 actions).

    python3 scripts/torch_from_checkpoint.py RUN_OR_CHECKPOINT [--threads 1,2] [--reference PATH]

The reference script is imported, not copied: its `build` gives the case's actor, critic and their
Adam optimizers, whose weights (same PyTorch names as ours: fc, lstm.*_l0, out), Adam moments
(exp_avg, exp_avg_sq) and step counts are then loaded. The inputs stay the reference's random
ones. Each thread count is timed with subnormals
kept (torch's default) and flushed (`torch.set_flush_denormal(True)`); lines are the reference's
format, with flush_denormal=0/1 after the time (scripts/bench-vs-torch.sh takes each case's best).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import struct
import sys
from collections.abc import Callable
from types import ModuleType
from typing import Any

import torch
from torch import Tensor, nn

CASE = "navigation_1500x3_h128"


Update = Callable[[], object]
# What the timing needs of a built case: its update, the actor, the critic and their optimizers.
Built = tuple[Update, nn.Module, nn.Module, torch.optim.Optimizer, torch.optim.Optimizer]


def checkpoint_file(target: str) -> str:
    """The checkpoint file itself, or a run directory's latest `checkpoints/iter-*.safetensors`."""
    if os.path.isdir(target):
        d = os.path.join(target, "checkpoints")
        if not os.path.isdir(d):
            sys.exit(f"{target}: not a run directory (no checkpoints/)")
        names = sorted(n for n in os.listdir(d) if n.startswith("iter-") and n.endswith(".safetensors"))
        if not names:
            sys.exit(f"{target}: no checkpoints/iter-*.safetensors")
        return os.path.join(d, names[-1])
    return target


def read_safetensors(path: str) -> tuple[dict[str, Tensor], dict[str, Any]]:
    """The F32 tensors and the `macrpo` metadata of a safetensors file (the format is a
    little-endian u64 header length, a JSON header, then the raw data)."""
    with open(path, "rb") as f:
        n = struct.unpack("<Q", f.read(8))[0]
        header = json.loads(f.read(n))
        data = f.read()
    meta: dict[str, Any] = json.loads(header.pop("__metadata__")["macrpo"])
    tensors = {}
    for name, t in header.items():
        if t["dtype"] != "F32":
            sys.exit(f"{path}: tensor {name} is {t['dtype']}, not F32")
        a, b = t["data_offsets"]
        tensors[name] = torch.frombuffer(bytearray(data[a:b]), dtype=torch.float32).reshape(t["shape"])
    return tensors, meta


def load(net: nn.Module, opt: torch.optim.Optimizer, tensors: dict[str, Tensor], prefix: str, step: int) -> None:
    """Sets `net`'s weights and `opt`'s Adam state for them from the checkpoint's `prefix.*`."""
    missing = [f"{prefix}.{k}" for k, _ in net.named_parameters() if f"{prefix}.{k}" not in tensors]
    if missing:
        sys.exit(f"checkpoint lacks {', '.join(missing)}: not a navigation checkpoint of ours")
    state = {k: tensors[f"{prefix}.{k}"] for k, _ in net.named_parameters()}
    net.load_state_dict(state, strict=True)
    for k, p in net.named_parameters():
        opt.state[p] = {
            "step": torch.tensor(float(step)),
            "exp_avg": tensors[f"adam.{prefix}.{k}.m"].clone(),
            "exp_avg_sq": tensors[f"adam.{prefix}.{k}.v"].clone(),
        }


def import_reference(path: str) -> ModuleType:
    """The reference script at `path`, imported as a module (its command line does not run)."""
    spec = importlib.util.spec_from_file_location("torch_reference", path)
    if spec is None or spec.loader is None:
        sys.exit(f"{path}: cannot be imported as a Python module")
    ref = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = ref  # its dataclasses look their module up while being built
    spec.loader.exec_module(ref)
    return ref


def build_navigation(ref: Any) -> Built:
    """The reference's navigation case (of the module `ref`), freshly built from its seed."""
    case = ref.build(CASE)
    return case.update, case.actor, case.critic, case.actor_optimizer, case.critic_optimizer


def main() -> None:
    """Command line: one timing line per thread count and subnormal setting."""
    here = os.path.dirname(os.path.abspath(__file__))
    p = argparse.ArgumentParser()
    p.add_argument("checkpoint")
    p.add_argument("--threads", default="1,2")
    p.add_argument("--reference", default=os.path.join(here, "torch_reference.py"))
    args = p.parse_args()
    path = checkpoint_file(args.checkpoint)
    if not os.path.isfile(path):
        sys.exit(f"{path}: no such checkpoint file or run directory")
    tensors, meta = read_safetensors(path)
    groups = meta.get("groups") or []
    if meta.get("format", 1) < 3:
        # Formats 1 and 2 hold one actor, `actor.*`, its Adam step beside the critic's.
        actor_prefix, actor_step = "actor", meta["actor_adam_step"]
    elif len(groups) == 1:
        actor_prefix, actor_step = f"actors.{groups[0]['name']}", groups[0]["adam_step"]
    else:
        sys.exit(f"{path}: {len(groups)} actor groups; the reference's navigation case has one actor")

    ref = import_reference(args.reference)
    for th in [int(s) for s in args.threads.split(",")]:
        torch.set_num_threads(th)
        for flush in (False, True):
            torch.set_flush_denormal(flush)
            update, actor, critic, oa, oc = build_navigation(ref)
            load(actor, oa, tensors, actor_prefix, actor_step)
            load(critic, oc, tensors, "critic", meta["critic_adam_step"])
            ms = ref.median_ms(update)
            print(
                f"torch {torch.__version__} {CASE} threads={th} median_ms={ms:.2f} flush_denormal={int(flush)} "
                f"from={path} iteration={meta['iteration']}",
                flush=True,
            )


if __name__ == "__main__":
    main()
