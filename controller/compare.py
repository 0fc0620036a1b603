"""``valvebench simulate``: the controller comparison, offline (laws × seeds, same bench).

Every run steps the simulated bench through the daq's own frame and command path
(:mod:`valvebench.daq.sim.offline`) and is judged by :func:`valvebench.analysis.run.run_metrics`, on the true
position from the bench's ground truth and on the measured one.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from valvebench.analysis.comparison import aggregate, format_table
from valvebench.analysis.spec import MetricOptions
from valvebench.daq.config import BenchConfig, load_bench_config
from valvebench.daq.sim.params import (at_rate, load_params, random_friction, scaled_friction,
                                       with_drift)

from valvebench.controller.choices import DEFAULT_PROFILE, LAWS
from valvebench.controller.cli import (add_law_arguments, check_count, check_duration, parse_laws,
                                       run_descriptor, tuning_from)
from valvebench.controller.laws.adaptive import scaled_start
from valvebench.controller.errors import BenchTrip, RunFailure

if TYPE_CHECKING:  # annotations only: the runs import the plant, loop and metrics (numba, scipy)
    from valvebench.controller.simulate import RunTables
    from valvebench.controller.tuning import Tuning


@dataclass(frozen=True)
class Scenario:
    """What the comparison runs: laws × seeds on one bench configuration."""

    laws: tuple[str, ...] = LAWS
    seeds: tuple[int, ...] = (0,)
    profile: str = DEFAULT_PROFILE
    duration_s: float | None = None
    bench_params: str | None = None  # plant parameter file (None = packaged)
    bench_config: str | None = None
    fidelity: str = "main_stage"
    friction_scale: float = 1.0  # bench friction F_s, F_c, σ0, σ1, σ2 × this (v_s kept)
    drift: tuple[float, float, float] | None = None  # (scale, t_start_s, t_end_s)
    start_scale: float = 1.0  # adaptive estimates start at × this
    tuning: str | None = None
    tuning_set: tuple[str, ...] = ()  # section.key=value overrides of the tuning file
    friction: str | None = None
    options: MetricOptions = field(default_factory=MetricOptions)
    out: str | None = None  # folder for one MCAP archive per run
    run_name: str | None = None  # archive name stem (default: the law)
    random_friction: int | None = None  # seed: bench friction drawn within ±40 % of the file's
    rate_hz: float | None = None  # bench integration rate (None: the file's)
    loop_rate_hz: float | None = None  # sample and control rate (None: the bench config's);
    # the bench then integrates at 10x it unless rate_hz is given
    command_latency_s: float | None = None  # sample → amplifier applying its answer (s; None:
    # the bench config's; 0: one period)


def run_tables(sc: Scenario, law: str, seed: int) -> RunTables:
    """One offline run of the scenario: its tables (and its archive when ``sc.out``)."""
    from valvebench.daq.recorder.writer import ArchiveWriter
    from valvebench.daq.sim.plant import make_plant

    from valvebench.controller.setup import load_named_profile, make_loop
    from valvebench.controller.simulate import run_offline
    from valvebench.controller.tuning import at_command_latency, at_loop_rate

    params = load_params(sc.bench_params)
    if sc.friction_scale != 1.0:
        f = sc.friction_scale
        params = scaled_friction(params, fs=f, fc=f, sigma0=f, sigma1=f, sigma2=f)
    if sc.random_friction is not None:
        params = random_friction(params, sc.random_friction)
    rate_hz = sc.rate_hz or (10.0 * sc.loop_rate_hz if sc.loop_rate_hz else None)
    if rate_hz is not None:
        params = at_rate(params, rate_hz)
    if sc.drift is not None:
        scale, t0, t1 = sc.drift
        params = with_drift(params, fs_scale=scale, fc_scale=scale, t_start_s=t0, t_end_s=t1)
    tuning = tuning_from(argparse.Namespace(tuning=sc.tuning, friction=sc.friction,
                                            set=sc.tuning_set, fidelity=sc.fidelity))
    if sc.start_scale != 1.0:
        tuning = tuning._replace(adaptive=scaled_start(tuning.adaptive, sc.start_scale))
    bench_cfg = load_bench_config(sc.bench_config)
    if sc.loop_rate_hz is not None:
        tuning = at_loop_rate(tuning, sc.loop_rate_hz)
        bench_cfg = replace(bench_cfg, rate_hz=sc.loop_rate_hz)
    if sc.command_latency_s is not None:
        bench_cfg = replace(bench_cfg, command_latency_s=sc.command_latency_s)
    tuning = at_command_latency(tuning, bench_cfg.command_latency_s)
    loop = make_loop(law, load_named_profile(sc.profile, seed, sc.duration_s), tuning,
                     sc.fidelity)
    plant = make_plant(params, seed=seed, fidelity=sc.fidelity)
    if sc.out is None:
        return run_offline(loop, plant, bench_cfg)
    target = Path(sc.out) / f"{sc.run_name or law}_seed{seed}.mcap"
    started_ns = time.time_ns()  # bench time 0 of the run, on the wall clock
    with ArchiveWriter(target, bench_cfg.bench_id, origin_ns=started_ns) as writer:
        descriptor = offline_descriptor(sc, law, seed, tuning, bench_cfg, started_ns)
        writer.set_run(descriptor)
        writer.attach_files(descriptor)
        return run_offline(loop, plant, bench_cfg, writer)


def offline_descriptor(sc: Scenario, law: str, seed: int, tuning: "Tuning",
                       bench: BenchConfig, started_ns: int) -> dict[str, Any]:
    """The run descriptor of an offline run: the live controller's fields (the same archive
    identity), the scenario, and the files it read (attached by the writer)."""
    import datetime

    args = argparse.Namespace(law=law, profile=sc.profile, seed=seed, duration=sc.duration_s,
                              fidelity=sc.fidelity, friction=sc.friction)
    started = datetime.datetime.fromtimestamp(started_ns / 1e9, datetime.timezone.utc)
    return {**run_descriptor(args, tuning, bench), "mode": "offline", **asdict(sc),
            "params_file": sc.bench_params, "started": started.isoformat()}


def run_one(sc: Scenario, law: str, seed: int) -> dict[str, Any]:
    """One offline run; its metrics (:func:`valvebench.analysis.run.run_metrics`), with law and
    seed; a run whose bench tripped (the saturation guard) gives ``tripped``, the reason, instead
    (a study goes on with the other seeds)."""
    from valvebench.analysis.run import run_metrics, run_tables_to_signals

    try:
        tables = run_tables(sc, law, seed)
    except BenchTrip as err:
        return {"law": law, "seed": seed, "tripped": str(err)}
    metrics = run_metrics(run_tables_to_signals(tables.state, tables.sample, tables.truth),
                          sc.options)
    return {"law": law, "seed": seed, **metrics}


def compare(sc: Scenario, workers: int | None = None) -> dict[str, Any]:
    """All runs of the scenario (in parallel processes) and the per-law aggregate."""
    jobs = [(law, seed) for law in sc.laws for seed in sc.seeds]
    workers = workers or min(len(jobs), os.cpu_count() or 1)
    if workers > 1:
        with ProcessPoolExecutor(workers) as pool:
            runs = list(pool.map(run_one, [sc] * len(jobs), *zip(*jobs)))
    else:
        runs = [run_one(sc, law, seed) for law, seed in jobs]
    return {law: aggregate([r for r in runs if r["law"] == law]) for law in sc.laws}


def add_subparser(subparsers) -> None:
    p = subparsers.add_parser("simulate", help="offline controller comparison (no zenoh)",
                              description=__doc__)
    add_law_arguments(p)
    p.add_argument("--laws", default=",".join(LAWS), help="comma-separated (default: all)")
    p.add_argument("--seeds", type=int, default=1, help="run N seeds, from --first-seed on")
    p.add_argument("--first-seed", type=int, default=0, help="the first seed run")
    p.add_argument("--bench-params", metavar="FILE.toml", help="plant parameters")
    p.add_argument("--bench-config", metavar="FILE.toml", help="bench configuration")
    p.add_argument("--friction-scale", type=float, default=1.0,
                   help="scale the bench's F_s, F_c, σ0, σ1, σ2 (e.g. 0.7, 1.3)")
    p.add_argument("--drift", type=float, nargs=3, metavar=("SCALE", "T0", "T1"),
                   help="bench F_s, F_c ramp to SCALE between T0 and T1 s")
    p.add_argument("--start-scale", type=float, default=1.0,
                   help="adaptive estimates start at this multiple of the friction file")
    p.add_argument("--workers", type=int, help="processes (default: cores)")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.add_argument("--out", metavar="DIR", help="also write one MCAP archive per run here")
    p.set_defaults(func=run_simulate)


def run_simulate(args: argparse.Namespace) -> int:
    laws = parse_laws(args.laws, LAWS)
    check_count(args.seeds, "--seeds")
    check_count(args.first_seed, "--first-seed", lo=0)
    check_duration(args.duration)
    if args.workers is not None:
        check_count(args.workers, "--workers")
    sc = Scenario(laws, tuple(range(args.first_seed, args.first_seed + args.seeds)),
                  profile=args.profile, duration_s=args.duration,
                  bench_params=args.bench_params, bench_config=args.bench_config,
                  fidelity=args.fidelity, friction_scale=args.friction_scale,
                  drift=tuple(args.drift) if args.drift else None,
                  start_scale=args.start_scale, tuning=args.tuning, tuning_set=tuple(args.set),
                  friction=args.friction, out=args.out)
    try:
        result = compare(sc, args.workers)
    except RunFailure as err:  # a failed loop: no figures for that scenario
        print(f"error: {err}", file=sys.stderr)
        return 1
    print(json.dumps(result, indent=1) if args.json else format_table(result))
    tripped = sum(len(r["tripped"]) for r in result.values())
    if tripped:
        print(f"error: {tripped} run(s) tripped the bench (the \"tripped\" lines)", file=sys.stderr)
    return 1 if tripped else 0
