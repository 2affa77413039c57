"""The world: maps, actors, signals, kinematics, collisions, sensors and the gymnasium env.

Importing `sim` registers the gymnasium environment `drivecot/Town-v0`.
"""

import gymnasium as gym

ENV_ID = "drivecot/Town-v0"

if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point="sim.env:TownEnv")
