"""Compare the three control laws on the simulated bench over seeds (offline, no zenoh).

    python3 bench/controller_study.py [--seeds 6] [--duration 40] [--jobs 2] [--scenarios ...]

Per (law, scenario, seed): the paper sine with a phase drawn from the seed, 1 kHz, one-sample
delay, the packaged tuning (controller/tuning.toml). Prints the true error band after the first
2 s (min/max over seeds, RMS, 1st/99th percentiles, the worst seed) and the measured band.

Scenarios: nominal; off30 (the laws' friction parameters 30 % low: the feed-forward's fixed
model and the adaptive law's start values, bench nominal); drift (bench F_s, F_c ramp +30 %
over 10..15 s; feed-forward with the nominal identified values, adaptive starting 30 % low);
minus30 / plus30 (bench friction ×0.7 / ×1.3, laws nominal); two_stage (the full two-stage
bench through the pressure-loop actuator map).
"""

from __future__ import annotations

import argparse
import math
import platform
import random
import sys
import time
from multiprocessing import Pool
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from controller import offline  # noqa: E402
from controller.actuator import MapState, main_stage_current, two_stage_current  # noqa: E402
from controller.laws import adaptive  # noqa: E402
from controller.profiles import paper_sine  # noqa: E402
from controller.tuning import Tuning, load_tuning, make_law  # noqa: E402
from daq.sim.params import BenchParams, load_params, scaled_friction, with_drift  # noqa: E402
from daq.sim.plant import make_plant  # noqa: E402

LAWS = ("pid", "feedforward", "adaptive")
SCENARIOS = ("nominal", "off30", "drift", "minus30", "plus30", "two_stage")


def scenario(name: str, tu: Tuning) -> tuple[BenchParams, Tuning, str | None]:
    """(bench parameters, tuning, plant fidelity override) of a scenario."""
    bench = load_params()
    low = tu._replace(adaptive=adaptive.scaled_start(tu.adaptive, 0.7))
    if name == "off30":
        low = low._replace(feedforward=low.feedforward._replace(
            friction=tu.feedforward.friction.scaled(0.7)))
        return bench, low, None
    if name == "drift":
        return with_drift(bench, 1.3, 1.3, 10.0, 15.0), low, None
    if name in ("minus30", "plus30"):
        f = 0.7 if name == "minus30" else 1.3
        return scaled_friction(bench, f, f, 1.0, f, f, f), tu, None
    return bench, tu, ("two_stage" if name == "two_stage" else None)


def run_one(job: tuple[str, str, int, float]) -> dict:
    """One closed-loop run; returns its error statistics (m)."""
    law_name, scn, seed, duration = job
    tu = load_tuning()
    bench, tu, fidelity = scenario(scn, tu)
    amap = ((two_stage_current, tu.two_stage_map) if fidelity == "two_stage"
            else (main_stage_current, tu.main_stage_map))
    phase = random.Random(seed).uniform(0.0, 2.0 * math.pi)
    plant = make_plant(bench, seed, fidelity=fidelity)
    r = offline.simulate(plant, make_law(law_name, tu), paper_sine(duration, phase),
                         offline.Actuator(amap[0], amap[1], MapState()), tu.estimator,
                         period_s=tu.period_s, lead_s=tu.lead_s)
    sel = r.t >= 2.0
    e = r.x_true[sel] - r.x_ref[sel]
    em = r.x_meas[sel] - r.x_ref[sel]
    return dict(law=law_name, scn=scn, seed=seed, lo=e.min(), hi=e.max(),
                rms=float(np.sqrt(np.mean(e * e))), p1=np.percentile(e, 1),
                p99=np.percentile(e, 99), mlo=em.min(), mhi=em.max())


def report(rows: list[dict], scenarios: list[str]) -> None:
    """Print one line per (scenario, law), µm."""
    print(f"{'scenario':10s} {'law':12s} {'true band [min,max]':>22s} {'max|e|':>7s} "
          f"{'median':>7s} {'rms':>6s} {'p1..p99':>15s} {'measured band':>18s} worst")
    for scn in scenarios:
        for law in LAWS:
            rr = [r for r in rows if r["scn"] == scn and r["law"] == law]
            if not rr:
                continue
            worst = max(rr, key=lambda r: max(-r["lo"], r["hi"]))
            per_seed = [max(-r["lo"], r["hi"]) for r in rr]
            u = 1e6
            print(f"{scn:10s} {law:12s} [{min(r['lo'] for r in rr) * u:8.1f},"
                  f"{max(r['hi'] for r in rr) * u:8.1f}] {max(per_seed) * u:7.1f} "
                  f"{np.median(per_seed) * u:7.1f} {np.mean([r['rms'] for r in rr]) * u:6.2f} "
                  f"[{min(r['p1'] for r in rr) * u:6.1f},{max(r['p99'] for r in rr) * u:6.1f}] "
                  f"[{min(r['mlo'] for r in rr) * u:7.1f},{max(r['mhi'] for r in rr) * u:7.1f}] "
                  f"seed {worst['seed']}")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=6, help="seeds 1..N (default 6)")
    ap.add_argument("--duration", type=float, default=40.0, help="run length, s (default 40)")
    ap.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    ap.add_argument("--scenarios", nargs="+", default=list(SCENARIOS), choices=SCENARIOS)
    args = ap.parse_args(argv)
    jobs = [(law, scn, seed, args.duration) for scn in args.scenarios for law in LAWS
            for seed in range(1, args.seeds + 1)]
    t0 = time.time()
    with Pool(args.jobs) as pool:
        rows = pool.map(run_one, jobs)
    print(f"# {len(jobs)} runs of {args.duration:g} s, seeds 1..{args.seeds}, random phase, "
          f"1 kHz, true error after 2 s (µm); {platform.processor() or platform.machine()}, "
          f"{args.jobs} jobs, {time.time() - t0:.0f} s wall")
    report(rows, args.scenarios)
    drift = {r["law"]: r for r in rows if r["scn"] == "drift"}
    if drift:
        worst = {law: max(max(-r["lo"], r["hi"]) for r in rows
                          if r["scn"] == "drift" and r["law"] == law) for law in LAWS}
        print(f"# drift: feed-forward / adaptive worst max|e| = "
              f"{worst['feedforward'] / worst['adaptive']:.2f}")


if __name__ == "__main__":
    main()
