"""Steady constant-velocity segments and presliding holds of a recorded run (eq. 30).

The friction force of every answered sample is F_f = p_L·A_m − k_mk·x_m − F_mk0·sign(x_m)
(eq. 30, inertia neglected: the segments are at constant velocity or at rest). Segments are
found from the controller's own reference in the run (``state.v_ref_m_s``, ``x_ref_m``), so
archived runs need nothing else.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pandas as pd

from .errors import IdentificationError
from .valve import Valve

RIPPLE_SAMPLES = 10  # velocity over 10 samples: 1 um LVDT noise gives 0.11 mm/s RMS at 1 kHz


@dataclass(frozen=True)
class SegmentOptions:
    settle_s: float = 0.05  # skipped after the reference reaches constant velocity or rest (s)
    settle_m: float = 0.3e-3  # and at least this travel: after a reversal the bristle needs
    #                           a few F_s/σ0 (~50 um each) of travel to reach z = g(v) (m)
    tail_s: float = 0.01  # skipped before the reference changes again (s)
    min_steady_s: float = 0.05  # shorter steady windows are not used (s)
    centre_margin_m: float = 0.2e-3  # samples with |x_m| below this are not used (preload, m)
    max_ripple: float = 0.10  # velocity ripple (10-sample slopes, RMS) above this fraction of
    #                           the speed: stick-slip (simulated bench: 20-250 % came with 2-50 %
    #                           bias of F_ss, <= 6 % with < 1 %)
    ripple_floor: float = 1.8  # and above this multiple of what the LVDT noise alone gives
    #                            (0.11 mm/s for 1 um at 1 kHz; steady segments on the simulated
    #                            bench: 0.15-0.18 mm/s; 0.22+ came with -0.4..-1.2 % bias)
    jitter_z: float = 4.0  # the RMS second difference of x_m may exceed what the LVDT noise alone
    #                        gives by this many of its standard errors (second_difference_limit)
    max_speed_change: float = 0.05  # the two halves' velocities may differ by this fraction
    max_step_m: float = 100e-6  # a hold-to-hold step larger than this is not presliding (m)
    hold_window_s: float = 0.3  # a hold's rest force and position: mean over its last 0.3 s
    saturation: float = 0.995  # |pilot current| >= this x the limit counts as saturated


class Sliding(NamedTuple):
    """Mean friction over the steady part of one constant-velocity segment."""

    run: str
    v_ref: float  # reference speed (m/s)
    t0: float  # steady window (run time, s)
    t1: float
    v: float  # fitted velocity of x_m over the window (m/s)
    F: float  # mean F_f (N)
    F_sem: float  # its standard error (N)
    n: int
    ripple_m_s: float  # RMS velocity ripple over the window (m/s)


class Unsteady(NamedTuple):
    """A constant-velocity segment left out as not steady, and why."""

    run: str
    v_ref: float  # reference speed (m/s)
    t0: float  # start of its steady window (run time, s)
    why: str

    def __str__(self) -> str:
        return (f"{self.run}: the {self.v_ref * 1e3:+.4g} mm/s segment at t = {self.t0:.2f} s "
                f"is not steady ({self.why})")


class Hold(NamedTuple):
    """Mean position and friction while the reference rests at ``x_ref``."""

    run: str
    x_ref: float  # m
    t0: float  # steady window (run time, s)
    t1: float
    x: float  # mean x_m (m)
    F: float  # mean F_f (N)
    n: int


def friction_signals(sample: pd.DataFrame, state: pd.DataFrame, valve: Valve) -> pd.DataFrame:
    """One row per answered sample: run time t (s), x (m), F_f (N), drive p_L·A_m (N), x_ref,
    v_ref, the force demand u answering it (N), current (A)."""
    st = state.drop_duplicates("sample_seq")[["sample_seq", "stamp_ns", "x_ref_m", "v_ref_m_s",
                                              "force_n"]]
    sa = sample.drop_duplicates("seq")[["seq", "position_m", "p_a_pa", "p_b_pa",
                                        "pilot_current_a"]]
    j = st.merge(sa, left_on="sample_seq", right_on="seq").sort_values("stamp_ns")
    if j.empty:
        raise IdentificationError("no controller state matches a bench sample: not a "
                                  "closed-loop run")
    x = j["position_m"].to_numpy()
    drive = (j["p_a_pa"] - j["p_b_pa"]).to_numpy() * valve.A_m
    return pd.DataFrame({
        "t": (j["stamp_ns"].to_numpy() - j["stamp_ns"].iloc[0]) * 1e-9, "x": x,
        "F": drive - valve.k_mk * x - valve.F_mk0 * np.sign(x),
        "drive": drive, "x_ref": j["x_ref_m"].to_numpy(),
        "v_ref": j["v_ref_m_s"].to_numpy(), "u": j["force_n"].to_numpy(),
        "current": j["pilot_current_a"].to_numpy()})


def _pieces(values: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) index ranges over which ``values`` does not change."""
    cuts = np.flatnonzero(values[1:] != values[:-1]) + 1
    bounds = np.r_[0, cuts, len(values)]
    return list(zip(bounds[:-1].tolist(), bounds[1:].tolist()))


def _window(sig: pd.DataFrame, a: int, b: int, opts: SegmentOptions,
            speed: float = 0.0) -> pd.DataFrame:
    """Samples [a, b) without the settling time (or travel at ``speed`` m/s) and the tail."""
    t = sig["t"].to_numpy()
    settle = max(opts.settle_s, opts.settle_m / speed) if speed > 0.0 else opts.settle_s
    keep = (t >= t[a] + settle) & (t <= t[b - 1] - opts.tail_s)
    keep[:a] = keep[b:] = False
    keep &= np.abs(sig["x"].to_numpy()) >= opts.centre_margin_m
    return sig[keep]


def _check_saturation(w: pd.DataFrame, run: str, valve: Valve, opts: SegmentOptions,
                      what: str) -> None:
    peak = float(np.abs(w["current"]).max())
    if peak >= opts.saturation * valve.current_limit_a:
        raise IdentificationError(
            f"{run}: the pilot current saturates ({peak:.3g} A, limit "
            f"{valve.current_limit_a:.3g} A) during {what} at t = {w['t'].iloc[0]:.2f} s: the "
            "measured force is not the friction; lower the speed or raise the limit")


def sliding_segments(sig: pd.DataFrame, run: str, valve: Valve,
                     opts: SegmentOptions = SegmentOptions()
                     ) -> tuple[list[Sliding], list[Unsteady]]:
    """The steady constant-velocity segments of one run, and those left out as not steady."""
    out, skipped = [], []
    v_ref = sig["v_ref"].to_numpy()
    for a, b in _pieces(v_ref):
        if v_ref[a] == 0.0:
            continue
        w = _window(sig, a, b, opts, abs(v_ref[a]))
        what = f"the {v_ref[a] * 1e3:+.4g} mm/s segment"
        if len(w) < 3 or w["t"].iloc[-1] - w["t"].iloc[0] < opts.min_steady_s:
            continue  # the acceleration phases of a profile are not constant-velocity segments
        _check_saturation(w, run, valve, opts, what)
        t, x, f = (w[k].to_numpy() for k in ("t", "x", "F"))
        why = _unsteady(t, x, abs(v_ref[a]), valve, opts)
        if why:
            skipped.append(Unsteady(run, float(v_ref[a]), float(t[0]), why))
            continue
        out.append(Sliding(run, float(v_ref[a]), float(t[0]), float(t[-1]),
                           float(np.polyfit(t - t[0], x, 1)[0]), float(f.mean()),
                           float(f.std(ddof=1) / np.sqrt(len(f))), len(f),
                           velocity_ripple(t, x)))
    return out, skipped


def velocity_ripple(t: np.ndarray, x: np.ndarray, n: int = RIPPLE_SAMPLES) -> float:
    """RMS deviation of the n-sample least-squares velocity of x(t) from its mean (m/s)."""
    if len(x) <= n:
        return 0.0
    k = np.arange(n) - (n - 1) / 2.0
    dt = (t[-1] - t[0]) / (len(t) - 1)
    v = np.convolve(x, k[::-1] / (dt * float(k @ k)), mode="valid")
    return float(v.std())


def noise_ripple(noise_m: float, period_s: float, n: int = RIPPLE_SAMPLES) -> float:
    """:func:`velocity_ripple` of white position noise alone (m/s): σ·√(12/(n³ − n))/T."""
    return noise_m * math.sqrt(12.0 / (n**3 - n)) / period_s


def second_difference(x: np.ndarray) -> float:
    """RMS of the second difference x[k+1] − 2·x[k] + x[k−1] of the samples x (m): zero for
    motion at constant velocity, √6·σ for white position noise of RMS σ."""
    return float(np.sqrt(np.mean(np.diff(x, 2) ** 2))) if len(x) > 2 else 0.0


def second_difference_limit(noise_m: float, n: int, z: float) -> float:
    """Largest :func:`second_difference` (m) of n samples that white position noise of RMS
    ``noise_m`` explains, z standard errors above its mean √6·σ.

    The second difference of white noise is a moving average with autocorrelations −2/3 and 1/6
    at lags 1 and 2, so its mean square over n samples has a relative variance of
    2·(1 + 2·(4/9 + 1/36))/n = 35/(9·n), and its RMS a relative standard error of
    √(35/(36·n)).
    """
    return math.sqrt(6.0) * noise_m * (1.0 + z * math.sqrt(35.0 / (36.0 * max(n, 1))))


def _unsteady(t: np.ndarray, x: np.ndarray, speed: float, valve: Valve,
              opts: SegmentOptions) -> str:
    """Why the motion over the window is not steady sliding ("" if it is)."""
    ripple = velocity_ripple(t, x)
    limit = max(opts.max_ripple * speed,
                opts.ripple_floor * noise_ripple(valve.lvdt_noise_m, valve.period_s))
    if ripple > limit:
        return (f"velocity ripple {ripple * 1e3:.2g} mm/s RMS, limit {limit * 1e3:.2g} mm/s: "
                "stick-slip")
    jitter = second_difference(x)
    jitter_limit = second_difference_limit(valve.lvdt_noise_m, len(x) - 2, opts.jitter_z)
    if jitter > jitter_limit:
        return (f"second difference of the position {jitter * 1e6:.3g} um RMS, limit "
                f"{jitter_limit * 1e6:.3g} um from the LVDT noise: the spool oscillates at the "
                "sample rate, which 10-sample velocities average out")
    half = len(t) // 2
    v1, v2 = (np.polyfit(t[s], x[s], 1)[0] for s in (slice(0, half), slice(half, None)))
    change = abs(v2 - v1) / max(abs(v1), abs(v2))
    if change > opts.max_speed_change:
        return (f"the velocity changes by {change:.0%} between the window's halves, limit "
                f"{opts.max_speed_change:.0%}")
    return ""


def holds(sig: pd.DataFrame, run: str, valve: Valve,
          opts: SegmentOptions = SegmentOptions()) -> list[Hold]:
    """The periods at rest (reference velocity 0 and position constant), in time order."""
    out = []
    x_ref, v_ref = sig["x_ref"].to_numpy(), sig["v_ref"].to_numpy()
    for a, b in _pieces(x_ref):
        moving = np.flatnonzero(v_ref[a:b] != 0.0)
        if len(moving) and moving[-1] >= len(moving):  # moves inside, not just arriving
            continue
        a += len(moving)
        if b - a < 3:
            continue
        w = _window(sig, a, b, opts)
        w = w[w["t"] >= w["t"].iloc[-1] - opts.hold_window_s] if len(w) else w
        if len(w) < 3 or w["t"].iloc[-1] - w["t"].iloc[0] < opts.min_steady_s:
            continue
        _check_saturation(w, run, valve, opts, f"the hold at {x_ref[a] * 1e3:.4g} mm")
        out.append(Hold(run, float(x_ref[a]), float(w["t"].iloc[0]), float(w["t"].iloc[-1]),
                        float(w["x"].mean()), float(w["F"].mean()), len(w)))
    return out
