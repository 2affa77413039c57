"""Sensors: pure functions of a world snapshot (`Scene`) and a sensor spec."""
