"""Constant-velocity Kalman filter on the LVDT position: x̂ (m), v̂ (m/s) and var(v̂) (m²/s²).

Model: state x = [position, velocity], F = [[1, T], [0, 1]], white acceleration of spectral
density q (m²/s³): Q = q·[[T³/3, T²/2], [T²/2, T]]; measurement H = [1, 0], R = σ_n² + Δ²/12
(LVDT noise plus ADC quantisation, m²).

Two implementations with identical maths (Joseph-form update, as filterpy):

- the pure scalar functions ``predict``/``update``/``step`` on a ``KFState`` (what the loop uses,
  ~1 µs per sample in CPython), and
- ``FilterpyVelocityKF``, the same filter built on ``filterpy.kalman.KalmanFilter`` (reference).

Timing: ``step`` predicts over the actual interval between bench timestamps, so a lost sample
gives one predict over 2 periods; a repeated sample (same or older timestamp) is skipped.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from filterpy.kalman import KalmanFilter

if TYPE_CHECKING:
    from valvebench.controller.spool_ekf import SpoolModel


class KFState(NamedTuple):
    """Filter state: estimates and the symmetric covariance P = [[p11, p12], [p12, p22]]."""

    t_s: float  # timestamp of the last processed measurement (s)
    x: float  # position estimate x̂ (m)
    v: float  # velocity estimate v̂ (m/s)
    p11: float  # var(x̂) (m²)
    p12: float  # cov(x̂, v̂) (m²/s)
    p22: float  # var(v̂) (m²/s²)


class EstimatorParams(NamedTuple):
    """Kalman tuning: acceleration spectral density q (m²/s³), measurement variance R (m²);
    ``spool`` set: the spool's extended filter (``controller.spool_ekf``), which keeps q for
    the centre band."""

    q: float
    r_m2: float
    spool: "SpoolModel | None" = None
    command_delay_s: float | None = None  # the EKF's: sample → its answer acting (s); None: T


def measurement_variance(noise_rms_m: float, lsb_m: float) -> float:
    """R (m²) from the LVDT noise RMS (m) and the ADC step (m), quantisation as uniform Δ²/12."""
    return noise_rms_m**2 + lsb_m**2 / 12.0


def initial_state(t_s: float, z_m: float, r_m2: float, v_var_m2_s2: float = 1e-4) -> KFState:
    """State after the first measurement z (m): x̂ = z, v̂ = 0, P = diag(R, v_var)."""
    return KFState(t_s, z_m, 0.0, r_m2, 0.0, v_var_m2_s2)


def predict(s: KFState, dt_s: float, q: float) -> KFState:
    """Propagate over dt (s) with acceleration spectral density q (m²/s³): x = F·x, P = F·P·Fᵀ + Q."""
    T = dt_s
    p11 = s.p11 + 2.0 * T * s.p12 + T * T * s.p22 + q * T**3 / 3.0
    p12 = s.p12 + T * s.p22 + q * T * T / 2.0
    p22 = s.p22 + q * T
    return KFState(s.t_s + T, s.x + T * s.v, s.v, p11, p12, p22)


def update(s: KFState, z_m: float, r_m2: float) -> KFState:
    """Measurement update with position z (m), variance R (m²); Joseph form as filterpy."""
    S = s.p11 + r_m2
    k1 = s.p11 / S
    k2 = s.p12 / S
    y = z_m - s.x
    # P = (I − K·H)·P·(I − K·H)ᵀ + K·R·Kᵀ, written out for the 2×2 case.
    a = 1.0 - k1
    p11 = a * a * s.p11 + k1 * k1 * r_m2
    p12 = a * (s.p12 - k2 * s.p11) + k1 * k2 * r_m2
    p22 = s.p22 - 2.0 * k2 * s.p12 + k2 * k2 * s.p11 + k2 * k2 * r_m2
    return KFState(s.t_s, s.x + k1 * y, s.v + k2 * y, p11, p12, p22)


def step(s: KFState, t_s: float, z_m: float, q: float, r_m2: float) -> KFState:
    """Process the measurement z (m) stamped t (s); a repeated or older stamp leaves s unchanged."""
    dt = t_s - s.t_s
    if not dt > 0.0 or not math.isfinite(z_m):
        return s
    return update(predict(s, dt, q), z_m, r_m2)._replace(t_s=t_s)


class VelocityKF:
    """Thin stateful wrapper over the scalar functions (what the loop holds)."""

    def __init__(self, q: float, r_m2: float, v_var_m2_s2: float = 1e-4) -> None:
        self.q, self.r, self.v_var = q, r_m2, v_var_m2_s2
        self.state: KFState | None = None

    def step(self, t_s: float, z_m: float) -> KFState:
        """Feed one sample; returns the new state."""
        if self.state is None:
            self.state = initial_state(t_s, z_m, self.r, self.v_var)
        else:
            self.state = step(self.state, t_s, z_m, self.q, self.r)
        return self.state

    def commanded(self, current_a: float) -> None:
        """The current of the newest answer (A): not used by this model."""


class FilterpyVelocityKF:
    """The same filter on ``filterpy.kalman.KalmanFilter`` (slow; the reference for tests)."""

    def __init__(self, q: float, r_m2: float, v_var_m2_s2: float = 1e-4) -> None:
        self.q, self.v_var = q, v_var_m2_s2
        self.kf = KalmanFilter(dim_x=2, dim_z=1)
        self.kf.H = np.array([[1.0, 0.0]])
        self.kf.R = np.array([[r_m2]])
        self.t_s: float | None = None

    def step(self, t_s: float, z_m: float) -> KFState:
        """Feed one sample; returns the state in the scalar filter's form."""
        kf = self.kf
        if self.t_s is None:
            kf.x = np.array([[z_m], [0.0]])
            kf.P = np.diag([kf.R[0, 0], self.v_var])
            self.t_s = t_s
        elif t_s - self.t_s > 0.0 and math.isfinite(z_m):
            T = t_s - self.t_s
            kf.F = np.array([[1.0, T], [0.0, 1.0]])
            kf.Q = self.q * np.array([[T**3 / 3.0, T * T / 2.0], [T * T / 2.0, T]])
            kf.predict()
            kf.update(z_m)
            self.t_s = t_s
        P = kf.P
        return KFState(self.t_s, float(kf.x[0, 0]), float(kf.x[1, 0]), P[0, 0], P[0, 1], P[1, 1])
