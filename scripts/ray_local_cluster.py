"""A two-node Ray cluster on this machine, on 127.0.0.1 only, for the tests (`tests/cluster.rs`)
and the benchmark (`scripts/bench_cluster.py`).

Run as `python ray_local_cluster.py [--cpus-per-node N]`: it starts a head node and a second
node (Ray's own `ray.cluster_utils.Cluster`, each node its own raylet with its own resources,
`node_a` and `node_b`), prints `{"address": ...}` as one JSON line and keeps them up until its
stdin closes; then it stops both. Ray's token authentication stays on (with a token of this
run, in RAY_AUTH_TOKEN, which the caller passes on to the trainer) and
RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0 makes every Ray server bind to the loopback address.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import sys
from typing import Any


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--cpus-per-node", type=int, default=2)
    args = p.parse_args()
    if not os.environ.get("RAY_AUTH_TOKEN"):
        print("ray_local_cluster.py: set RAY_AUTH_TOKEN (the caller shares it with the trainer)", file=sys.stderr)
        return 2
    os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"
    out = os.fdopen(os.dup(1), "w")
    os.dup2(2, 1)
    cluster: Any = importlib.import_module("ray.cluster_utils").Cluster(initialize_head=True, head_node_args={
        "num_cpus": args.cpus_per_node, "resources": {"node_a": args.cpus_per_node}, "include_dashboard": False})
    cluster.add_node(num_cpus=args.cpus_per_node, resources={"node_b": args.cpus_per_node})
    cluster.wait_for_nodes()
    out.write(json.dumps({"address": cluster.address}) + "\n")
    out.flush()
    try:
        sys.stdin.read()
    finally:
        cluster.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
