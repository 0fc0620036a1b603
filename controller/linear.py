"""The control loop linearised about steady sliding: is a PID loop stable at speed v0?

Plant (main stage): m_m·v̇ = F_a − k_mk·x − F_f, LuGre linearised at v0 > 0
(ż = (v0·g'/g)·δv − (σ0·v0/g)·δz, F_f = σ0·z + σ1·ż + σ2·v), F_a the first-order amplifier
lag of the command, held over one period and acting one period after the sample it answers
(or ``delay`` after it: an amplifier applying on arrival, the bench config's
``command_latency_s``). State (x, v, z, F_a), deviations from sliding along the reference.

Controller: the steady-state constant-velocity Kalman filter on the position, then the PID of
:mod:`valvebench.controller.laws.pid` (T_d on v̂, the integrator included), optionally with the
identification law's lead on the command. The friction and preload feed-forward terms of the
feed-forward and adaptive laws are driven by the reference, so they do not enter the loop; the
adaptation is slow against the loop and is left out.

The closed loop's spectral radius < 1 means the sliding equilibrium at v0 is linearly stable;
> 1 means the loop cannot hold that speed (a stick-slip or chatter limit cycle follows).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy.linalg import expm, solve_discrete_are

from valvebench.controller.estimator import EstimatorParams
from valvebench.controller.laws.pid import PIDParams


class SlidingPlant(NamedTuple):
    """What the linearisation needs of a bench (SI; one friction row's magnitudes)."""

    fs: float  # static friction F_s (N)
    fc: float  # Coulomb friction F_c (N)
    vs: float  # Stribeck speed v_s (m/s)
    sigma0: float  # bristle stiffness (N/m)
    sigma1: float  # bristle damping (N·s/m)
    sigma2: float  # viscous friction (N·s/m)
    mass: float  # main spool mass (kg)
    spring: float  # centring spring (N/m)
    lag: float  # amplifier lag (s)


def plant_rows(params) -> dict[str, SlidingPlant]:
    """The two directions of a bench's parameters (:func:`valvebench.daq.sim.params.load_params`)."""
    fr, ms = params.friction, params.main_stage
    return {name: SlidingPlant(abs(r.fs_n), abs(r.fc_n), abs(r.vs_m_s), fr.positive.sigma0_n_m,
                               r.sigma1_n_s_m, r.sigma2_n_s_m, ms.mass_kg, ms.spring_n_m,
                               params.actuator.lag_s)
            for name, r in (("positive", fr.positive), ("negative", fr.negative))}


def continuous(p: SlidingPlant, v0: float) -> tuple[np.ndarray, np.ndarray]:
    """Continuous (A, B) in the state (x, v, z, F_a) about sliding at speed v0 > 0 (m/s)."""
    e = math.exp(-(v0 / p.vs) ** 2)
    g, dg = p.fc + (p.fs - p.fc) * e, -2.0 * v0 / p.vs**2 * (p.fs - p.fc) * e
    lam, cv = p.sigma0 * v0 / g, v0 * dg / g
    a = np.zeros((4, 4))
    a[0, 1] = 1.0
    a[1] = [-p.spring / p.mass, -(p.sigma1 * cv + p.sigma2) / p.mass,
            -(p.sigma0 - p.sigma1 * lam) / p.mass, 1.0 / p.mass]
    a[2, 1:3] = cv, -lam
    a[3, 3] = -1.0 / p.lag
    return a, np.array([[0.0], [0.0], [0.0], [1.0 / p.lag]])


def open_loop_growth(p: SlidingPlant, v0: float) -> float:
    """Largest real part (1/s) of the spool's own dynamics at v0: > 0 on the Stribeck slope."""
    a, _ = continuous(p, v0)
    return float(max(np.linalg.eigvals(a[:3, :3]).real))


def discretise(a: np.ndarray, b: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation over one period t (s)."""
    n = len(a)
    e = expm(np.block([[a, b], [np.zeros((1, n + 1))]]) * t)
    return e[:n, :n], e[:n, n:]


def pid_controller(pid: PIDParams, est: EstimatorParams, t: float, *, t_d: float | None = None,
                   lead: float = 0.0):
    """The PID on the steady-state Kalman filter as (Ac, Bc, Cc, Dc) from y = x_m to the command
    u_k = Cc·c_k + Dc·y_k, c_k = Ac·c_(k−1) + Bc·y_k; state c = (x̂, v̂, ∫e, previous PID output).

    ``t_d`` overrides pid.T_d (a speed fade); ``lead`` is β of u = (1 + β)·u_pid − β·u_pid,prev.
    """
    f = np.array([[1.0, t], [0.0, 1.0]])
    h = np.array([[1.0, 0.0]])
    q = est.q * np.array([[t**3 / 3, t**2 / 2], [t**2 / 2, t]])
    pp = solve_discrete_are(f.T, h.T, q, np.array([[est.r_m2]]))
    kg = pp @ h.T / (h @ pp @ h.T + est.r_m2)
    akf = (np.eye(2) - kg @ h) @ f
    ki = pid.k_p / pid.T_i if math.isfinite(pid.T_i) else 0.0
    td = pid.T_d if t_d is None else t_d
    # u_pid = −k_p·x̂ − k_p·T_d·v̂ + (k_p/T_i)·I, I_k = I_(k−1) − T·x̂_k
    pid_row = np.array([-pid.k_p, -pid.k_p * td, ki, 0.0])
    ac, bc = np.zeros((4, 4)), np.zeros((4, 1))
    ac[:2, :2], bc[:2, 0] = akf, kg[:, 0]
    if ki:  # without an integrator its state stays 0 (not a spurious eigenvalue 1)
        ac[2, :2], ac[2, 2], bc[2, 0] = -t * akf[0], 1.0, -t * kg[0, 0]
    ac[3] = pid_row
    cc = (1.0 + lead) * pid_row - lead * np.eye(4)[3]
    return ac, bc, cc[None, :], np.zeros((1, 1))


def spectral_radius(a: np.ndarray, b: np.ndarray, ctrl) -> float:
    """Spectral radius of the plant with its command in flight (a, b of :func:`augmented`)
    in closed loop with ``ctrl``, which answers the sample of x."""
    ac, bc, cc, dc = ctrl
    n, nc = len(a), len(ac)
    c = np.eye(1, n)
    m = np.zeros((n + nc, n + nc))  # plant and command in flight, controller
    m[:n, :n], m[:n, n:] = a + b @ (cc @ bc + dc) @ c, b @ cc @ ac
    m[n:, :n], m[n:, n:] = bc @ c, ac
    return float(max(abs(np.linalg.eigvals(m))))


def sliding_radius(p: SlidingPlant, v0: float, pid: PIDParams, est: EstimatorParams,
                   t: float, delay: float | None = None, **kw) -> float:
    """Closed-loop spectral radius of ``pid`` on ``p`` sliding at v0 (m/s), period t (s), the
    command acting ``delay`` (s) after its sample (None: one period)."""
    return spectral_radius(*augmented(p, v0, t, delay), pid_controller(pid, est, t, **kw))


def ekf_pid_radius(plant: SlidingPlant, model: SlidingPlant, v0: float, pid: PIDParams,
                   est: EstimatorParams, t: float, delay: float | None = None) -> float:
    """Closed-loop spectral radius on ``plant`` of ``pid`` on the spool's EKF
    (:mod:`valvebench.controller.spool_ekf`), linearised: the steady-state Kalman filter of
    ``model``'s (x, v, z, F_a, w) with the unmodelled force d, noises q_v on v and q_d on d
    from ``est.spool``; sliding at v0 (m/s), period t (s), the command acting ``delay`` (s)
    after its sample (None: one period), on the bench and in the filter alike."""
    if est.spool is None:
        raise ValueError("ekf_pid_radius needs the EKF's parameters (EstimatorParams.spool)")
    a, b = augmented(model, v0, t, delay)
    a_c, _ = continuous(model, v0)
    _, b_d = discretise(a_c, np.eye(4, 1, -1) / model.mass, t)  # d acts as a force on v
    am = np.block([[a, np.vstack([b_d, [[0.0]]])], [np.zeros((1, 5)), np.ones((1, 1))]])
    bm = np.vstack([b, [[0.0]]])
    noise = np.diag([0.0, est.spool.q_v, 0.0, 0.0, 0.0, est.spool.q_d]) * t
    c = np.eye(1, 6)
    pe = solve_discrete_are(am.T, c.T, noise, np.array([[est.r_m2]]))
    gain = pe @ c.T / (pe[0, 0] + est.r_m2)
    ki = pid.k_p / pid.T_i if math.isfinite(pid.T_i) else 0.0
    k = np.zeros((1, 6))
    k[0, :2] = pid.k_p, pid.k_p * pid.T_d  # u = −k·ŝ + ki·I, I_k = I_(k−1) − T·x̂_k
    at, bt = augmented(plant, v0, t, delay)
    eye = np.eye(6)
    ct = np.eye(1, 5)
    m = np.zeros((12, 12))  # plant (5), estimate (6), ∫x̂ (1)
    m[:5, :5], m[:5, 5:11], m[:5, 11:] = at, -bt @ k, bt * ki
    m[5:11, :5] = gain @ ct @ at
    m[5:11, 5:11] = (eye - gain @ c) @ (am - bm @ k) - gain @ ct @ bt @ k
    m[5:11, 11:] = (eye - gain @ c) @ bm * ki + gain @ ct @ bt * ki
    m[11, 5:11] = -t * m[5, 5:11]
    m[11, :5] = -t * m[5, :5]
    m[11, 11] = 1.0 - t * m[5, 11]
    if not ki:  # without an integrator its state stays 0 (not a spurious eigenvalue 1)
        m = m[:11, :11]
    return float(max(abs(np.linalg.eigvals(m))))


def augmented(p: SlidingPlant, v0: float, t: float,
              delay: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of the state (x, v, z, F_a, w) over one period t (s), w the command in flight:
    it drives the plant until ``delay`` (s) after the sample (None: the whole period), the new
    command for the rest of the period."""
    a_c, b_c = continuous(p, v0)
    held = t if delay is None else delay
    a_held, b_held = discretise(a_c, b_c, held)
    a_rest, b_rest = discretise(a_c, b_c, t - held)
    a = np.zeros((5, 5))
    a[:4, :4], a[:4, 4] = a_rest @ a_held, (a_rest @ b_held)[:, 0]
    b = np.zeros((5, 1))
    b[:4], b[4, 0] = b_rest, 1.0
    return a, b


class StateWeights(NamedTuple):
    """LQR weights on δx² (1/m²), (∫δx dt)² (1/(m·s)²), δu² (1/N²); the observer's
    acceleration noise (m²/s³) and measurement variance (m²)."""

    q_x: float = 1.0
    q_i: float = 100.0
    r_u: float = 1e-12
    q_m2_s3: float = 0.1
    r_m2: float = 1.1e-12


def state_feedback(model: SlidingPlant, v0: float, t: float,
                   w: StateWeights) -> tuple[np.ndarray, np.ndarray]:
    """(LQR gain K on (x, v, z, F_a, w, ∫x), current-estimator gain L) of the observer-based
    state feedback designed on ``model`` at speed v0 (m/s), period t (s)."""
    a, b = augmented(model, v0, t)
    ai = np.block([[a, np.zeros((5, 1))], [t * np.eye(1, 5), np.ones((1, 1))]])
    bi = np.vstack([b, [[0.0]]])
    q = np.diag([w.q_x, 0, 0, 0, 0, w.q_i])
    pk = solve_discrete_are(ai, bi, q, np.array([[w.r_u]]))
    k = np.linalg.solve(bi.T @ pk @ bi + w.r_u, bi.T @ pk @ ai)
    noise = np.zeros((5, 5))
    noise[:2, :2] = w.q_m2_s3 * np.array([[t**3 / 3, t**2 / 2], [t**2 / 2, t]])
    c = np.eye(1, 5)
    pe = solve_discrete_are(a.T, c.T, noise, np.array([[w.r_m2]]))
    return k, pe @ c.T / (pe[0, 0] + w.r_m2)


def state_feedback_radius(plant: SlidingPlant, model: SlidingPlant, v0: float, t: float,
                          w: StateWeights) -> float:
    """Closed-loop spectral radius on ``plant`` of the state feedback designed on ``model``
    (the observer predicts with the model's A, corrects with the measured position)."""
    a, b = augmented(model, v0, t)
    k, gain = state_feedback(model, v0, t, w)
    at, bt = augmented(plant, v0, t)
    kx, ki = k[:, :5], k[:, 5:]
    c, eye = np.eye(1, 5), np.eye(5)
    m = np.zeros((11, 11))  # plant (5), estimate (5), ∫x̂ (1); u = −kx·ŝ − ki·I
    m[:5, :5], m[:5, 5:10], m[:5, 10:] = at, -bt @ kx, -bt @ ki
    m[5:10, :5] = gain @ c @ at
    m[5:10, 5:10] = (eye - gain @ c) @ (a - b @ kx) - gain @ c @ bt @ kx
    m[5:10, 10:] = -(eye - gain @ c) @ b @ ki - gain @ c @ bt @ ki
    m[10, 5], m[10, 10] = t, 1.0
    return float(max(abs(np.linalg.eigvals(m))))
