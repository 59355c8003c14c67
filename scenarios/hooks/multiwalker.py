"""Episode metrics of PettingZoo's multiwalker (scenarios/multiwalker.toml).

The reward alone misleads: three walkers that stand still and let the package rest score
about +6 each, so evaluation also reports how far the package moved.
"""

import numpy as np


def episode_metrics(env):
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
