"""The two-pass sweep (docs/identification.md, "The two-pass sweep").

Pass 1 is the packaged ``identify_sweep`` (and ``identify_steps``) with the plain ``identify``
law. Its steady segments give a PROVISIONAL friction model (:func:`.fit.provisional`: the
least-squares Stribeck fit without the refusal checks, σ0 from the steps, σ1 from eq. 36).

Pass 2 sweeps again, with the PID's k_p set to ``[identification] pass2_k_p`` (softer) and
that model's LuGre feed-forward driven by the reference (``[identification] friction_file``,
``controller/laws/identify.py``), at the speeds of
a fine geometric grid (ratio :data:`STEP_RATIO`) inside every gap wider than
:data:`GAP_RATIO` between pass 1's steady speeds of either direction. Which of them slide
steadily is for the segment tests to say, as in pass 1; the final fit uses the steady segments
of both passes. The feed-forward is an input from the reference: the friction the fit reads
comes from the pressures (eq. 30), so it only changes which speeds are steady, not what a
steady segment measures.

When pass 1 is too unsteady for even a provisional model (fewer than 4 steady segments in a
direction: random bench 15's loop stick-slips and limit-cycles from 1.3 mm/s up at pass 1's
k_p), pass 2 starts with a SOFT sweep (:data:`SOFT`): pass 1's speeds that are unsteady in
either direction again, at ``pass2_k_p`` without a feed-forward. The model is then fitted on
both, and the gap sweep runs as above.
"""

from __future__ import annotations

import logging
import math
import tomllib
from pathlib import Path
from typing import NamedTuple, Sequence

from valvebench.controller.laws.friction import Friction

from .errors import IdentificationError
from .fit import PASS2, Gathered, pass_of, provisional, provisional_fits
from .segments import SegmentOptions, Sliding
from .stribeck import speed_of
from .toml_text import toml_value
from .valve import Valve

log = logging.getLogger(__name__)

PROFILE = "identify_sweep"
GAP_RATIO = 1.65  # a gap between steady speeds wider than this factor is swept again; the
#                   packaged sweep's own spacing is at most 8/5
STEP_RATIO = 1.12  # spacing of pass 2's speeds inside a gap (factor)
MARGIN = 1.02  # pass 2's speeds stay this factor inside a gap's steady edges
SOFT = f"{PASS2}_soft"  # the soft sweep's run name (pass 2 when pass 1 gives no model)


class Pass2(NamedTuple):
    """One run of the second pass: its speeds (m/s), the files written for it, its name."""

    speeds: list[float]  # m/s
    friction_file: Path | None  # the provisional model, fed forward; None: the soft sweep
    profile_file: Path  # the sweep profile with pass 2's speeds
    k_p: float = 0.0  # pass 2's PID gain (N/m); 0: the tuning's [identification.pid] k_p
    name: str = PASS2  # the run's (and its profile's) name: PASS2 or SOFT

    def overrides(self, feedforward: bool = True) -> tuple[str, ...]:
        """The ``--set`` overrides of pass 2's identify law: pass 2's k_p and the feed-forward
        (``feedforward`` False: the k_p only, a study's control)."""
        gain = (f"identification.pid.k_p={self.k_p!r}",) if self.k_p > 0.0 else ()
        ff = ((f"identification.friction_file={self.friction_file}",)
              if feedforward and self.friction_file is not None else ())
        return (*ff, *gain)


def pass2_speeds(sliding: Sequence[Sliding], top_m_s: float) -> list[float]:
    """Pass 2's speeds (m/s, increasing): the grid 10⁻³·STEP_RATIOᵏ m/s inside each gap wider
    than GAP_RATIO between one direction's steady speeds (by MARGIN), at most ``top_m_s``."""
    spans = []
    for sign in (1.0, -1.0):
        steady = sorted({speed_of(p) for p in sliding if p.v * sign > 0})
        spans += [(a * MARGIN, b / MARGIN) for a, b in zip(steady, steady[1:])
                  if b / a > GAP_RATIO]
    if not spans:
        return []
    lo, hi = min(a for a, _ in spans), min(max(b for _, b in spans), top_m_s)
    k0, k1 = (math.floor(math.log(x / 1e-3) / math.log(STEP_RATIO)) for x in (lo, hi))
    grid = (1e-3 * STEP_RATIO**k for k in range(k0, k1 + 2))
    return [round(v, 9) for v in grid if any(a <= v <= b for a, b in spans) and v <= top_m_s]


def unsteady_speeds(sliding: Sequence[Sliding], swept: Sequence[float]) -> list[float]:
    """The ``swept`` speeds (m/s) without a steady segment in at least one direction."""
    both = [{speed_of(p) for p in sliding if p.v * sign > 0} for sign in (1.0, -1.0)]
    return [v for v in sorted(swept) if any(round(v, 9) not in s for s in both)]


def plan(got: Gathered, valve: Valve, folder: Path, profile_path: Path, k_p: float = 0.0,
         opts: SegmentOptions = SegmentOptions()) -> Pass2:
    """The next run of pass 2 after the runs that gave ``got`` (:func:`.fit.gather`), its PID
    at ``k_p`` (N/m; 0: the tuning's): the gap sweep with the provisional model (both written
    into ``folder``: the sweep ``profile_path`` with pass 2's speeds), or, when pass 1 alone
    gives no provisional model, the soft sweep of its unsteady speeds without one.
    IdentificationError when there is no gap to sweep again, or no provisional model even
    after the soft sweep."""
    swept = tomllib.loads(profile_path.read_text())["profile"]["speeds_m_s"]
    try:
        fits = provisional_fits(got.sliding)
    except IdentificationError as err:
        again = unsteady_speeds(got.sliding, swept)
        if any(pass_of(n) == 2 for n in got.names) or not again:
            raise
        log.warning("%s: pass 2 sweeps pass 1's unsteady speeds softly first", err)
        return write_profile(folder, SOFT, again, profile_path)._replace(k_p=k_p)
    friction = provisional(fits, got.holds, valve, opts)
    speeds = pass2_speeds(got.sliding, max(swept))
    if not speeds:
        raise IdentificationError("pass 2: no gap wider than a factor "
                                  f"{GAP_RATIO:g} between pass 1's steady speeds")
    return write_pass2(folder, friction, speeds, profile_path)._replace(k_p=k_p)


def write_pass2(folder: Path, friction: Friction, speeds: Sequence[float],
                profile_path: Path) -> Pass2:
    """The files pass 2 runs with, in ``folder``: the provisional ``friction`` (the controller's
    friction file format, labelled provisional) and the sweep ``profile_path`` with ``speeds``
    (m/s)."""
    second = write_profile(folder, PASS2, speeds, profile_path)
    fr_file = folder / "pass2_friction.toml"
    rows = ["# PROVISIONAL LuGre model from the steady segments so far (pass 1 and any soft sweep;",
            "# least squares without the identification's checks:",
            "# valvebench.analysis.identification.fit.provisional). Fed forward by pass 2's",
            "# identify law; NOT an identification result. SI units."]
    for name in ("positive", "negative"):
        d = getattr(friction, name)
        rows += [f"[{name}]"] + [f"{k} = {toml_value(getattr(d, k))}" for k in d._fields]
    fr_file.write_text("\n".join(rows) + "\n")
    return second._replace(friction_file=fr_file)


def write_profile(folder: Path, name: str, speeds: Sequence[float], profile_path: Path) -> Pass2:
    """The sweep ``profile_path`` with ``speeds`` (m/s), written into ``folder`` as run ``name``
    of pass 2 (no feed-forward yet)."""
    folder.mkdir(parents=True, exist_ok=True)
    sweep = {**tomllib.loads(profile_path.read_text())["profile"], "name": name,
             "speeds_m_s": [float(v) for v in speeds]}
    pf = folder / f"{name}.toml"
    pf.write_text("# identify_sweep's second pass (analysis/identification/two_pass.py)\n"
                  "[profile]\n" + "".join(f"{k} = {toml_value(v)}\n" for k, v in sweep.items()))
    return Pass2(list(sweep["speeds_m_s"]), None, pf, name=name)


def speeds_by_pass(sliding: Sequence[Sliding]) -> dict[str, dict[int, list[float]]]:
    """Per direction and pass, the reference speeds (m/s, increasing) with steady segments."""
    out: dict[str, dict[int, list[float]]] = {}
    for d, sign in (("positive", 1.0), ("negative", -1.0)):
        out[d] = {n: sorted({speed_of(p) for p in sliding
                             if p.v * sign > 0 and pass_of(p.run) == n}) for n in (1, 2)}
    return out


def pass_note(sliding: Sequence[Sliding]) -> str:
    """Which steady speeds (mm/s) came from which pass, per direction, as text."""
    lines = []
    for d, by in speeds_by_pass(sliding).items():
        cells = [f"pass {n}: " + (", ".join(f"{s * 1e3:.3g}" for s in v) or "none")
                 for n, v in by.items()]
        lines.append(f"{d} steady speeds (mm/s) — " + "; ".join(cells))
    return "\n".join(lines)
