"""The identification sweep's loop linearised about steady sliding (docs/identification.md, "Why
some speeds stick-slip"): per reference speed and direction, the open-loop growth rate of the
sliding equilibrium and the closed loop's spectral radius (> 1: the loop cannot hold the speed).

    python bench/identification_loop_linear.py [--tuning FILE.toml] [--random N] [--rate-hz 1000]

Model: m_m·v̇ = F_a − k_mk·x − F_f, LuGre linearised at v0 (ż = (v0·g'/g)·δv − (σ0·v0/g)·δz,
F_f = σ0·z + σ1·ż + σ2·v), F_a the first-order amplifier lag of the command, held over one period
and acting one period after the sample it answers. Controller: the tuning's identify law (the
[identification] Kalman filter in steady state, PID with T_d and the lead faded in with the
speed; the integrator included). ``--rate-hz`` runs the same law at another loop rate.
"""

from __future__ import annotations

import argparse
import math

import numpy as np
from scipy.linalg import expm, solve_discrete_are

from controller.tuning import load_tuning
from daq.sim.params import load_params, random_friction

SPEEDS_MM_S = (0.5, 1, 1.3, 1.6, 2, 2.5, 3.2, 4, 5, 6.5, 8, 10, 12.5, 14, 16, 18, 20, 25, 32, 40)


def plant(row, sigma0: float, sigma1: float, v0: float, m: float, k: float,
          lag: float) -> tuple[np.ndarray, np.ndarray]:
    """Continuous (A, B) in the state (x, v, z, F_a) about sliding at v0 > 0 (row magnitudes)."""
    fs, fc, vs, s2 = abs(row.fs_n), abs(row.fc_n), abs(row.vs_m_s), row.sigma2_n_s_m
    e = math.exp(-(v0 / vs) ** 2)
    g, dg = fc + (fs - fc) * e, -2.0 * v0 / vs**2 * (fs - fc) * e
    lam, cv = sigma0 * v0 / g, v0 * dg / g
    a = np.zeros((4, 4))
    a[0, 1] = 1.0
    a[1] = [-k / m, -(sigma1 * cv + s2) / m, -(sigma0 - sigma1 * lam) / m, 1.0 / m]
    a[2, 1:3] = cv, -lam
    a[3, 3] = -1.0 / lag
    return a, np.array([[0.0], [0.0], [0.0], [1.0 / lag]])


def discrete(a: np.ndarray, b: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
    n = len(a)
    e = expm(np.block([[a, b], [np.zeros((1, n + 1))]]) * t)
    return e[:n, :n], e[:n, n:]


def controller(tuning, v_ref: float, t: float):
    """The identify law as (Ac, Bc, Cc, Dc) from y = x_m to the command u_k = Cc·c_k + Dc·y_k,
    c_k = Ac·c_(k-1) + Bc·y_k; state c = (x̂, v̂, ∫e, previous PID output)."""
    law, est = tuning.identify.law, tuning.identify.estimator
    p = law.pid
    fade = min(1.0, v_ref / p.d_speed_m_s) if p.d_speed_m_s > 0 else 1.0
    t_d, beta = p.T_d * fade, law.lead_s * fade / t
    f = np.array([[1.0, t], [0.0, 1.0]])
    h = np.array([[1.0, 0.0]])
    q = est.q * np.array([[t**3 / 3, t**2 / 2], [t**2 / 2, t]])
    pp = solve_discrete_are(f.T, h.T, q, np.array([[est.r_m2]]))
    kg = pp @ h.T / (h @ pp @ h.T + est.r_m2)
    akf = (np.eye(2) - kg @ h) @ f
    ki = p.k_p / p.T_i if math.isfinite(p.T_i) else 0.0
    # u_pid = −k_p·x̂ − k_p·T_d·v̂ + (k_p/T_i)·I, I_k = I_(k-1) − T·x̂_k; u = (1 + β)·u_pid − β·u_pid,prev
    pid_row = np.array([-p.k_p, -p.k_p * t_d, ki, 0.0])
    ac, bc = np.zeros((4, 4)), np.zeros((4, 1))
    ac[:2, :2], bc[:2, 0] = akf, kg[:, 0]
    ac[2, :2], ac[2, 2], bc[2, 0] = -t * akf[0], 1.0, -t * kg[0, 0]
    ac[3] = pid_row
    cc = (1.0 + beta) * pid_row - beta * np.eye(4)[3]
    return ac, bc, cc[None, :], np.zeros((1, 1))


def spectral_radius(ad, bd, ctrl) -> float:
    ac, bc, cc, dc = ctrl
    n, nc = len(ad), len(ac)
    c = np.zeros((1, n))
    c[0, 0] = 1.0
    m = np.zeros((n + 1 + nc, n + 1 + nc))  # plant, command acting now (w), controller
    m[:n, :n], m[:n, n:n + 1] = ad, bd
    m[n, :n], m[n, n + 1:] = (cc @ bc @ c + dc @ c)[0], (cc @ ac)[0]
    m[n + 1:, :n], m[n + 1:, n + 1:] = bc @ c, ac
    return float(max(abs(np.linalg.eigvals(m))))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tuning")
    ap.add_argument("--random", type=int, help="random bench N (daq.sim.params.random_friction)")
    ap.add_argument("--rate-hz", type=float, default=None, help="loop rate (default: the tuning's)")
    args = ap.parse_args()
    tuning, params = load_tuning(args.tuning), load_params()
    if args.random is not None:
        params = random_friction(params, args.random)
    t = 1.0 / args.rate_hz if args.rate_hz else tuning.period_s
    ms, fr = params.main_stage, params.friction
    print(f"# loop {1 / t:g} Hz; per speed (mm/s): open-loop growth rate (1/s), closed-loop "
          "spectral radius (> 1 unstable)")
    for name, row in (("positive", fr.positive), ("negative", fr.negative)):
        cells = []
        for v in SPEEDS_MM_S:
            a, b = plant(row, fr.positive.sigma0_n_m, row.sigma1_n_s_m, v * 1e-3, ms.mass_kg,
                         ms.spring_n_m, params.actuator.lag_s)
            grow = max(np.linalg.eigvals(a[:3, :3]).real)
            r = spectral_radius(*discrete(a, b, t), controller(tuning, v * 1e-3, t))
            cells.append(f"{v:g}: {grow:+4.0f} {r:.3f}{'*' if r >= 1 else ''}")
        print(f"{name:9}", " | ".join(cells))


if __name__ == "__main__":
    main()
