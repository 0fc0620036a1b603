"""The three laws' loops linearised about steady sliding (controller.linear): per law, direction
and reference speed, the closed loop's spectral radius (> 1: the loop cannot slide smoothly at
that speed, it stick-slips or chatters).

``--state-feedback`` adds the observer-based state feedback of docs/controller-tuning.md
section 12 (controller.linear.state_feedback: LQR + Kalman on the spool, bristle, amplifier and
command-in-flight model, designed per speed on the packaged, unscaled bench and run on the
scaled one): a linear bound, not a law the controller has.

    python bench/loop_linear.py [--tuning FILE.toml] [--set SECTION.KEY=VALUE …]
                                [--friction-scale 0.7] [--rate-hz 2000] [--state-feedback]
                                [--command-latency-s 0.3e-3]

``--command-latency-s``: the command acts that long after its sample instead of one period
(an amplifier applying on arrival, the bench config's ``command_latency_s``); the PID loops only.

The feed-forward and adaptive laws' friction and preload terms are driven by the reference and
do not enter the linearised loop, so each law's radius is that of its PID ([pid],
[feedforward.pid], [adaptive.pid]) on the Kalman filter: the constant-velocity one, or with
``[estimator] model = "lugre"`` the spool's EKF (controller.linear.ekf_pid_radius, its model the
packaged, unscaled bench). The paper sine slides at up to
2.36 mm/s; a slip runs through the faster speeds of the Stribeck slope (up to ~20 mm/s), so a
loop that is stable there too does not let a perturbation grow into a slip.
"""

from __future__ import annotations

import argparse

from valvebench.controller.choices import LAWS
from valvebench.controller.cli import add_tuning_arguments, tuning_from
from valvebench.controller.linear import (StateWeights, ekf_pid_radius, open_loop_growth,
                                          plant_rows, sliding_radius, state_feedback_radius)
from valvebench.controller.tuning import Tuning
from valvebench.daq.sim.params import load_params, scaled_friction

SPEEDS_MM_S = (0.5, 1, 1.6, 2.36, 3.2, 5, 8, 12.5, 20)


def law_pid(tuning: Tuning, law: str):
    return {"pid": tuning.pid, "feedforward": tuning.feedforward.pid,
            "adaptive": tuning.adaptive.pid}[law]


def print_row(label: str, radii: list[float]) -> None:
    """One table line: the radius per speed of SPEEDS_MM_S, * where unstable."""
    print(f"{label:<22}", " ".join(f"{v:>5g}:{r:.3f}{'*' if r >= 1 else ' '}"
                                   for v, r in zip(SPEEDS_MM_S, radii)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_tuning_arguments(ap)
    ap.add_argument("--friction-scale", type=float, default=1.0, help="bench friction x this")
    ap.add_argument("--rate-hz", type=float, help="loop rate (default: the tuning's)")
    ap.add_argument("--command-latency-s", type=float,
                    help="sample → command acting (s; default: one period)")
    ap.add_argument("--state-feedback", action="store_true",
                    help="also the observer-based state feedback (designed on the unscaled bench)")
    args = ap.parse_args()
    tuning = tuning_from(args)
    params = nominal = load_params()
    f = args.friction_scale
    if f != 1.0:
        params = scaled_friction(params, fs=f, fc=f, sigma0=f, sigma1=f, sigma2=f)
    t = 1.0 / args.rate_hz if args.rate_hz else tuning.period_s
    rows, design = plant_rows(params), plant_rows(nominal)
    est = tuning.estimator
    delay = args.command_latency_s or None
    print(f"# loop {1 / t:g} Hz, command acting {(delay or t) * 1e3:g} ms after its sample, "
          f"bench friction x{f:g}, "
          f"{'spool EKF' if est.spool else 'constant-velocity filter'}; spectral radius per "
          "speed (mm/s), * unstable; open-loop growth rate of the spool's sliding (1/s) in the "
          "first lines")
    for name, row in rows.items():
        print(f"{'growth ' + name:<22}", " ".join(f"{v:>5g}:{open_loop_growth(row, v * 1e-3):+5.0f}"
                                                 for v in SPEEDS_MM_S))
    for law in LAWS:
        if law == "adaptive" and tuning.adaptive.pid is None:
            print(f"{law:<12} feedback = \"paper\": not a PID, not linearised here")
            continue
        pid = law_pid(tuning, law)
        for name, row in rows.items():
            cells = [ekf_pid_radius(row, design[name], v * 1e-3, pid, est, t, delay)
                     if est.spool else sliding_radius(row, v * 1e-3, pid, est, t, delay)
                     for v in SPEEDS_MM_S]
            print_row(f"{law} {name}", cells)
    if args.state_feedback:
        for name, row in rows.items():
            cells = [state_feedback_radius(row, design[name], v * 1e-3, t, StateWeights())
                     for v in SPEEDS_MM_S]
            print_row(f"state fb {name}", cells)


if __name__ == "__main__":
    main()
