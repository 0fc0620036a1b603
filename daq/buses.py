"""Opening the daq's CAN buses from the bench configuration."""

from __future__ import annotations

import can

from .config import BenchConfig
from .errors import BusError, ConfigError
from .replay import ReplayBus


def bus_config(cfg: BenchConfig) -> dict:
    """python-can Bus kwargs: the bench file's ``[bus]`` over python-can's own configuration."""
    try:
        return dict(can.util.load_config(config=dict(cfg.bus)))
    except (can.CanInterfaceNotImplementedError, ValueError) as err:
        raise ConfigError(f"{cfg.source} [bus]: {err}") from err


def open_input_bus(cfg: BenchConfig) -> can.BusABC:
    """The bus the daq reads: a replayed log, or the configured python-can interface."""
    if cfg.replay.file:
        return ReplayBus(cfg.replay.file, cfg.replay.speed)
    kwargs = bus_config(cfg)
    if cfg.sim.enabled and kwargs.get("interface") != "virtual":
        raise ConfigError(f"{cfg.source}: the simulated bench runs only on python-can's "
                          f"'virtual' interface, not {kwargs.get('interface')!r}; disable "
                          "[sim] (--no-sim) to use a real bus")
    try:
        return can.Bus(**kwargs)
    except can.CanInterfaceNotImplementedError as err:
        raise ConfigError(f"{cfg.source} [bus]: {err}") from err
    except (can.CanError, OSError) as err:
        raise BusError(f"cannot open CAN bus {kwargs}: {err}") from err


def open_sim_bus(cfg: BenchConfig) -> can.BusABC:
    """A second node on the same virtual channel, for the simulated bench."""
    kwargs = bus_config(cfg)
    return can.Bus(interface="virtual", channel=kwargs.get("channel", "valvebench"))
