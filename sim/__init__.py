"""The world: maps, actors, signals, kinematics, collisions, sensors and the gymnasium env."""
