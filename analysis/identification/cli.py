"""``valvebench identify``: friction identification (docs/design.md section 5), from the bench to the
controller's friction file.

Without ``--from`` it runs the experiments first — the ``identify`` law on the profiles
``identify_sweep`` (constant-velocity runs at 17 speeds, each direction) and
``identify_steps`` (sharp kicks, then slow presliding steps), then the sweep's second pass
where the first left gaps between steady speeds (pass 1's provisional friction fed forward,
after a soft sweep of pass 1's unsteady speeds when pass 1 is too unsteady for that model;
``--passes 1``: none) — through the whole pipeline (simulated bench on the
embedded default; ``--offline``: in this process, no zenoh), recording each as MCAP. It then
fits, writes ``friction.toml`` (the controller's ``--friction``), ``identification.json`` and
``identification.md`` with the Stribeck curves into the run folder, and prints Tables 1 and 2
and σ1 from the step response beside eq. (36)'s.
``--compare`` goes on with the controller comparison using the identified parameters: a lab's
day on the bench in one command.
"""

from __future__ import annotations

import argparse
import datetime
import json
import sys
import time
from pathlib import Path

from valvebench.controller.choices import DEFAULT_PROFILE, LAWS
from valvebench.controller.cli import check_count, check_duration
from valvebench.daq.config import load_bench_config
from valvebench.daq.wire import BenchKeys

from .errors import IdentificationError


def add_subparser(subparsers) -> None:
    p = subparsers.add_parser("identify", help="friction identification: experiments, fit, "
                              "friction file", description=__doc__)
    p.add_argument("--from", dest="paths", nargs="+", metavar="PATH",
                   help="fit these recorded runs (MCAP files or folders) instead of running "
                        "the experiments")
    p.add_argument("--offline", action="store_true",
                   help="run the experiments in this process (simulated bench, no zenoh)")
    p.add_argument("--mode", choices=["lockstep", "realtime"], default="lockstep",
                   help="pipeline: how the simulated bench is paced")
    p.add_argument("--seed", type=int, default=0, help="seed of the runs (and of --compare's)")
    p.add_argument("--bench-id", default="bench0",
                   help="bench id: keys are valvebench/<bench-id>/…")
    p.add_argument("--bench-params", metavar="FILE.toml", help="--offline: plant parameters")
    p.add_argument("--random-friction", type=int, metavar="SEED",
                   help="--offline: bench friction drawn within ±40 %% of the plant file's")
    p.add_argument("--bench-config", metavar="FILE.toml",
                   help="the simulated bench's configuration, for every service of the "
                        "pipeline (and its command current limit marks saturation)")
    p.add_argument("--tuning", metavar="FILE.toml",
                   help="controller tuning: the identify law's gains, and m_m, k_mk, F_mk0, "
                        "A_m of eq. (30)/(36)")
    p.add_argument("--passes", type=int, choices=(1, 2), default=2,
                   help="sweep passes: 2 sweeps again where pass 1 left a gap between steady "
                        "speeds, at the tuning's [identification] pass2_k_p and with pass 1's "
                        "provisional friction fed forward, after a soft sweep of pass 1's "
                        "unsteady speeds if pass 1 gives no such model (1: pass 1 only)")
    p.add_argument("--out", default="runs", help="parent folder of the identification folder")
    p.add_argument("--json", action="store_true", help="print the fitted values as JSON")
    p.add_argument("--compare", action="store_true",
                   help="then run the controller comparison with the identified parameters")
    p.add_argument("--compare-duration", type=float, default=40.0, metavar="S",
                   help="run length per controller of --compare (s)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from valvebench.controller.tuning import load_tuning

    from .experiment import read_runs
    from .fit import identify
    from .report import step_response_note, tables, write_report
    from .result import as_json, write_friction_file
    from .two_pass import pass_note
    from .valve import valve_from

    check_count(args.seed, "--seed", lo=0)
    check_duration(args.compare_duration, "--compare-duration")
    BenchKeys(args.bench_id)
    if (args.bench_params or args.random_friction is not None) and not args.offline:
        raise ValueError("--bench-params and --random-friction need --offline (the pipeline's "
                         "bench takes its parameters from --bench-config)")
    valve = valve_from(load_tuning(args.tuning),
                       load_bench_config(args.bench_config).command.current_limit_a)
    if not args.offline and not args.paths:
        from valvebench.analysis.pipeline import check_simulated

        check_simulated(args.bench_config)
    folder = _folder(args.out)
    started = time.monotonic()
    paths = args.paths or _experiments(folder / "experiments", args)
    runs, notes = read_runs(paths)
    for note in notes:
        print(f"warning: {note}", file=sys.stderr)
    if not runs:
        raise IdentificationError(f"no readable run in {', '.join(map(str, paths))}")
    ident = identify(runs, valve)
    friction = write_friction_file(ident, folder / "friction.toml")
    result = json.dumps({**as_json(ident), "friction_file": str(friction)}, indent=1)
    (folder / "identification.json").write_text(result)
    report = write_report(ident, folder, str(friction))
    if args.json:
        print(result)
    else:
        print(tables(ident))
        print(f"\n{step_response_note(ident)}")
        print(f"\n{pass_note(ident.sliding)}")
        print(f"\n{len(ident.sliding)} steady segments, {len(ident.skipped)} left out (see the "
              f"report), {len(ident.presliding.steps)} presliding steps")
        print(f"friction file: {friction}\nreport: {report}  "
              f"({time.monotonic() - started:.0f} s)")
    if args.compare:
        return _compare(args, folder, friction)
    return 0


def _folder(parent: str) -> Path:
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    folder = Path(parent) / f"identify-{stamp}"
    folder.mkdir(parents=True, exist_ok=False)
    return folder


def _experiments(folder: Path, args: argparse.Namespace) -> list[Path]:
    from .experiment import run_offline, run_pipeline

    if args.offline:
        return run_offline(folder, args.seed, args.bench_params, args.bench_config,
                           args.tuning, args.random_friction, passes=args.passes)
    return run_pipeline(folder, args, passes=args.passes)


def _compare(args: argparse.Namespace, folder: Path, friction: Path) -> int:
    """The controller comparison (paper scenario) with the identified friction parameters."""
    print("\ncontroller comparison with the identified parameters:", flush=True)
    if args.offline:
        from valvebench.analysis.comparison import format_table
        from valvebench.controller.compare import Scenario, compare

        sc = Scenario(seeds=(args.seed,), duration_s=args.compare_duration,
                      bench_params=args.bench_params, bench_config=args.bench_config,
                      random_friction=args.random_friction, tuning=args.tuning,
                      friction=str(friction), out=str(folder / "comparison"))
        text = format_table(compare(sc))
        (folder / "comparison.md").write_text(text + "\n")
        print(text)
        return 0
    from valvebench.analysis.pipeline import run as run_comparison

    return run_comparison(argparse.Namespace(**{
        **vars(args), "laws": ",".join(LAWS), "profile": DEFAULT_PROFILE,
        "duration": args.compare_duration, "out": str(folder), "friction": str(friction)}))
