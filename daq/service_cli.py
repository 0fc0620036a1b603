"""``valvebench daq``: the acquisition service's command line."""

from __future__ import annotations

import argparse
import logging
import math
import time
from typing import TYPE_CHECKING

from .config import load_bench_config
from .errors import ConfigError
from .realtime import freeze_startup_heap, tune_for_realtime
from .shutdown import stop_on_signals
from .zconf import EMBEDDED_ENDPOINT, add_zenoh_arguments, open_session, zenoh_config

if TYPE_CHECKING:  # annotations only: run imports the service (cantools, python-can)
    from .service import DaqService

log = logging.getLogger("daq")


def add_bench_arguments(parser: argparse.ArgumentParser) -> None:
    """``--bench-id`` and ``--bench-config``, shared by every service."""
    parser.add_argument("--bench-id", help="bench id: keys are valvebench/<bench-id>/…")
    parser.add_argument("--bench-config", metavar="FILE.toml",
                        help="bench configuration (default: the embedded simulated bench)")


def add_subparser(subparsers) -> None:
    p = subparsers.add_parser("daq", help="CAN acquisition service (simulated bench by default)",
                              description=__doc__)
    add_bench_arguments(p)
    add_zenoh_arguments(p)
    bus = p.add_argument_group("CAN bus (override [bus] of the bench config)")
    bus.add_argument("-i", "--interface", help="python-can interface, e.g. socketcan, pcan")
    bus.add_argument("-c", "--channel", help="python-can channel, e.g. can0")
    bus.add_argument("-b", "--bitrate", type=int, help="bit rate (bit/s)")
    bus.add_argument("--can-log", metavar="FILE", help="write all frames to a python-can log "
                     "(.blf, .asc, .log …)")
    sim = p.add_argument_group("simulated bench")
    sim.add_argument("--no-sim", action="store_true", help="no simulated bench in this process")
    sim.add_argument("--sim-mode", choices=["realtime", "lockstep"],
                     help="realtime: paced by the clock; lockstep: one step per command")
    sim.add_argument("--sim-params", metavar="FILE.toml", help="plant parameter file")
    sim.add_argument("--seed", type=int, help="LVDT noise seed")
    rep = p.add_argument_group("replay")
    rep.add_argument("--replay", metavar="LOG", help="replay a CAN log as the input bus")
    rep.add_argument("--replay-speed", choices=["recorded", "fast"],
                     help="recorded: the log's timing; fast: as fast as possible")
    p.add_argument("--arm", action="store_true",
                   help="arm the command watchdog at start (otherwise an operator arms it)")
    p.add_argument("--watchdog-periods", type=int, help="trip after N periods without command")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    p.set_defaults(func=run)


def overrides(args: argparse.Namespace) -> dict:
    """Dotted bench-config overrides from the CLI options that were given."""
    pairs = {"bench_id": args.bench_id, "bus.interface": args.interface,
             "bus.channel": args.channel, "bus.bitrate": args.bitrate, "can_log": args.can_log,
             "sim.mode": args.sim_mode, "sim.params": args.sim_params, "sim.seed": args.seed,
             "replay.file": args.replay, "replay.speed": args.replay_speed,
             "watchdog.periods": args.watchdog_periods}
    out = {k: v for k, v in pairs.items() if v is not None}
    if args.no_sim or args.replay or (args.interface and args.interface != "virtual"):
        out["sim.enabled"] = False
    if args.arm:
        out["watchdog.arm_on_start"] = True
    return out


def check_duration(duration: float | None) -> float | None:
    """``--duration`` (s) if finite and > 0 (``nan`` ran forever), else :class:`ConfigError`."""
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        raise ConfigError(f"--duration must be a finite number of seconds > 0, got {duration}")
    return duration


def run(args: argparse.Namespace) -> int:
    from .service import DaqService

    check_duration(args.duration)
    cfg = load_bench_config(args.bench_config, **overrides(args))
    log.debug("bench configuration", extra={"config": cfg})
    tune_for_realtime(cfg.realtime)
    conf = zenoh_config(args, default_listen=[EMBEDDED_ENDPOINT])
    stop = stop_on_signals()
    with open_session(conf, args.config) as session, DaqService(cfg, session) as daq:
        log.info("daq running", extra={"bench_id": cfg.bench_id, "bus": daq.bus.channel_info,
                                       "sim": cfg.sim.mode if daq.sim else "off"})
        freeze_startup_heap()
        end = None if args.duration is None else time.monotonic() + args.duration
        while not stop.wait(1.0):
            if daq.wait(0) or (end is not None and time.monotonic() >= end):
                break
            _report(daq)
        status = daq.status()
    log.info("daq stopped", extra={k: status[k] for k in ("samples", "frames_received",
                                                          "bad_frames", "rejected_commands",
                                                          "watchdog_trips")})
    return 0


def _report(daq: DaqService) -> None:
    s = daq.status()
    log.info("samples flowing", extra={"samples": s["samples"], "armed": s["armed"],
                                       "bad_frames": sum(s["bad_frames"].values())})
