"""σ1 from the step response itself: the cross-check of eq. (36) (docs/design.md section 5).

The steps profile's kicks are sharp reference jumps at rest (``[profile.kicks]``). The
identification law holds its command frozen there, so each kick is an open-loop force step
(about 30 N), and the spool settles within 2–3 samples. Its presliding mode
√((k_mk + σ0)/m_m) ≈ 555 Hz is above the 500 Hz Nyquist rate, so no single step resolves it;
160 kicks together do.

Each kick is simulated with the LuGre model (paper eqs. 9–12) of the parameters already
fitted (F_s, F_c, v_s, σ2 per direction, and σ0), from the rest friction measured before it.
It is driven by F(t) = F0 + ΔF·(1 − e^(−t/τ)) from the instant its command acts: one period
after the sample it answers (daq/sim/cycle.py; the amplifier latches at the cycle boundary).
σ1 and the amplifier's lag τ are the two unknowns of one least-squares fit over all kicks.
The residuals are the first ``N_X`` samples of x_m, scaled by the LVDT noise, and the first
``N_F`` of p_L·A_m, scaled by the measured force noise. The model's displacement is scaled
to each kick's measured static displacement, so an error in σ0 does not pass into σ1.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import pandas as pd
from scipy import optimize

from .segments import SegmentOptions
from .stribeck import StribeckFit
from .valve import Valve

N_X = 5  # displacement samples per kick in the fit (the response is over after ~3)
N_F = 3  # force samples per kick (the lag τ ≈ 0.5 ms is over after 2)
PRE = 20  # samples before the onset that give the rest position and force
SETTLE = 15  # samples after the onset before the static displacement is averaged
MIN_POST = 10  # samples of static displacement at least
MIN_KICKS = 20
SUBSTEPS = 100  # RK4 steps per sample period: ω_n·h ≈ 0.035 at 555 Hz


class Kicks(NamedTuple):
    """Per kick (arrays over kicks): rest x0 (m), static step dx (m), rest drive F0 (N), its
    step dF (N), rest friction Ff0 (N), and the samples after the onset x (m), F (N)."""

    x0: np.ndarray
    dx: np.ndarray
    F0: np.ndarray
    dF: np.ndarray
    Ff0: np.ndarray
    x: np.ndarray  # (kicks, N_X)
    F: np.ndarray  # (kicks, N_F)


class StepResponse(NamedTuple):
    """The fit: σ1 (N·s/m), the amplifier lag τ (s), 95 % half-widths, how many kicks, and
    the RMS of the scaled residuals (≈ 1 when the model explains the data to the noise)."""

    sigma1: float
    sigma1_ci: float
    tau_s: float
    tau_ci: float
    kicks: int
    rms_residual: float


def find_kicks(sig: pd.DataFrame, opts: SegmentOptions = SegmentOptions()) -> Kicks:
    """The open-loop kicks of one run's :func:`segments.friction_signals`: reference jumps of
    at most ``opts.max_step_m`` at rest, answered by one constant command until the next."""
    x_ref, v_ref, u = (sig[k].to_numpy() for k in ("x_ref", "v_ref", "u"))
    x, drive, ff = (sig[k].to_numpy() for k in ("x", "drive", "F"))
    jump = np.flatnonzero((np.diff(x_ref) != 0.0) & (v_ref[1:] == 0.0) & (v_ref[:-1] == 0.0)) + 1
    jump = jump[np.abs(x_ref[jump] - x_ref[jump - 1]) <= opts.max_step_m]
    ends = np.r_[jump[1:], len(x)]
    rows = []
    for prev, i, end in zip(np.r_[-SETTLE - 1, jump[:-1]], jump, ends):  # prev: last jump
        on = i + 1  # the command answering sample i acts from sample i + 1's instant
        end = min(end + 1, len(x))
        if (on - PRE < prev + 1 + SETTLE or end - (on + SETTLE) < MIN_POST or on + N_X >= end
                or np.any(v_ref[on - PRE:end] != 0.0)):
            continue  # too short, or the reference moves around it
        if np.ptp(u[i:end - 1]) > 1e-9 * (1.0 + abs(u[i])):
            continue  # the loop closed during the kick: not an open-loop step
        pre, post = slice(on - PRE, on + 1), slice(on + SETTLE, end)
        x0, F0 = x[pre].mean(), drive[pre].mean()
        dx, dF = x[post].mean() - x0, drive[post].mean() - F0
        if dx * dF <= 0.0 or abs(dx) > opts.max_step_m:
            continue  # no presliding step (or a slip)
        rows.append((x0, dx, F0, dF, ff[pre].mean(), x[on + 1:on + 1 + N_X],
                     drive[on + 1:on + 1 + N_F]))
    if not rows:
        x0, dx, F0, dF, Ff0 = (np.empty(0) for _ in range(5))
        return Kicks(x0, dx, F0, dF, Ff0, np.empty((0, N_X)), np.empty((0, N_F)))
    cols = list(zip(*rows))
    x0, dx, F0, dF, Ff0 = (np.array(c) for c in cols[:5])
    return Kicks(x0, dx, F0, dF, Ff0, np.stack(cols[5]), np.stack(cols[6]))


def join(parts: list[Kicks]) -> Kicks:
    """The kicks of several runs as one set."""
    return Kicks(*(np.concatenate(c) for c in zip(*parts)))


def fit_sigma1(k: Kicks, fits: dict[str, StribeckFit], sigma0: float, valve: Valve,
               sigma1_start: float) -> StepResponse | str:
    """σ1 and τ from the kicks (see the module docstring); a reason string when there are
    too few kicks or the fit fails."""
    n = len(k.dx)
    if n < MIN_KICKS:
        return (f"{n} open-loop kick(s) found, need {MIN_KICKS}: run the identify_steps "
                "profile with its [profile.kicks]")
    noise_f = _force_noise(k)
    t_f = np.arange(1, N_F + 1) * valve.period_s

    def residuals(p: np.ndarray) -> np.ndarray:
        s1, tau = p
        y = simulate(k, s1, tau, fits, sigma0, valve)
        y = y / y[:, -1:] * k.dx[:, None]
        rx = (k.x - (k.x0[:, None] + y)) / valve.lvdt_noise_m
        rf = (k.F - (k.F0[:, None] + k.dF[:, None] * (1.0 - np.exp(-t_f / tau)))) / noise_f
        return np.concatenate([rx.ravel(), rf.ravel()])

    tau0 = 0.5 * valve.period_s
    try:
        sol = optimize.least_squares(
            residuals, [sigma1_start, tau0], x_scale=[0.1 * sigma1_start, 0.1 * tau0],
            bounds=([0.0, 0.01 * tau0], [50.0 * sigma1_start, 20.0 * tau0]))
        cov = np.linalg.inv(sol.jac.T @ sol.jac) * float(np.mean(sol.fun**2))
    except (ValueError, np.linalg.LinAlgError) as err:
        return f"the step-response fit failed: {err}"
    if not sol.success:
        return f"the step-response fit did not converge: {sol.message}"
    half = 1.96 * np.sqrt(np.diag(cov))
    return StepResponse(float(sol.x[0]), float(half[0]), float(sol.x[1]), float(half[1]), n,
                        float(np.sqrt(np.mean(sol.fun**2))))


def simulate(k: Kicks, sigma1: float, tau: float, fits: dict[str, StribeckFit],
             sigma0: float, valve: Valve) -> np.ndarray:
    """Displacement from rest (m) of every kick at the N_X samples after its onset:
    m_m·ẍ = F(t) − k_mk·x − F_mk0·sign(x) − (σ0·z + σ1·ż + σ2·ẋ), ż = ẋ − σ0·|ẋ|·z/g(ẋ),
    from ẋ = 0, σ0·z = Ff0, integrated by RK4."""
    pos, neg = fits["positive"], fits["negative"]
    h = valve.period_s / SUBSTEPS
    spring0 = valve.k_mk * k.x0 + valve.F_mk0 * np.sign(k.x0)

    def rate(t: float, x: np.ndarray, v: np.ndarray, z: np.ndarray):
        up = v >= 0.0
        f_s, f_c = np.where(up, pos.F_s, neg.F_s), np.where(up, pos.F_c, neg.F_c)
        v_s, s2 = np.where(up, pos.v_s, neg.v_s), np.where(up, pos.sigma2, neg.sigma2)
        g = f_c + (f_s - f_c) * np.exp(-(v / v_s) ** 2)  # σ0·g(v) of eq. (12), N
        zdot = v - sigma0 * np.abs(v) * z / g
        drive = k.F0 + k.dF * (1.0 - math.exp(-t / tau))
        f = drive - spring0 - valve.k_mk * x - (sigma0 * z + sigma1 * zdot + s2 * v)
        return v, f / valve.m_m, zdot

    x, v, z = np.zeros_like(k.dx), np.zeros_like(k.dx), k.Ff0 / sigma0
    out, t = np.empty((len(k.dx), N_X)), 0.0
    for j in range(N_X):
        for _ in range(SUBSTEPS):
            a = rate(t, x, v, z)
            b = rate(t + h / 2, x + h / 2 * a[0], v + h / 2 * a[1], z + h / 2 * a[2])
            c = rate(t + h / 2, x + h / 2 * b[0], v + h / 2 * b[1], z + h / 2 * b[2])
            d = rate(t + h, x + h * c[0], v + h * c[1], z + h * c[2])
            x = x + h / 6 * (a[0] + 2 * b[0] + 2 * c[0] + d[0])
            v = v + h / 6 * (a[1] + 2 * b[1] + 2 * c[1] + d[1])
            z = z + h / 6 * (a[2] + 2 * b[2] + 2 * c[2] + d[2])
            t += h
        out[:, j] = x
    return out


def _force_noise(k: Kicks) -> float:
    """RMS noise of p_L·A_m (N), from the force samples once the lag is over."""
    settled = k.F[:, -1] - (k.F0 + k.dF)
    return max(float(np.std(settled)), 1e-3)
