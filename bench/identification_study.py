"""Friction identification on the simulated bench (offline, the daq's frame and command path,
1 µm LVDT noise, 1 kHz): identified parameters against the bench's true ones, for the paper's
parameters and random sets within ±40 % (``daq.sim.params.random_friction``). Each bench
gets its own LVDT and pressure noise (seed = its number, the paper's 0), so that the errors of
different benches are independent draws: with one noise realisation for all, the σ1 of the step
response moved by the same −10 % on every bench.

    python bench/identification_study.py [--seeds 20] [--speeds] [--tuning FILE.toml]
                                         [--rate-hz 100000] [--jobs N] [--passes 1|2]

``--speeds`` also prints, per reference speed, the bias of the steady-segment friction against
the true steady friction F_ss(v) and how many segments were steady: how the gains in the
tuning's ``[identification]`` were chosen (try other gains with ``--tuning``). ``--rate-hz``
integrates the bench at another rate than its file's 10 kHz, to check that a result does not
depend on the integration step (daq/sim/lugre.py). ``--passes 1`` leaves out the sweep's
second pass (analysis/identification/two_pass.py); each line ends with the reference speeds
(mm/s, positive / negative) at which pass 2 gave steady segments.
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from collections import defaultdict
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from valvebench.analysis.identification.errors import IdentificationError
from valvebench.analysis.identification.experiment import read_runs, run_offline
from valvebench.analysis.identification.fit import Identification, identify
from valvebench.analysis.identification.two_pass import pass_of, speeds_by_pass
from valvebench.analysis.identification.valve import valve_from
from valvebench.controller.tuning import load_tuning
from valvebench.daq.config import load_bench_config
from valvebench.daq.sim.lugre import stribeck_force
from valvebench.daq.sim.params import load_params, random_friction

TOLERANCE = {"F_s": 2, "F_c": 2, "v_s": 10, "sigma2": 10, "sigma0": 10, "sigma1": 20}  # %


def study(case: int | None, tuning: str | None, rate_hz: float | None,
          passes: int = 2, feedforward: bool = True) -> tuple[str, dict, str | None]:
    """(the bench's line, per-speed bias of its steady segments, and with two passes the line
    of pass 1's runs alone: the same bench and noise as ``--passes 1``)."""
    params = load_params() if case is None else random_friction(load_params(), case)
    with tempfile.TemporaryDirectory() as tmp:
        runs, _ = read_runs(run_offline(Path(tmp), seed=case or 0, random_friction=case,
                                        tuning=tuning, rate_hz=rate_hz, passes=passes,
                                        feedforward=feedforward))
    valve = valve_from(load_tuning(tuning), load_bench_config().command.current_limit_a)
    name = "paper" if case is None else f"random {case}"
    line, bias = _line(name, runs, valve, params)
    alone = [r for r in runs if pass_of(r.name) == 1]
    before = _line(f"{'':10} pass 1 alone:", alone, valve, params)[0] if passes == 2 else None
    return line, bias, before


def _line(name: str, runs: list, valve, params) -> tuple[str, dict]:
    """One bench's identification from ``runs``: errors in % of the truth (or the refusal),
    and the per-speed bias of the steady segments."""
    try:
        ident = identify(runs, valve)
    except IdentificationError as err:
        return f"{name:10} refused: {err}", {}
    cells, bias = [], defaultdict(list)
    for d in ("positive", "negative"):
        r, f = getattr(params.friction, d), ident.stribeck[d]
        true = {"F_s": abs(r.fs_n), "F_c": abs(r.fc_n), "v_s": abs(r.vs_m_s),
                "sigma2": r.sigma2_n_s_m, "sigma0": r.sigma0_n_m, "sigma1": r.sigma1_n_s_m}
        got = {"F_s": f.F_s, "F_c": f.F_c, "v_s": f.v_s, "sigma2": f.sigma2,
               "sigma0": ident.presliding.sigma0, "sigma1": ident.sigma1[d]}
        err = {k: (got[k] / true[k] - 1) * 100 for k in true}
        bad = [k for k in err if abs(err[k]) > TOLERANCE[k]]
        cells.append(f"{d[:3]} " + " ".join(f"{k} {err[k]:+5.1f}" for k in err)
                     + f" (v_s +- {f.ci['v_s'] / f.v_s * 100:.1f})"
                     + (f"  OUT {','.join(bad)}" if bad else ""))
    cells.append(_step_cell(ident, params.friction.positive.sigma1_n_s_m))
    by = speeds_by_pass(ident.sliding)
    cells.append("pass 2 speeds " + " / ".join(
        ",".join(f"{v * 1e3:.3g}" for v in by[d][2]) or "none" for d in by))
    for s in ident.sliding:
        r = params.friction.positive if s.v > 0 else params.friction.negative
        ss = stribeck_force(s.v, r.fs_n, r.fc_n, r.vs_m_s, r.sigma2_n_s_m)
        bias[round(s.v_ref * 1e3, 2)].append((s.F / ss - 1) * 100)
    return f"{name:10} " + " | ".join(cells), bias


def _step_cell(ident: Identification, sigma1_true: float) -> str:
    """The σ1 cross-check from the step response: error and 95 % half-width (% of the truth)."""
    step = ident.step_response
    if isinstance(step, str):
        return f"step: none ({step})"
    err, half = (step.sigma1 / sigma1_true - 1) * 100, step.sigma1_ci / sigma1_true * 100
    return (f"step sigma1 {err:+5.1f} +- {half:4.1f}" + ("" if abs(err) <= half else "  MISS")
            + f" tau {step.tau_s * 1e3:.3f} ms, {step.kicks} kicks")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20, help="random sets 1..N besides the paper's")
    ap.add_argument("--speeds", action="store_true", help="per-speed bias of the segments")
    ap.add_argument("--tuning", help="controller tuning file (default: packaged)")
    ap.add_argument("--rate-hz", type=float, help="bench integration rate (default: its file's)")
    ap.add_argument("--passes", type=int, choices=(1, 2), default=2,
                    help="sweep passes (analysis/identification/two_pass.py; 1: pass 1 only)")
    ap.add_argument("--no-feedforward", action="store_true",
                    help="pass 2 without pass 1's provisional friction fed forward (a control)")
    ap.add_argument("--cases", help="comma-separated benches instead of paper + 1..N "
                                    "(0 = the paper's), e.g. 4,6,7,9,15")
    ap.add_argument("--jobs", type=int, default=os.cpu_count(),
                    help="worker processes (default: one per core)")
    args = ap.parse_args()
    print(f"# machine: {platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}; errors in % of the bench's true values "
          f"(tolerances {TOLERANCE}); bench integrated at "
          f"{args.rate_hz or load_params().model.rate_hz:g} Hz; {args.passes} sweep pass(es)"
          + (", pass 2 without feed-forward" if args.no_feedforward else ""))
    t0 = time.perf_counter()
    cases = ([int(c) or None for c in args.cases.split(",")] if args.cases
             else [None, *range(1, args.seeds + 1)])
    per_speed = defaultdict(list)
    ok, ok_before = 0, 0
    with ProcessPoolExecutor(max(1, args.jobs)) as pool:
        for line, bias, before in pool.map(study, cases, [args.tuning] * len(cases),
                                           [args.rate_hz] * len(cases),
                                           [args.passes] * len(cases),
                                           [not args.no_feedforward] * len(cases)):
            print(line, flush=True)
            ok += bool(bias) and "OUT" not in line
            if before is not None:
                print(before, flush=True)
                ok_before += "refused" not in before and "OUT" not in before
            for v, b in bias.items():
                per_speed[v] += b
    print(f"# {ok} of {len(cases)} within all tolerances"
          + (f" (pass 1 alone: {ok_before})" if args.passes == 2 else "")
          + f"; {time.perf_counter() - t0:.0f} s")
    if args.speeds:
        print("# steady segments: speed (mm/s), count, friction bias mean / worst (%)")
        for v in sorted(per_speed):
            b = np.array(per_speed[v])
            print(f"{v:+7.2f} {len(b):4d} {b.mean():+6.2f} {b[np.argmax(abs(b))]:+6.2f}")


if __name__ == "__main__":
    main()
