"""The Ray driver's path rewriting (`[run.cluster] upload`): the config's paths under the
trainer's run directory name the node's copy; nothing else changes."""

from __future__ import annotations

import json

import macrpo_ray


def test_paths_under_the_run_directory_move_to_the_copy() -> None:
    body = json.dumps({
        "adapter": {"module": "m", "class": "C", "source": "/runs/r/not-config.py", "modules": []},
        "config": {
            "network": {"net_file": "/runs/r/sumo/a.net.xml", "sumocfg": "/data/city.sumocfg"},
            "route_files": ["/runs/r/files/b.rou.xml", "/runs/rx/c.rou.xml"],
            "hooks": {"reward": "/runs/r/hooks/h.py:f"},
            "dir": "/runs/r",
            "count": 3,
        },
    }).encode()
    out = json.loads(macrpo_ray.rewrite_paths(body, "/runs/r/", "/tmp/ray/wd"))
    cfg = out["config"]
    assert cfg["network"] == {"net_file": "/tmp/ray/wd/sumo/a.net.xml", "sumocfg": "/data/city.sumocfg"}
    assert cfg["route_files"] == ["/tmp/ray/wd/files/b.rou.xml", "/runs/rx/c.rou.xml"]
    assert cfg["hooks"] == {"reward": "/tmp/ray/wd/hooks/h.py:f"}
    assert cfg["dir"] == "/tmp/ray/wd/" and cfg["count"] == 3
    assert out["adapter"]["source"] == "/runs/r/not-config.py"
