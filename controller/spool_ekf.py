"""Extended Kalman filter of the main spool: x̂, v̂ from the LVDT *and* the commanded force.

The constant-velocity filter (``estimator``) knows nothing of the force, so its v̂ lags and
carries the LVDT noise into the loop (docs/controller-tuning.md section 15). This filter
predicts with the spool's own model, state s = [x, v, z, d] (m, m/s, m, N):

- ẋ = v
- ż = v − |v|·z/g(v)                                  (LuGre bristle, g(v) of the friction file)
- m·v̇ = F_a − k·x − F_mk0·sign(x) − (σ0·z + σ1·ż + σ2·v) + d
- ḋ = w_d, E[w_d²] = q_d                              (force the model lacks, a random walk)

and white acceleration noise q_v on v. F_a is the actuator force: the force commanded two
samples before the one being filtered, held over the period (the bench latches a command at
the next cycle boundary) through the actuator's first-order lag τ, integrated exactly.
Inside the centre band |x̂| < ``centre_band_m`` the preload is set-valued (the spring's centre
can hold the spool), which this model does not resolve: there the filter is the
constant-velocity one (no force, acceleration noise ``q_centre``), and z and d are held. Driven
by that filter's noisy v̂ the bristle would drift by microns over a crossing (|v̂| rectified by
the |v|·z/g term), and 0.5 µm of z is 1.5 N of friction at the exit: the spool slipped. At the
exit z is set from the forces on the spool (:func:`release`).

Mean: RK4 over ``substeps`` substeps (the spool–bristle mode is at ~3.5·10³ rad/s with the
paper's friction, ~0.4 per 0.125 ms substep). The bristle's own rate |v|/g(v) grows with the
speed (3·10⁴ /s at 1 m/s, where a stiff loop saturated on a 3 mm step takes the spool): a
substep is split so that each part stays within 0.5 of it, else RK4 diverged to NaN there.
Covariance: per substep P ← Φ·P·Φᵀ + Q·h with Φ the 4th-order Taylor series of exp(A·h), A the
Jacobian at the substep's start. Update: the LVDT position, variance R, Joseph form. The
kernels are compiled by numba (cached beside this file, 12 s the first time, 0.35 s from the
cache); a sample costs ~21 µs on this 2-core VM idle (~55 under load), against the
constant-velocity filter's ~4 µs (docs/controller-tuning.md section 16).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from valvebench.controller.actuator import MainStageMap, applied_force
from valvebench.controller.estimator import KFState
from valvebench.controller.laws.common import ModelParams
from valvebench.controller.laws.friction import Friction

# parameter vector: friction rows (magnitudes), mechanics, noise, structure
FS_P, FC_P, VS_P, FS_N, FC_N, VS_N, S0, S1, S2 = range(9)
MASS, KSPR, PRELOAD, LAG, QV, QD, QC, BAND, R, NSUB = range(9, 19)
N_PARAMS = 19
X, V, Z, D = range(4)
EXIT_FORCE_N = 0.2  # N: the friction's uncertainty at the centre band's exit (release)
BRISTLE_STEP = 0.5  # |v|/g(v)·h of one RK4 step at most (predict)
MAX_SPLIT = 256  # parts of one substep at most: |v| up to ~40 m/s with the paper's friction


class SpoolModel(NamedTuple):
    """What the filter adds to the constant-velocity one (SI)."""

    mech: ModelParams  # mass, centring spring and its preload
    friction: Friction  # LuGre parameters (σ0, σ1, σ2 of the positive row are used for both)
    lag_s: float  # actuator force lag τ (s)
    q_v: float  # acceleration noise on v outside the centre band (m²/s³)
    q_d: float  # random-walk intensity of the unmodelled force d (N²/s)
    centre_band_m: float  # |x̂| below this: constant-velocity model (m)
    substeps: int  # RK4 substeps per sample


def parameter_vector(model: SpoolModel, q_centre: float, r_m2: float) -> np.ndarray:
    """The kernels' flat parameter vector; q_centre (m²/s³) and R (m²) are the
    constant-velocity filter's."""
    pos, neg, mech = model.friction.positive, model.friction.negative, model.mech
    p = np.zeros(N_PARAMS)
    p[FS_P:VS_P + 1] = pos.F_s, pos.F_c, pos.v_s
    p[FS_N:VS_N + 1] = neg.F_s, neg.F_c, neg.v_s
    p[S0:S2 + 1] = pos.sigma0, pos.sigma1, pos.sigma2
    p[MASS:PRELOAD + 1] = mech.m_m, mech.k_mk, mech.F_mk0
    p[LAG:NSUB + 1] = (model.lag_s, model.q_v, model.q_d, q_centre, model.centre_band_m,
                       r_m2, model.substeps)
    return p


@njit(cache=True)
def _g_dg(p: np.ndarray, v: float) -> tuple[float, float]:
    """g(v) (m) and dg/dv (s) of the row for the sign of v."""
    k = FS_P if v >= 0.0 else FS_N
    fs, fc, vs = p[k], p[k + 1], p[k + 2]
    e = math.exp(-(v / vs) ** 2)
    return (fc + (fs - fc) * e) / p[S0], (fs - fc) * e * (-2.0 * v / (vs * vs)) / p[S0]


@njit(cache=True)
def _rates(p: np.ndarray, s: np.ndarray, f_a: float, centre: bool) -> np.ndarray:
    """ds/dt at state s with actuator force f_a (N)."""
    v, z = s[V], s[Z]
    out = np.zeros(4)
    out[X] = v
    if centre:
        return out
    g, _ = _g_dg(p, v)
    zd = v - abs(v) * z / g
    pre = p[PRELOAD] * (1.0 if s[X] > 0.0 else -1.0)
    out[V] = (f_a - p[KSPR] * s[X] - pre - p[S0] * z - p[S1] * zd - p[S2] * v + s[D]) / p[MASS]
    out[Z] = zd
    return out


@njit(cache=True)
def _jacobian(p: np.ndarray, s: np.ndarray, centre: bool) -> np.ndarray:
    """∂(ds/dt)/∂s at s (the preload's sign has no derivative away from x = 0)."""
    a = np.zeros((4, 4))
    a[X, V] = 1.0
    if centre:
        return a
    v, z = s[V], s[Z]
    g, dg = _g_dg(p, v)
    sgn = 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)
    dzd_dv = 1.0 - z * (sgn / g - abs(v) * dg / (g * g))
    dzd_dz = -abs(v) / g
    m = p[MASS]
    a[V, X] = -p[KSPR] / m
    a[V, V] = -(p[S1] * dzd_dv + p[S2]) / m
    a[V, Z] = -(p[S0] + p[S1] * dzd_dz) / m
    a[V, D] = 1.0 / m
    a[Z, V], a[Z, Z] = dzd_dv, dzd_dz
    return a


@njit(cache=True)
def _transition(a: np.ndarray, h: float) -> np.ndarray:
    """exp(A·h) by its Taylor series to 4th order."""
    ah = a * h
    phi = np.eye(4)
    term = np.eye(4)
    for n in range(1, 5):
        term = term @ ah / n
        phi = phi + term
    return phi


@njit(cache=True)
def predict(p: np.ndarray, s: np.ndarray, cov: np.ndarray, dt: float, f0: float,
            u: float, centre: bool) -> float:
    """Propagate s and cov in place over dt (s), the actuator force going from f0 toward the
    held command u (N), with the centre band's model if ``centre``; returns the actuator force
    at the end (N)."""
    n = int(p[NSUB])
    h_nominal = dt / n
    qc = np.zeros((4, 4))
    qc[V, V] = p[QC] if centre else p[QV]
    qc[D, D] = p[QD]
    nominal = _decays(p[LAG], h_nominal)
    f = f0
    for _ in range(n):
        split = 1 if centre else _split(p, s[V], h_nominal)
        h = h_nominal / split
        half, full = nominal if split == 1 else _decays(p[LAG], h)
        for _ in range(split):
            f = _substep(p, s, cov, qc, h, f, u, half, full, centre)
    return f


@njit(cache=True)
def _decays(lag_s: float, h: float) -> tuple[float, float]:
    """The actuator lag's decay over h/2 and over h (s); 0 without a lag."""
    if lag_s <= 0.0:
        return 0.0, 0.0
    return math.exp(-0.5 * h / lag_s), math.exp(-h / lag_s)


@njit(cache=True)
def _split(p: np.ndarray, v: float, h: float) -> int:
    """Parts of a substep h (s) that keep the bristle's rate |v|/g(v) times each part within
    ``BRISTLE_STEP`` (RK4 and the 4th-order transition are stable to 2.8): more than one only
    above ~0.16 m/s with the paper's friction, as when a stiff loop saturates on a step."""
    g, _ = _g_dg(p, v)
    parts = abs(v) / g * h / BRISTLE_STEP
    if not parts < MAX_SPLIT:  # also a non-finite v: one part, the state is lost anyway
        return MAX_SPLIT if math.isfinite(parts) else 1
    return max(1, int(math.ceil(parts)))


@njit(cache=True)
def _substep(p: np.ndarray, s: np.ndarray, cov: np.ndarray, qc: np.ndarray, h: float,
             f: float, u: float, half: float, full: float, centre: bool) -> float:
    """One RK4 step of s and one of cov over h (s), in place, the actuator force decaying from
    f toward u by ``half`` at mid-step and ``full`` at its end; that end force (N)."""
    f_mid = u + (f - u) * half
    f_end = u + (f - u) * full
    phi = _transition(_jacobian(p, s, centre), h)
    cov[:, :] = phi @ cov @ phi.T + qc * h
    k1 = _rates(p, s, f, centre)
    k2 = _rates(p, s + 0.5 * h * k1, f_mid, centre)
    k3 = _rates(p, s + 0.5 * h * k2, f_mid, centre)
    k4 = _rates(p, s + h * k3, f_end, centre)
    s += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return f_end


def release(p: np.ndarray, s: np.ndarray, cov: np.ndarray, f_a: float) -> None:
    """Leaving the centre band, in place. The spool bounces on the preload and rests there, its
    bristle moving with it: held at its entry value, z was ~1.3 N off at the exit of a governed
    crossing, and the first prediction stopped the sliding spool. So z is set to the value whose
    friction balances the forces on the spool (its inertia is ~0.1 N against ~140 N of
    friction), uncertain by ``EXIT_FORCE_N``/σ0 and uncorrelated with the rest. A spool faster
    than the Stribeck speed, or whose balance is beyond LuGre's |z| < F_s/σ0, passes the centre
    in a slip, not from a rest: z is kept."""
    x, v, d = s[X], s[V], s[D]
    if abs(v) >= p[VS_P if v >= 0.0 else VS_N]:
        return
    g, _ = _g_dg(p, v)
    net = f_a - p[KSPR] * x - p[PRELOAD] * (1.0 if x > 0.0 else -1.0) + d
    z = (net - (p[S1] + p[S2]) * v) / (p[S0] - p[S1] * abs(v) / g)
    if abs(z) >= (p[FS_P] if z > 0.0 else p[FS_N]) / p[S0]:
        return
    s[Z] = z
    cov[Z, :] = cov[:, Z] = 0.0
    cov[Z, Z] = (EXIT_FORCE_N / p[S0]) ** 2


@njit(cache=True)
def update(p: np.ndarray, s: np.ndarray, cov: np.ndarray, z_m: float) -> None:
    """Measurement update with the LVDT position z (m), in place (Joseph form)."""
    r = p[R]
    k = cov[:, X] / (cov[X, X] + r)
    s += k * (z_m - s[X])
    ikh = np.eye(4)
    ikh[:, X] -= k
    cov[:, :] = ikh @ cov @ ikh.T + r * np.outer(k, k)


def _compile(p: np.ndarray) -> None:
    """Run the kernels once on scratch state: numba compiles (or loads its cache) here, when
    the loop is built, not at the first sample, which a daq's watchdog would see as late."""
    s, cov = np.zeros(4), np.eye(4) * 1e-12
    predict(p, s, cov, 1e-3, 0.0, 0.0, False)
    update(p, s, cov, 0.0)


class SpoolEKF:
    """The filter between samples: :meth:`step` takes one LVDT sample, as
    :class:`~valvebench.controller.estimator.VelocityKF` does, :meth:`commanded` the current
    of each answer, which ``actuator`` (the main-stage map) turns into its force. The answer to
    a sample drives the valve from ``command_delay_s`` after it (s; None: from the next sample
    on, the bench's default one-period delay) until the next answer does."""

    def __init__(self, model: SpoolModel, q_centre: float, r_m2: float, actuator: MainStageMap,
                 v_var_m2_s2: float = 1e-6, command_delay_s: float | None = None) -> None:
        self.p, self.v_var = parameter_vector(model, q_centre, r_m2), v_var_m2_s2
        self.actuator = actuator
        self.command_delay_s = command_delay_s
        self.s = np.zeros(4)
        self.cov = np.zeros((4, 4))
        self.t_s: float | None = None
        self.f_a = 0.0  # actuator force at t_s (N)
        self._queue = [0.0, 0.0]  # commands answered one and two samples ago (N)
        self._centre = False  # the last prediction was the centre band's
        _compile(self.p)

    def step(self, t_s: float, z_m: float) -> KFState:
        """Process the LVDT sample z (m) stamped t (s); a repeated or older stamp, or a
        non-finite z, leaves the state unchanged."""
        if self.t_s is None:
            self.t_s = t_s
            self.s[:] = (z_m, 0.0, 0.0, 0.0)
            self.cov[:, :] = np.diag(np.array([self.p[R], self.v_var, 1e-10, 1e2]))
        elif t_s > self.t_s and math.isfinite(z_m):
            centre = abs(self.s[X]) < self.p[BAND]
            if self._centre and not centre:
                release(self.p, self.s, self.cov, self.f_a)
            self._centre = centre
            self._predict(t_s - self.t_s, centre)
            update(self.p, self.s, self.cov, z_m)
            self.t_s = t_s
        c = self.cov
        return KFState(self.t_s, float(self.s[X]), float(self.s[V]), float(c[X, X]),
                       float(c[X, V]), float(c[V, V]))

    def _predict(self, dt: float, centre: bool) -> None:
        """Over dt (s) since the last sample: the older answer in flight, then the newest from
        ``command_delay_s`` after that sample on (one period when None)."""
        older, newest, held = self._queue[1], self._queue[0], self.command_delay_s
        if held is None or held >= dt:
            self.f_a = predict(self.p, self.s, self.cov, dt, self.f_a, older, centre)
            return
        self.f_a = predict(self.p, self.s, self.cov, held, self.f_a, older, centre)
        self.f_a = predict(self.p, self.s, self.cov, dt - held, self.f_a, newest, centre)

    def commanded(self, current_a: float) -> None:
        """The current (A) of the command answering the newest sample."""
        self._queue = [applied_force(current_a, self.actuator), self._queue[0]]
