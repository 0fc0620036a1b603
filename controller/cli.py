"""``valvebench controller`` (the zenoh service) and ``valvebench simulate`` (offline)."""

from __future__ import annotations

import argparse
import logging
import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import zenoh

from valvebench.daq.config import BenchConfig, load_bench_config
from valvebench.daq.realtime import freeze_startup_heap, tune_for_realtime
from valvebench.daq.service_cli import add_bench_arguments
from valvebench.daq.shutdown import stop_on_signals
from valvebench.daq.zconf import EMBEDDED_ENDPOINT, add_zenoh_arguments, open_session, zenoh_config

from valvebench.controller.choices import (ALL_LAWS, DEFAULT_PROFILE, DEFAULT_TUNING, FIDELITIES,
                                          PACKAGED, default_tuning)

if TYPE_CHECKING:  # annotations only: the functions import what they use (scipy, cantools)
    from valvebench.daq.service import DaqService

    from valvebench.controller.tuning import Tuning

log = logging.getLogger("controller")


class UsageError(ValueError):
    """A command-line value that cannot work; the message names the option."""


def check_duration(value: float | None, option: str = "--duration") -> float | None:
    """``value`` (s) if it is None or a finite number > 0, else :class:`UsageError`."""
    if value is not None and not (math.isfinite(value) and value > 0):
        raise UsageError(f"{option} {value}: expected a finite number of seconds > 0")
    return value


def check_count(value: int, option: str, lo: int = 1) -> int:
    """``value`` if it is an integer >= ``lo``, else :class:`UsageError`."""
    if value < lo:
        raise UsageError(f"{option} {value}: expected an integer >= {lo}")
    return value


def parse_laws(text: str, allowed: Sequence[str] = ALL_LAWS,
               option: str = "--laws") -> tuple[str, ...]:
    """The comma-separated law names of ``text``, each one of ``allowed``, at least one."""
    laws = tuple(x.strip() for x in text.split(",") if x.strip())
    unknown = [law for law in laws if law not in allowed]
    if not laws:
        raise UsageError(f"{option}: no law given; expected {', '.join(allowed)}")
    if unknown:
        raise UsageError(f"{option} {text!r}: unknown law(s) {', '.join(map(repr, unknown))}; "
                         f"expected a comma-separated list of {', '.join(allowed)}")
    return laws


def add_tuning_arguments(p: argparse.ArgumentParser) -> None:
    """--tuning, --friction and --set: what :func:`tuning_from` reads."""
    p.add_argument("--tuning", metavar="FILE.toml|NAME",
                   help="controller tuning: a file or a packaged name, "
                        f"{' or '.join(PACKAGED)} (default: {DEFAULT_TUNING}; on the two-stage "
                        f"bench {default_tuning('two_stage')})")
    p.add_argument("--friction", metavar="FILE.toml",
                   help="friction parameters (identification output) for feed-forward and as "
                        "the adaptive law's start")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override one value of the tuning file (repeatable), "
                        "e.g. --set feedforward.pid.k_p=5e5")


def add_law_arguments(p: argparse.ArgumentParser) -> None:
    add_tuning_arguments(p)
    p.add_argument("--profile", default=DEFAULT_PROFILE,
                   help="test profile: packaged name or FILE.toml")
    p.add_argument("--duration", type=float, metavar="S", help="override the profile duration")
    p.add_argument("--fidelity", choices=FIDELITIES, default="main_stage",
                   help="bench fidelity, selects the actuator map")


def tuning_from(args: argparse.Namespace) -> Tuning:
    from valvebench.controller.laws.friction import load_friction
    from valvebench.controller.tuning import load_tuning

    name = args.tuning or default_tuning(getattr(args, "fidelity", "main_stage"))
    return load_tuning(name, load_friction(args.friction) if args.friction else None, args.set)


def add_subparser(subparsers) -> None:
    p = subparsers.add_parser("controller", help="controller service (answers bench samples)",
                              description=__doc__)
    add_bench_arguments(p)
    add_zenoh_arguments(p)
    add_law_arguments(p)
    p.add_argument("--law", choices=ALL_LAWS, default="adaptive", help="control law")
    p.add_argument("--seed", type=int, default=0, help="seed of a random-phase profile")
    p.add_argument("--with-daq", action="store_true",
                   help="run the daq in this process too (co-located, same zenoh session)")
    p.add_argument("--arm", action="store_true", help="with --with-daq: arm the daq at start")
    p.set_defaults(func=run_controller)


def run_controller(args: argparse.Namespace) -> int:
    from valvebench.controller.service import ControllerService
    from valvebench.controller.setup import load_named_profile, make_loop
    from valvebench.controller.tuning import at_command_latency

    check_duration(args.duration)
    check_count(args.seed, "--seed", lo=0)
    bench = load_bench_config(args.bench_config, **({"bench_id": args.bench_id}
                                                    if args.bench_id else {}))
    tuning = at_command_latency(tuning_from(args), bench.command_latency_s)
    loop = make_loop(args.law, load_named_profile(args.profile, args.seed, args.duration),
                     tuning, args.fidelity)
    tune_for_realtime(bench.realtime)
    listen = [EMBEDDED_ENDPOINT] if args.with_daq else []
    connect = [] if args.with_daq else [EMBEDDED_ENDPOINT]
    stop = stop_on_signals()
    descriptor = run_descriptor(args, tuning, bench)
    with open_session(zenoh_config(args, listen, connect), args.config) as session, \
            ControllerService(loop, session, bench.bench_id, tuning.period_s,
                              descriptor) as ctl:
        daq = _colocated_daq(bench, session, args.arm) if args.with_daq else None
        freeze_startup_heap()
        try:
            log.info("controller running", extra={"law": args.law, "profile": args.profile,
                                                   "bench_id": bench.bench_id,
                                                   "colocated": daq is not None})
            while not stop.wait(1.0) and not ctl.done.is_set():
                log.info("controller", extra=ctl.counters())
        finally:
            if daq is not None:
                daq.close()
        counters = ctl.counters()
    if ctl.loop.failure:  # ctl.loop: a daq restart gives the service a fresh loop
        log.error(ctl.loop.failure, extra=counters)
        return 1
    log.info("controller stopped", extra=counters)
    return 0


def run_descriptor(args: argparse.Namespace, tuning: Tuning, bench: BenchConfig) -> dict:
    """What the recorder stores as the run's metadata (docs/design.md section 4, per-run summary)."""
    import datetime
    import platform

    from valvebench import daq

    law_params = getattr(tuning, args.law)
    return {"bench_id": bench.bench_id, "unit_under_test": bench.unit_under_test,
            "operator": bench.operator, "law": args.law, "profile": args.profile, "seed": args.seed,
            "duration_s": args.duration, "fidelity": args.fidelity,
            "tuning_file": tuning.source, "tuning_base_file": tuning.base_source,
            "tuning_set": list(tuning.overrides),
            "friction_file": args.friction,
            "law_params": law_params._asdict(), "estimator": tuning.estimator._asdict(),
            "period_s": tuning.period_s, "command_latency_s": bench.command_latency_s,
            "software": f"valvebench {daq.__version__}",
            "host": platform.node(),
            "started": datetime.datetime.now(datetime.timezone.utc).isoformat()}


def _colocated_daq(bench: BenchConfig, session: zenoh.Session, arm: bool) -> DaqService:
    """The daq on the controller's own session: samples reach the controller in-process."""
    import dataclasses

    from valvebench.daq.service import DaqService

    if arm:
        bench = dataclasses.replace(bench, watchdog=dataclasses.replace(bench.watchdog,
                                                                        arm_on_start=True))
    return DaqService(bench, session, inline=True).start()  # commands in the controller's thread
