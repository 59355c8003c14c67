"""Episode metrics of PettingZoo's multiwalker (scenarios/multiwalker.toml).

The reward alone misleads: three walkers that stand still and let the package rest score
about +6 each, so evaluation also reports how far the package moved.
"""

from typing import Any

import numpy as np


def episode_metrics(env: Any) -> dict[str, float]:
    """Called by the env worker when an episode ends, with the PettingZoo env."""
    base = env.unwrapped.env  # pettingzoo.sisl.multiwalker.multiwalker_base.MultiWalkerEnv
    start = float(np.mean(base.start_x))  # the package starts centred over the walkers
    terrain = base.terrain_length * 14 / 30  # TERRAIN_STEP = 14 / SCALE per terrain step
    distance = float(base.package.position.x) - start
    return {
        # Box2D world units (the terrain is terrain_length * 14/30 units long, 93.3 by default).
        "package_distance": distance,
        "package_progress": distance / (terrain - start),  # fraction of the way to the end
        "walker_fell": float(np.any(base.fallen_walkers)),
        "package_fell": float(base.game_over),
    }


FPS = 50  # multiwalker_base.FPS: one step is 1/50 s
SCALE = 30.0  # multiwalker_base.SCALE


def _box(id_: str, body: Any, length: float, width: float, color: list[float],
         label: str | None = None) -> dict[str, Any]:
    return {
        "id": id_,
        "shape": {"Box": {"length": length, "width": width, "height": 0.05}},
        "position": [float(body.position.x), float(body.position.y), 0.0],
        "yaw": float(body.angle),
        "color": color,
        "label": label,
    }


def scene(env: Any) -> dict[str, Any]:
    """The side view as a scene for `macrpo record`: x along the terrain, y up."""
    base = env.unwrapped.env
    objects = [{
        "id": "terrain",
        "shape": {"Line": {"points": [[float(x), float(y), 0.0]
                                      for x, y in zip(base.terrain_x, base.terrain_y, strict=True)],
                           "thickness": 0.05, "closed": False}},
        "position": [0.0, 0.0, 0.0],
        "yaw": 0.0,
        "color": [0.35, 0.55, 0.3, 1.0],
        "label": None,
    }]
    for i, walker in enumerate(base.walkers):
        if walker.hull is None:  # removed after a fall
            continue
        color = [0.9, 0.3, 0.2, 1.0] if base.fallen_walkers[i] else [0.55, 0.4, 0.85, 1.0]
        objects.append(_box(f"walker_{i}/hull", walker.hull, 64 / SCALE, 17 / SCALE, color, f"walker_{i}"))
        for j, leg in enumerate(walker.legs):
            objects.append(_box(f"walker_{i}/leg_{j}", leg, 8 / SCALE, 34 / SCALE, [0.3, 0.3, 0.5, 1.0]))
    objects.append(_box("package", base.package, 240 / SCALE * base.package_scale, 10 / SCALE, [0.5, 0.4, 0.9, 1.0],
                        "package"))
    return {"time_s": base.frames / FPS, "objects": objects}
