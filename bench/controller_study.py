"""The controller comparison over seeds and benches (offline, through the daq's frame and
command path), as ``valvebench simulate`` runs it, one table per bench scenario.

    python bench/controller_study.py [--seeds 12] [--first-seed 0] [--duration 40]
                                     [--scenarios nominal drift …] [--laws adaptive …]
                                     [--tuning FILE.toml] [--friction FILE.toml]
                                     [--set SECTION.KEY=VALUE …]
                                     [--loop-rate-hz 4000] [--command-latency-s 0.3e-3]

Drift: bench F_s, F_c +30 % over 10..15 s, adaptive estimates start 30 % low, feed-forward
keeps the identified values. ±30 %: every friction parameter but v_s scaled.
Under each table: every law's dead-zone lag over the passages after the settling window
(median passage and worst: issue #14's lag target), and on the drift and ±30 % benches the
feed-forward's worst max |e| over the adaptive law's (issue #14: at least 1.5).
Without ``--tuning`` the two-stage bench runs the stiff tuning
(``controller.choices.default_tuning``), and with a tuning on the spool's EKF the
constant-velocity filter (``controller.setup.make_loop``): the EKF predicts the main stage's
force, not a pressure loop's.
``--loop-rate-hz`` samples and controls at another rate than the bench config's 1 kHz (the bench
integrating at 10x it), the gains unchanged: what the loop delay costs (docs/controller-tuning.md
section 9). ``--command-latency-s`` has the amplifier apply each command that long after its
sample instead of at the next cycle boundary (the bench config's ``command_latency_s``; the
controller's lead and EKF follow it: section 22).
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

from valvebench.analysis.comparison import format_table, lags_after
from valvebench.controller.cli import add_tuning_arguments
from valvebench.controller.compare import Scenario, compare
from valvebench.controller.choices import LAWS, default_tuning

SCENARIOS = {
    "nominal": {},
    "drift": {"drift": (1.3, 10.0, 15.0), "start_scale": 0.7},
    "minus30": {"friction_scale": 0.7},
    "plus30": {"friction_scale": 1.3},
    "two_stage": {"fidelity": "two_stage"},
}
#: the benches where the fixed feed-forward's friction is 30 % off (issue #14: adaptive ≥ 1.5× better)
MISMATCHED = ("drift", "minus30", "plus30")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=12, help="how many seeds")
    ap.add_argument("--first-seed", type=int, default=0, help="seeds FIRST..FIRST+N-1 (hold-out)")
    ap.add_argument("--laws", nargs="+", default=list(LAWS), choices=LAWS)
    add_tuning_arguments(ap)  # --tuning, --friction, --set, as `valvebench simulate`
    ap.add_argument("--duration", type=float, default=40.0)
    ap.add_argument("--scenarios", nargs="+", default=list(SCENARIOS), choices=SCENARIOS)
    ap.add_argument("--loop-rate-hz", type=float, help="sample and control rate (default: 1 kHz)")
    ap.add_argument("--command-latency-s", type=float,
                    help="sample → amplifier applying its answer (s; default: one period)")
    args = ap.parse_args()
    print(f"# machine: {platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}; seeds {args.first_seed}..{args.first_seed + args.seeds - 1}"
          f" x {args.duration:g} s, paper sine "
          f"with random phase, {args.loop_rate_hz or 1000:g} Hz loop, 1 µm LVDT noise"
          + (f", command applied {args.command_latency_s * 1e3:g} ms after its sample"
             if args.command_latency_s else "")
          + "".join(f", --set {a}" for a in args.set))
    for name in args.scenarios:
        t0 = time.perf_counter()
        seeds = tuple(range(args.first_seed, args.first_seed + args.seeds))
        fidelity = SCENARIOS[name].get("fidelity", "main_stage")
        note = f", tuning {args.tuning or default_tuning(fidelity)}"
        sc = Scenario(laws=tuple(args.laws), seeds=seeds, duration_s=args.duration,
                      tuning=args.tuning, tuning_set=tuple(args.set), friction=args.friction,
                      loop_rate_hz=args.loop_rate_hz, command_latency_s=args.command_latency_s,
                      **SCENARIOS[name])
        result = compare(sc)
        print(f"\n## {name} ({time.perf_counter() - t0:.0f} s{note})")
        print(format_table(result))
        for law, r in result.items():
            if r["runs"]:  # a law whose every run tripped: the table says so
                print(settled_lags(law, r, sc.options.settle_s))
        if name in MISMATCHED and all(result.get(law, {}).get("runs")
                                      for law in ("feedforward", "adaptive")):
            ratio = result["feedforward"]["error_max_abs_m"] / result["adaptive"]["error_max_abs_m"]
            print(f"feed-forward / adaptive worst max|e| = {ratio:.2f} (issue #14: >= 1.5)")


def settled_lags(law: str, r: dict, settle_s: float) -> str:
    """The law's dead-zone lags after the settling window (issue #14's target): the median
    passage and the worst, over every seed's passages."""
    lags = [lag for run in r["runs"] for lag in lags_after(run, settle_s)]
    if not lags:
        return f"{law}: no dead-zone passage after {settle_s:g} s"
    return (f"{law}: dead-zone lag after {settle_s:g} s: median passage "
            f"{statistics.median(lags) * 1e3:.2f} ms, worst {max(lags) * 1e3:.2f} ms "
            f"({len(lags)} passages)")


if __name__ == "__main__":
    main()
