"""The identification sweep's loop linearised about steady sliding (docs/identification.md, "Why
some speeds stick-slip"): per reference speed and direction, the open-loop growth rate of the
sliding equilibrium and the closed loop's spectral radius (> 1: the loop cannot hold the speed).

    python bench/identification_loop_linear.py [--tuning FILE.toml] [--random N] [--rate-hz 1000]
                                               [--set identification.pid.k_p=1e5 ...]

Model: :mod:`valvebench.controller.linear`. Controller: the tuning's identify law (the [identification]
Kalman filter in steady state, PID with T_d and the lead faded in with the speed; the integrator
included). ``--rate-hz`` runs the same law at another loop rate; ``--set`` changes the tuning as
``valvebench simulate --set`` does. The two-pass sweep's feed-forward
(``[identification] friction_file``) is driven by the reference, so it does not enter the
linearised loop: with or without it the radii are the same. bench/loop_linear.py does the
same for the three laws the comparison runs.
"""

from __future__ import annotations

import argparse

from valvebench.controller.linear import open_loop_growth, plant_rows, sliding_radius
from valvebench.controller.tuning import load_tuning
from valvebench.daq.sim.params import load_params, random_friction

SPEEDS_MM_S = (0.5, 1, 1.3, 1.6, 2, 2.5, 3.2, 4, 5, 6.5, 8, 10, 12.5, 14, 16, 18, 20, 25, 32, 40)


def radius(tuning, row, v: float, t: float) -> float:
    """The identify law's spectral radius at speed v (m/s): T_d and the lead faded in."""
    law = tuning.identify.law
    fade = min(1.0, v / law.pid.d_speed_m_s) if law.pid.d_speed_m_s > 0 else 1.0
    return sliding_radius(row, v, law.pid, tuning.identify.estimator, t,
                          t_d=law.pid.T_d * fade, lead=law.lead_s * fade / t)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tuning")
    ap.add_argument("--random", type=int, help="random bench N (daq.sim.params.random_friction)")
    ap.add_argument("--rate-hz", type=float, default=None, help="loop rate (default: the tuning's)")
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                    help="tuning override, e.g. identification.pid.k_p=1e5 (repeatable)")
    args = ap.parse_args()
    tuning, params = load_tuning(args.tuning, overrides=args.set), load_params()
    if args.random is not None:
        params = random_friction(params, args.random)
    t = 1.0 / args.rate_hz if args.rate_hz else tuning.period_s
    print(f"# loop {1 / t:g} Hz; per speed (mm/s): open-loop growth rate (1/s), closed-loop "
          "spectral radius (> 1 unstable)")
    for name, row in plant_rows(params).items():
        cells = []
        for v in SPEEDS_MM_S:
            grow, r = open_loop_growth(row, v * 1e-3), radius(tuning, row, v * 1e-3, t)
            cells.append(f"{v:g}: {grow:+4.0f} {r:.3f}{'*' if r >= 1 else ''}")
        print(f"{name:9}", " | ".join(cells))


if __name__ == "__main__":
    main()
