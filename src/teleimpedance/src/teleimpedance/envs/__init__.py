"""Gymnasium environments over the simulated robot (ROS-free).

Importing this package registers ``teleimpedance/PegInHole-v0``::

    import gymnasium as gym
    import teleimpedance.envs  # noqa: F401  (registers the environment)

    env = gym.make("teleimpedance/PegInHole-v0", images=False)
"""

from __future__ import annotations

import gymnasium

ENV_ID = "teleimpedance/PegInHole-v0"


def register() -> None:
    """Register :data:`ENV_ID` with Gymnasium (once)."""
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point="teleimpedance.envs.peg_in_hole:PegInHoleEnv")


register()
