"""Running the identification experiments and reading them back.

The experiments are ordinary controller runs with the ``identify`` law (its PID, open loop at
rest; ``controller/laws/identify.py``) on two packaged profiles: ``identify_sweep``
(constant-velocity runs) and ``identify_steps`` (presliding steps). Each is recorded as an
MCAP run like any other, either through the whole pipeline (:func:`run_pipeline`: daq,
recorder, analysis and controller processes over zenoh) or in-process (:func:`run_offline`).
With ``passes=2`` (the default) both then run the sweep's second pass (:mod:`.two_pass`): the
same law at ``[identification] pass2_k_p`` with pass 1's provisional friction fed forward, at
speeds inside pass 1's gaps; when pass 1 gives no provisional model, a soft sweep of its
unsteady speeds (the same k_p, no feed-forward) comes first.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Iterable

from valvebench.analysis.archive import ArchiveError
from valvebench.analysis.batch import find_archives, group_runs, read_parts

from .errors import IdentificationError
from .fit import RunData, gather
from .two_pass import PROFILE, Pass2, plan
from .valve import valve_from

if TYPE_CHECKING:
    from valvebench.controller.compare import Scenario
    from valvebench.controller.simulate import RunTables

log = logging.getLogger(__name__)

LAW = "identify"
PROFILES = ("identify_sweep", "identify_steps")
FIELDS = {"sample": ["seq", "stamp_ns", "position_m", "p_a_pa", "p_b_pa", "pilot_current_a"],
          "state": ["sample_seq", "stamp_ns", "x_ref_m", "v_ref_m_s", "force_n"]}


def run_offline(folder: Path, seed: int = 0, bench_params: str | None = None,
                bench_config: str | None = None, tuning: str | None = None,
                random_friction: int | None = None, rate_hz: float | None = None,
                passes: int = 2, feedforward: bool = True) -> list[Path]:
    """Both experiments on the simulated bench in this process (``rate_hz``: integrated at
    another rate than its file's), then the sweep's second pass if ``passes`` is 2 and pass 1
    leaves a gap (:mod:`.two_pass`; ``feedforward`` False: pass 2 without the provisional
    model, at its own k_p still, a study's control); the MCAP files written."""
    from valvebench.controller.compare import Scenario

    def one(profile: str, name: str, tuning_set: tuple[str, ...] = ()) -> Path:
        offline_run(Scenario(laws=(LAW,), seeds=(seed,), profile=profile,
                             bench_params=bench_params, bench_config=bench_config,
                             tuning=tuning, tuning_set=tuning_set,
                             random_friction=random_friction, out=str(folder), run_name=name,
                             rate_hz=rate_hz), LAW, seed)
        return folder / f"{name}_seed{seed}.mcap"

    folder.mkdir(parents=True, exist_ok=True)
    paths = [one(p, p) for p in PROFILES]
    if passes == 2:
        _second_pass(paths, folder, tuning, bench_config, lambda second: one(
            str(second.profile_file), second.name, second.overrides(feedforward)))
    return paths


def offline_run(sc: Scenario, law: str, seed: int) -> RunTables:
    """One offline run of an experiment (:func:`controller.compare.run_tables`); the bench's
    saturation guard tripping (a sweep asking for more than the current limit for long) as an
    :class:`IdentificationError` that says what to change."""
    from valvebench.controller.compare import run_tables
    from valvebench.controller.errors import BenchTrip

    try:
        return run_tables(sc, law, seed)
    except BenchTrip as err:
        raise IdentificationError(f"{sc.run_name or sc.profile}: {err}: the measured force is not "
                                  "the friction; lower the fastest speed or raise "
                                  "[command].current_limit_a") from err


def run_pipeline(folder: Path, args: argparse.Namespace, passes: int = 2) -> list[Path]:
    """Both experiments through the pipeline (``args`` as ``valvebench run`` takes them), then
    the sweep's second pass as :func:`run_offline`; the folders the recorder wrote into."""
    from valvebench.analysis.pipeline import run_law

    for profile in PROFILES:
        run_law(LAW, argparse.Namespace(**{**vars(args), "profile": profile, "duration": None}),
                folder, name=profile)
    paths = [folder / p for p in PROFILES]

    def one(second: Pass2) -> Path:
        run_law(LAW, argparse.Namespace(**{
            **vars(args), "profile": str(second.profile_file), "duration": None,
            "set": [*(getattr(args, "set", None) or ()), *second.overrides()]}), folder,
            name=second.name)
        return folder / second.name

    if passes == 2:
        _second_pass(paths, folder, args.tuning, args.bench_config, one)
    return paths


def _second_pass(paths: list[Path], folder: Path, tuning: str | None, bench_config: str | None,
                 run: Callable[[Pass2], Path]) -> None:
    """Pass 2 after pass 1's ``paths``, each of its runs by ``run`` (which returns where it was
    recorded, appended to ``paths``): the soft sweep first if pass 1 gives no provisional
    model, then the gap sweep (:func:`.two_pass.plan`)."""
    runs, _ = read_runs(paths)
    while (second := _plan(runs, folder, tuning, bench_config)) is not None:
        paths.append(run(second))
        if second.friction_file is not None:
            return
        runs += read_runs(paths[-1:])[0]  # the soft sweep's, beside those already read


def _plan(runs: list[RunData], folder: Path, tuning: str | None,
          bench_config: str | None) -> Pass2 | None:
    """Pass 2's next run after the recorded ``runs`` (:func:`.two_pass.plan`), or None (logged)
    when there is no gap to sweep again or no provisional model."""
    from valvebench.controller.setup import profile_path
    from valvebench.controller.tuning import load_tuning
    from valvebench.daq.config import load_bench_config

    tun = load_tuning(tuning)
    valve = valve_from(tun, load_bench_config(bench_config).command.current_limit_a)
    try:
        return plan(gather(runs, valve), valve, folder, profile_path(PROFILE),
                    tun.identify.pass2_k_p)
    except IdentificationError as err:
        log.warning("no second pass of the sweep: %s", err)
        return None


def read_runs(paths: Iterable[str | Path]) -> tuple[list[RunData], list[str]]:
    """The runs recorded in ``paths`` (files, or folders searched for ``*.mcap``; a run split
    by the recorder is joined) and the warnings and errors met on the way. A file that is not
    MCAP is reported, not fatal; a damaged one is read up to the damage."""
    files, missing = find_archives(paths)
    groups, failed = group_runs(files)
    notes = [r.row["error"] for r in missing + failed]
    runs = []
    for group in groups:
        try:
            _, tables = read_parts(group, notes, ("sample", "state"), FIELDS)
        except ArchiveError as err:
            notes.append(str(err))
            continue
        runs.append(RunData(";".join(group), tables["sample"], tables["state"]))
    return runs, notes
