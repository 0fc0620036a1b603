"""Synthetic signals with known answers for the metric tests (SI: m, m/s, s)."""

from __future__ import annotations

import numpy as np
import pandas as pd

FS = 1000.0  # Hz


def series(t: np.ndarray, x: np.ndarray) -> pd.Series:
    return pd.Series(x, index=pd.Index(t, dtype=np.float64))


def time(duration_s: float, fs: float = FS) -> np.ndarray:
    return np.arange(int(round(duration_s * fs)) + 1) / fs


def triangle(t: np.ndarray, amplitude: float, period: float) -> np.ndarray:
    """Triangle wave from −amplitude (t = 0) to +amplitude (t = period/2); apexes on k·P/2."""
    phase = np.mod(t / period, 1.0)
    return amplitude * (4.0 * np.abs(phase - 0.5) - 1.0) * -1.0


# error band
OFFSET = 5e-6


def offset_sine() -> tuple[pd.Series, pd.Series, np.ndarray]:
    t = time(20.0)
    ref = 7.5e-3 * np.sin(0.1 * np.pi * t)
    pos = ref + OFFSET
    pos[t < 2.0] += 1e-3  # transient, excluded by default
    pos[10_000] += 40e-6  # spikes at t = 10 s and 15 s
    pos[15_000] -= 30e-6
    return series(t, pos), series(t, ref), t


# dead-zone lag
D = 50e-6  # dead band half-width, m
LAG = 0.123
FS_ODD = 997.0  # lag and crossings fall between samples


def ramp_case(direction: int, lag: float = LAG, fs: float = FS_ODD):
    t = time(10.0, fs)
    ref = direction * 1e-3 * (t - 5.0)
    pos = direction * 1e-3 * (t - lag - 5.0)
    return series(t, ref), series(t, pos)


# reversal dwell
A_TRI, P_TRI, SPEED = 1e-3, 2.0, 2e-3  # triangle: 1 mm amplitude, 2 s period, 2 mm/s
HOLDS = [0.10, 0.15, 0.20, 0.25, 0.30, 0.35, 0.40]  # at the reversals 1, 2, …, 7 s
RAMP = 0.004  # half-width of the velocity transitions, s


def held_velocity(t: np.ndarray) -> np.ndarray:
    """Velocity of a spool that follows the triangle but sits still HOLDS[k] after reversal k."""
    knots, values = [0.0], [SPEED]
    for k, hold in enumerate(HOLDS):
        t_r, new = 1.0 + k, (-1.0) ** (k + 1) * SPEED
        knots += [t_r - RAMP, t_r + RAMP, t_r + hold - RAMP, t_r + hold + RAMP]
        values += [-new, 0.0, 0.0, new]
    return np.interp(t, knots, values)


def triangle_case(fs: float = FS):
    t = time(7.9, fs)
    return t, series(t, triangle(t, A_TRI, P_TRI)), held_velocity(t)


# run health
def sample_table(seq: list[int], period_ns: int = 1_000_000) -> pd.DataFrame:
    s = np.asarray(seq, dtype=np.uint64)
    return pd.DataFrame({"seq": s, "stamp_ns": s * np.uint64(period_ns) + np.uint64(7)})


def event_table(rows: list[tuple[int, int, int]]) -> pd.DataFrame:
    """Rows of (kind, code, count), one per ms."""
    return pd.DataFrame({"host_ns": np.arange(len(rows)) * 1_000_000,
                         "kind": [r[0] for r in rows], "code": [r[1] for r in rows],
                         "count": [r[2] for r in rows], "value": 0.0, "detail": ""})
