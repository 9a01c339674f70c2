"""tiltswarm environments: ``formation_v0`` (PettingZoo ParallelEnv, N agents flying a scenario's
formation with the law (19) as baseline) and ``hover_v0`` (gymnasium, one vehicle), both on the
pure vehicle core. ``gymnasium.make("tiltswarm/Hover-v0")`` works once this module is imported.
"""

import gymnasium

from . import formation_v0, hover_v0

if "tiltswarm/Hover-v0" not in gymnasium.registry:
    gymnasium.register(id="tiltswarm/Hover-v0", entry_point="tiltswarm.envs.hover_v0:HoverEnv", max_episode_steps=500)

__all__ = ["formation_v0", "hover_v0"]
