"""Drivers by spec, as `drivecot-eval --agent` and `drivecot-generate --driver` take them:

- a name of scenarios.runner.DRIVERS ("expert", "idm", "follower");
- "file:AGENT.py": a leaderboard-style agent file (scenarios.agent_api; the agent config path
  is passed to its setup);
- "module:Class": a Driver class or a leaderboard-style agent class (a Driver class with a
  `from_config(path)` classmethod is built by it when an agent config is given);
- "ckpt:PATH": the trained model (agent.driver:CheckpointDriver(PATH), imported by name only
  then, so this package never imports `agent`).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable

from scenarios.agent_api import Track
from scenarios.agent_driver import AgentDriver, is_agent_class
from scenarios.runner import DRIVERS, Driver, make_driver

CHECKPOINT_DRIVER = "agent.driver:CheckpointDriver"


class DriverSpecError(ValueError):
    """An --agent value that names no usable driver."""


def _file_agent(path: str, agent_config: str, track: Track) -> Driver:
    return AgentDriver.from_file(path, agent_config, track)


def _checkpoint(path: str, agent_config: str, track: Track) -> Driver:
    mod_name, cls_name = CHECKPOINT_DRIVER.split(":")
    try:
        mod = importlib.import_module(mod_name)
    except ModuleNotFoundError as e:
        if e.name not in ("agent.driver", mod_name):
            raise
        raise DriverSpecError(f"--agent ckpt:{path} needs {CHECKPOINT_DRIVER} (the trained-model "
                              "driver), which this checkout does not have yet") from None
    return getattr(mod, cls_name).from_config_file(path, agent_config)


PREFIXED: dict[str, Callable[[str, str, Track], Driver]] = {"file": _file_agent,
                                                            "ckpt": _checkpoint}
"""--agent PREFIX:VALUE -> a function of (VALUE, agent config path, track) building the
driver."""


def make_eval_driver(agent: str, agent_config: str = "", track: Track = Track.SENSORS
                     ) -> Driver:
    """The driver a spec names (module docstring); `agent_config` is the path passed to a
    leaderboard agent's setup or a checkpoint driver's DriverConfig file; `track` the
    leaderboard track a leaderboard agent is evaluated on (its sensor limits)."""
    prefix, _, value = agent.partition(":")
    if prefix in PREFIXED:
        if not value:
            raise DriverSpecError(f"--agent {agent!r}: {prefix}: needs a path")
        return PREFIXED[prefix](value, agent_config, track)
    target = DRIVERS.get(agent, agent)
    if ":" not in target:
        raise DriverSpecError(f"--agent {agent!r}: one of {sorted(DRIVERS)}, "
                              f"{', '.join(p + ':PATH' for p in PREFIXED)} or 'module:Class'")
    mod, attr = target.split(":", 1)
    try:
        cls = getattr(importlib.import_module(mod), attr)
    except (ImportError, AttributeError) as e:
        raise DriverSpecError(f"--agent {agent!r}: {e}") from None
    if is_agent_class(cls):
        return AgentDriver(cls, agent_config, agent, track)
    if agent_config and callable(getattr(cls, "from_config", None)):
        return cls.from_config(agent_config)  # a driver class that takes a config file
    return make_driver(target)


__all__ = ["CHECKPOINT_DRIVER", "PREFIXED", "DriverSpecError", "make_eval_driver"]
