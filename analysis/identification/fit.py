"""Runs → friction parameters: the whole fit of docs/design.md section 5 in one call."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable, NamedTuple, Sequence

import pandas as pd

from valvebench.controller.laws.friction import Direction, Friction

from .errors import IdentificationError
from .presliding import Presliding, XI, fit_sigma0, sigma1_ci, sigma1_eq36
from .segments import (Hold, SegmentOptions, Sliding, Unsteady, friction_signals, holds,
                       sliding_segments)
from .step_response import Kicks, StepResponse, find_kicks, fit_sigma1, join
from .stribeck import StribeckFit, fit_both, provisional_fit, speed_of
from .valve import Valve

PASS2 = "identify_sweep_pass2"  # the second pass's run name (analysis/identification/two_pass.py)


class RunData(NamedTuple):
    """One recorded run: a name (its file) and its ``sample`` and ``state`` tables."""

    name: str
    sample: pd.DataFrame
    state: pd.DataFrame


@dataclass
class Identification:
    """The fitted parameters of both directions and the data behind them (SI)."""

    stribeck: dict[str, StribeckFit]
    presliding: Presliding
    sigma1: dict[str, float]  # eq. (36), N·s/m
    sigma1_ci: dict[str, float]
    valve: Valve
    runs: list[str]
    sliding: list[Sliding]
    holds: list[Hold]
    skipped: list[str] = field(default_factory=list)  # segments left out, and why
    step_response: StepResponse | str = "not fitted"  # σ1 cross-check, or why there is none
    xi: float = XI

    def x_s(self, direction: str) -> float:
        """Steady presliding displacement F_c/σ0 of eq. (32) (m)."""
        return self.stribeck[direction].F_c / self.presliding.sigma0


class Gathered(NamedTuple):
    """What the runs give before any fit: steady and unsteady segments, holds, kick sets, the
    run names and what was left out."""

    sliding: list[Sliding]
    unsteady: list[Unsteady]
    holds: list[Hold]
    kicks: list[Kicks]
    names: list[str]
    skipped: list[str]


def pass_of(run: str) -> int:
    """1 or 2: the pass a run (its name: file paths joined by ";") belongs to; the second
    pass's files (offline) or recorder folder (pipeline) are named after :data:`PASS2`."""
    return 2 if PASS2 in run else 1


def _run_order(run: RunData) -> tuple[int, str]:
    """Pass, then name. By name alone the offline run's files and the pipeline's recorder
    folders would put the passes in different orders ("…_pass2_seed0.mcap" before
    "…_sweep_seed0.mcap", "…/identify_sweep/" before "…/identify_sweep_pass2/"), and the fits'
    sums would differ in their last digits (1e-9 relative)."""
    return pass_of(run.name), run.name


def gather(runs: Iterable[RunData], valve: Valve,
           opts: SegmentOptions = SegmentOptions()) -> Gathered:
    """The steady segments, holds and kicks of every run (eq. 30 per sample), the runs taken
    in the order of :func:`_run_order`: the fits then do not depend on the order the runs were
    given in, nor on whether they were read from files or from recorder folders."""
    sliding, rests, skipped, names, kicks = [], [], [], [], []
    unsteady: list[Unsteady] = []
    for run in sorted(runs, key=_run_order):
        names.append(run.name)
        if run.state.empty or run.sample.empty:
            skipped.append(f"{run.name}: no controller state or no bench samples")
            continue
        sig = friction_signals(run.sample, run.state, valve)
        got, left = sliding_segments(sig, run.name, valve, opts)
        sliding += got
        unsteady += left
        skipped += map(str, left)
        rests += holds(sig, run.name, valve, opts)
        kicks.append(find_kicks(sig, opts))
    return Gathered(sliding, unsteady, rests, kicks, names, skipped)


def identify(runs: Iterable[RunData], valve: Valve,
             opts: SegmentOptions = SegmentOptions()) -> Identification:
    """Fit F_s, F_c, v_s, σ2 (each direction), σ0 and σ1 from the runs' steady segments and
    presliding steps; IdentificationError names what is missing."""
    sliding, unsteady, rests, kicks, names, skipped = gather(runs, valve, opts)
    if not sliding:
        raise IdentificationError(
            "no steady constant-velocity segment in " + (", ".join(names) or "no runs")
            + (f" ({len(skipped)} left out: {skipped[0]}…)" if skipped else "")
            + ": run the identification sweep (controller profile identify_sweep)")
    try:
        fits = fit_both(sliding)
    except IdentificationError as err:
        raise IdentificationError(f"{err}{_no_steady(str(err), sliding, unsteady)}") from None
    for f in fits.values():
        skipped += f.left_out
    sliding = [p for p in sliding
               if speed_of(p) not in fits["positive" if p.v > 0 else "negative"].left_out_speeds]
    pre = fit_sigma0(rests, fits, opts)
    s1 = {d: sigma1_eq36(pre.sigma0, f.sigma2, valve) for d, f in fits.items()}
    s1_ci = {d: sigma1_ci(pre.sigma0, pre.sigma0_ci, f.ci["sigma2"], valve)
             for d, f in fits.items()}
    for d, v in s1.items():
        if v <= 0.0:
            raise IdentificationError(
                f"{d} direction: eq. (36) gives sigma1 = {v:.3g} N*s/m <= 0 (sigma2 "
                f"{fits[d].sigma2:.3g} N*s/m exceeds 2*xi*sqrt(m_m*(k_mk + sigma0))): check "
                "m_m in the tuning's [model]")
    step = fit_sigma1(join(kicks), fits, pre.sigma0, valve, sum(s1.values()) / len(s1))
    return Identification(fits, pre, s1, s1_ci, valve, names, sliding, rests, skipped, step)


def provisional_fits(sliding: Sequence[Sliding]) -> dict[str, StribeckFit]:
    """The least-squares Stribeck fit of each direction's steady segments WITHOUT the checks
    of :func:`identify` (:func:`.stribeck.provisional_fit`); IdentificationError when a
    direction has fewer segments than parameters."""
    return {d: provisional_fit([p for p in sliding if (p.v > 0) == (d == "positive")], d)
            for d in ("positive", "negative")}


def provisional(fits: dict[str, StribeckFit], holds: Sequence[Hold], valve: Valve,
                opts: SegmentOptions = SegmentOptions()) -> Friction:
    """A PROVISIONAL LuGre model: the :func:`provisional_fits`, σ0 from the presliding steps
    between the ``holds`` and σ1 from eq. (36). The two-pass sweep's second pass feeds it
    forward (docs/identification.md); it is never a result. IdentificationError when σ0
    cannot be fitted."""
    sigma0 = fit_sigma0(holds, fits, opts).sigma0
    rows = {d: Direction(f.F_s, f.F_c, f.v_s, sigma0,
                         max(sigma1_eq36(sigma0, f.sigma2, valve), 0.0), f.sigma2)
            for d, f in fits.items()}
    return Friction(rows["positive"], rows["negative"])


def _no_steady(error: str, sliding: list[Sliding], unsteady: list[Unsteady]) -> str:
    """For the error message of a refused direction: its speeds without any steady segment
    (mm/s) and why the fastest of them is not; "" if there are none."""
    sign = -1.0 if error.startswith("negative") else 1.0
    mm_s = lambda v: round(v * 1e3, 6)  # noqa: E731 - a speed's key across runs (mm/s)
    steady = {mm_s(p.v_ref) for p in sliding}
    left = [u for u in unsteady if u.v_ref * sign > 0 and mm_s(u.v_ref) not in steady]
    if not left:
        return ""
    speeds = sorted({mm_s(u.v_ref) for u in left})
    fastest = max(left, key=lambda u: abs(u.v_ref))
    return (f"; no segment at {', '.join(f'{v:+.3g}' for v in speeds)} mm/s is steady "
            f"(at the fastest: {fastest})")
