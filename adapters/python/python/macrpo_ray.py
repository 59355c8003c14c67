"""The trainer's Ray driver: env workers as Ray actors (`[run.cluster]`, docs/cluster.md).

The trainer (`macrpo`, which links no Python) starts this script with the venv's python, one
driver per worker pool. The driver joins the Ray cluster, places one `EnvWorker` actor per
simulation (Ray's scheduling, resources and runtime environment) and tells the trainer where
each actor listens. The trainer then speaks the worker protocol to each actor over its own TCP
connection, exactly as to a local worker over pipes: Ray places, starts and watches the
workers, and the decisions do not pass through Ray's task path (a round trip there costs far
more than a simulator's decision is worth).

The driver talks to the trainer in JSON lines: on stdout one line once the actors are up,
`{"workers": [ENDPOINT, ...], "nodes": N}` or `{"error": "..."}`; then, for each line
`{"replace": i}` on stdin (the trainer lost worker i), one line `{"worker": ENDPOINT}` or
`{"error": ...}`. An ENDPOINT is `{"host", "port", "secret", "pid", "node"}`: the first frame on
the connection must be the secret (the actor runs the Python source a CREATE carries, so it
talks to nobody else). The driver exits when its stdin closes (the trainer ended, even by
SIGKILL), and its actors end with it.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import secrets
import socket
import struct
import sys
import threading
import time
import types
from typing import Any

# The trainer's channel: the process's original stdout, which nothing else writes to (fd 1
# itself is moved onto stderr at the start, for whatever Ray and the simulators print).
_OUT: list[Any] = []


def _print(message: dict[str, Any]) -> None:
    _OUT[0].write(json.dumps(message) + "\n")
    _OUT[0].flush()


def _load(name: str, source: str) -> types.ModuleType:
    """The module `name` made from `source` (the worker's own Python half)."""
    module = types.ModuleType(name)
    module.__file__ = f"<{name}>"
    sys.modules[name] = module
    exec(compile(source, module.__file__, "exec"), module.__dict__)  # noqa: S102 - the project's own worker
    return module


def _recv_exact(conn: socket.socket, n: int) -> bytes | None:
    chunks, left = [], n
    while left:
        chunk = conn.recv(left)
        if not chunk:
            return None
        chunks.append(chunk)
        left -= len(chunk)
    return b"".join(chunks)


def _send_frame(conn: socket.socket, tag: int, body: bytes) -> None:
    conn.sendall(struct.pack("<IB", len(body) + 1, tag) + body)


def rewrite_paths(body: bytes, local: str, remote: str) -> bytes:
    """A CREATE body whose config's paths under the trainer's directory `local` name the same
    files under `remote` (this node's copy of it); other strings stay as they are."""
    local, remote = local.rstrip("/") + "/", remote.rstrip("/") + "/"

    def walk(value: Any) -> Any:
        if isinstance(value, str) and (value.startswith(local) or value == local[:-1]):
            return remote + value[len(local):]
        if isinstance(value, list):
            return [walk(v) for v in value]
        if isinstance(value, dict):
            return {k: walk(v) for k, v in value.items()}
        return value

    cfg = json.loads(body)
    cfg["config"] = walk(cfg["config"])
    return json.dumps(cfg).encode()


# What `upload` leaves out of the run directory: only the scenario's files go with the job.
UPLOAD_EXCLUDES = ("checkpoints", "logs", "*.csv", "*.mcap", "*.tmp", "*.damaged", "run.lock")


def snapshot(run_dir: str) -> str:
    """A private copy of the run directory's scenario files (without UPLOAD_EXCLUDES) for Ray
    to upload, removed when the driver exits: the trainer goes on writing the run directory
    meanwhile, and a file that vanishes while Ray packs it would fail the upload. Tried three
    times for the same reason."""
    import atexit
    import shutil
    import tempfile

    failure: BaseException | None = None
    for _ in range(3):
        parent = tempfile.mkdtemp(prefix="macrpo-upload-")
        target = os.path.join(parent, "run")
        try:
            shutil.copytree(run_dir, target, ignore=shutil.ignore_patterns(*UPLOAD_EXCLUDES))
        except (OSError, shutil.Error) as exc:
            shutil.rmtree(parent, ignore_errors=True)
            failure = exc
            continue
        atexit.register(shutil.rmtree, parent, True)
        return target
    raise RuntimeError(f"run.cluster.upload: could not copy {run_dir} for the upload: {failure}")


class EnvWorker:
    """One env worker: the protocol's `Host` of `worker.py` served on a TCP port of its node,
    to the one client that presents the secret."""

    def __init__(self, worker_source: str, contract_source: str, path_map: list[str] | None) -> None:
        os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
        os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
        self.worker = _load("macrpo_env_worker", worker_source)
        self.contract = contract_source
        self.path_map = path_map
        self.secret = secrets.token_hex(16)
        ray: Any = importlib.import_module("ray")
        self.host = ray.util.get_node_ip_address()
        family = socket.AF_INET6 if ":" in self.host else socket.AF_INET
        self.listener = socket.create_server((self.host, 0), family=family)
        self.node = ray.get_runtime_context().get_node_id()
        threading.Thread(target=self._serve, daemon=True).start()

    def endpoint(self) -> dict[str, Any]:
        """Where the trainer connects, and the secret it presents first."""
        return {"host": self.host, "port": self.listener.getsockname()[1], "secret": self.secret,
                "pid": os.getpid(), "node": self.node}

    def _accept(self) -> socket.socket:
        """The connection that presents the secret (any other is closed)."""
        while True:
            conn, _ = self.listener.accept()
            conn.settimeout(30.0)
            try:
                secret = _recv_exact(conn, len(self.secret))
            except OSError:
                secret = None
            if secret is not None and secrets.compare_digest(secret, self.secret.encode()):
                self.listener.close()
                conn.settimeout(None)
                return conn
            conn.close()

    def _serve(self) -> None:
        conn = self._accept()
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        conn.setsockopt(socket.SOL_SOCKET, socket.SO_KEEPALIVE, 1)
        worker = self.worker
        with conn:
            info = {"python": sys.version.split()[0], "prefix": sys.prefix, "pid": os.getpid(), "node": self.node}
            _send_frame(conn, worker.HELLO, worker.hello(info))
            host = worker.Host(self.contract)
            while True:
                header = _recv_exact(conn, 5)
                if header is None:
                    break
                length, tag = struct.unpack("<IB", header)
                body = _recv_exact(conn, length - 1) if length > 1 else b""
                if body is None:
                    break
                if tag == worker.CREATE and self.path_map:
                    try:
                        body = rewrite_paths(body, self.path_map[0], os.getcwd())
                    except (ValueError, KeyError):
                        pass  # a body that does not decode: the Host reports it
                reply = host.handle(tag, body)
                if reply is None:
                    break
                try:
                    _send_frame(conn, *reply)
                except OSError:
                    break
            # The trainer is done with this worker (CLOSE, or the connection ended): its
            # simulators close; the actor itself ends with the driver, or when the driver
            # replaces it.
            host.close()


def _need(args: argparse.Namespace) -> dict[str, float]:
    need = {"CPU": args.cpus * args.simulations}
    for name, amount in json.loads(args.resources).items():
        need[name] = amount * args.simulations
    return need


def _check_resources(ray: Any, args: argparse.Namespace) -> str | None:
    """Why the cluster cannot hold the simulations (None: it can), before any is placed."""
    total = ray.cluster_resources()
    for name, amount in _need(args).items():
        if amount > total.get(name, 0.0) + 1e-9:
            per = args.cpus if name == "CPU" else json.loads(args.resources)[name]
            field = "cpus_per_simulation" if name == "CPU" else f"resources.{name}"
            return (f"run.cluster.{field}: {args.simulations} simulations x {per:g} {name} need {amount:g} {name}, "
                    f"the cluster at {args.address} has {total.get(name, 0.0):g} in all "
                    f"({len(ray.nodes())} nodes); lower run.envs or run.eval_episodes, or add nodes")
    return None


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description="macrpo's Ray driver (started by the trainer)")
    p.add_argument("--address", required=True)
    p.add_argument("--simulations", type=int, required=True)
    p.add_argument("--cpus", type=float, default=1.0)
    p.add_argument("--resources", default="{}")
    p.add_argument("--worker", required=True, help="worker.py")
    p.add_argument("--contract", required=True, help="macrpo_adapter.py")
    p.add_argument("--upload", default="", help="the run directory to upload ('' = none)")
    p.add_argument("--start-timeout", type=float, default=120.0)
    args = p.parse_args(argv)
    # Whatever Ray prints goes to stderr: stdout is the trainer's.
    sys.stdout.flush()
    _OUT.append(os.fdopen(os.dup(1), "w"))
    os.dup2(2, 1)

    # Ray is typed loosely here: an optional extra, and its stubs do not cover these calls.
    ray: Any = importlib.import_module("ray")
    runtime_env: dict[str, Any] = {}
    if args.upload:
        try:
            runtime_env["working_dir"] = snapshot(args.upload)
        except RuntimeError as exc:
            _print({"error": str(exc)})
            return 1
    if os.environ.get("MACRPO_LOG_DIR"):
        runtime_env["env_vars"] = {"MACRPO_LOG_DIR": os.environ["MACRPO_LOG_DIR"]}
    joined: list[BaseException | None] = []

    def join() -> None:
        try:
            ray.init(address=args.address, runtime_env=runtime_env or None, logging_level="ERROR",
                     log_to_driver=True)
            joined.append(None)
        except BaseException as exc:  # noqa: BLE001 - reported to the trainer
            joined.append(exc)

    # ray.init retries an address that does not answer for a long time: give it the start's time.
    threading.Thread(target=join, daemon=True).start()
    deadline = time.monotonic() + args.start_timeout
    while not joined and time.monotonic() < deadline:
        time.sleep(0.05)
    if not joined or joined[0] is not None:
        why = f"{type(joined[0]).__name__}: {joined[0]}" if joined else \
            f"no answer within {args.start_timeout:g} s (run.cluster.start_timeout_s)"
        _print({"error": f"run.cluster.address: cannot join the Ray cluster at {args.address}: {why}"})
        os._exit(1)
    problem = _check_resources(ray, args)
    if problem:
        _print({"error": problem})
        return 1
    worker_source = open(args.worker).read()
    contract_source = open(args.contract).read()
    path_map = [args.upload] if args.upload else None
    actor_class = ray.remote(EnvWorker).options(
        num_cpus=args.cpus, resources=json.loads(args.resources) or None, max_restarts=0,
        scheduling_strategy="SPREAD")

    def start(count: int) -> tuple[list[Any], list[dict[str, Any]]] | str:
        actors = [actor_class.remote(worker_source, contract_source, path_map) for _ in range(count)]
        refs = [a.endpoint.remote() for a in actors]
        _, pending = ray.wait(refs, num_returns=len(refs), timeout=args.start_timeout)
        if pending:
            for a in actors:
                ray.kill(a)
            free = ray.available_resources().get("CPU", 0.0)
            return (f"run.cluster.start_timeout_s: {len(pending)} of {count} simulations were not placed within "
                    f"{args.start_timeout:g} s ({free:g} CPUs free on the cluster at {args.address}; another job "
                    "may hold them)")
        try:
            return actors, ray.get(refs)
        except Exception as exc:  # noqa: BLE001 - reported to the trainer
            for a in actors:
                ray.kill(a)
            return f"a simulation's actor could not start: {type(exc).__name__}: {exc}"

    started = start(args.simulations)
    if isinstance(started, str):
        _print({"error": started})
        return 1
    actors, endpoints = started
    _print({"workers": endpoints, "nodes": len({e["node"] for e in endpoints})})
    for line in sys.stdin:
        request = json.loads(line)
        i = int(request["replace"])
        try:
            ray.kill(actors[i], no_restart=True)
        except Exception:  # noqa: BLE001 - already gone
            pass
        again = start(1)
        if isinstance(again, str):
            _print({"error": again})
            continue
        actors[i] = again[0][0]
        _print({"worker": again[1][0]})
    ray.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
