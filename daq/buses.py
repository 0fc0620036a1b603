"""Opening the daq's CAN buses from the bench configuration.

With the simulated bench, both nodes (the daq's input bus and the bench's) are
:class:`SimVirtualBus`: python-can's virtual bus, on python-can's own channel registry (any
other ``virtual`` bus on the channel, a test's or a logger's, sends and receives as before),
that copies a sent frame for each receiver field by field instead of with ``copy.deepcopy``.
python-can 4.6's ``VirtualBus.send`` deep-copies every frame for every receiver, three frames
a 1 kHz cycle: ``copy.deepcopy`` was the largest self time in a profile of the daq, and the
copy by fields costs a fraction of it (``bench/cycle_cost.py``). A real interface is opened by
python-can as configured, untouched.
"""

from __future__ import annotations

import queue
import time

import can
from can.interfaces.virtual import VirtualBus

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
    if cfg.sim.enabled:
        kwargs.pop("interface")
        return SimVirtualBus(kwargs.pop("channel", "valvebench"), **kwargs)
    try:
        return can.Bus(**kwargs)
    except can.CanInterfaceNotImplementedError as err:
        raise ConfigError(f"{cfg.source} [bus]: {err}") from err
    except (can.CanError, OSError) as err:
        raise BusError(f"cannot open CAN bus {kwargs}: {err}") from err


def open_sim_bus(cfg: BenchConfig) -> can.BusABC:
    """A second node on the same virtual channel, for the simulated bench."""
    kwargs = bus_config(cfg)
    return SimVirtualBus(kwargs.get("channel", "valvebench"))


class SimVirtualBus(VirtualBus):
    """python-can's :class:`~can.interfaces.virtual.VirtualBus` whose ``send`` gives each
    receiver its own :class:`can.Message`, built field by field (the data copied) instead of
    with ``copy.deepcopy`` (see the module docstring). What a receiver gets is what
    ``VirtualBus.send`` gives it: the same fields, the channel, the sender's clock or the
    preserved timestamp, ``is_rx``; blocking and ``queue.Full`` as there."""

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._check_if_open()
        timestamp = msg.timestamp if self.preserve_timestamps else time.time()
        all_sent = True
        for bus_queue in self.channel:
            if bus_queue is self.queue and not self.receive_own_messages:
                continue
            copy = can.Message(timestamp=timestamp, arbitration_id=msg.arbitration_id,
                               is_extended_id=msg.is_extended_id,
                               is_remote_frame=msg.is_remote_frame,
                               is_error_frame=msg.is_error_frame, channel=self.channel_id,
                               dlc=msg.dlc, data=bytearray(msg.data), is_fd=msg.is_fd,
                               is_rx=bus_queue is not self.queue,
                               bitrate_switch=msg.bitrate_switch,
                               error_state_indicator=msg.error_state_indicator)
            try:
                bus_queue.put(copy, block=True, timeout=timeout)
            except queue.Full:
                all_sent = False
        if not all_sent:
            raise can.CanOperationError("Could not send message to one or more recipients")
