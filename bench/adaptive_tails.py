"""Adaptive-only seed sweep (tails study): scenarios x seeds with AdaptiveParams overrides, 2 workers.

usage: PYTHONPATH=. python bench/adaptive_tails.py FIRST_SEED END_SEED '[law=feedforward,]k=v,k=v' [scenarios...]
(seeds FIRST_SEED..END_SEED-1; overrides are AdaptiveParams fields on top of controller/tuning.toml)
prints per scenario worst max|e|, median, worst seed, max dead-zone lag; and per-seed max|e|.
"""
import json, sys, os, argparse, statistics
from concurrent.futures import ProcessPoolExecutor
from analysis.run import run_metrics, run_tables_to_signals
from daq.config import load_bench_config
from daq.sim.params import load_params, scaled_friction, with_drift
from daq.sim.plant import make_plant
from controller.laws.adaptive import scaled_start
from controller.setup import load_named_profile, make_loop
from controller.simulate import run_offline
from controller.tuning import load_tuning

SCEN = {"nominal": {}, "drift": {"drift": (1.3, 10.0, 15.0), "start_scale": 0.7},
        "minus30": {"fs": 0.7}, "plus30": {"fs": 1.3}}

def run(scen, seed, over, law="adaptive"):
    s = SCEN[scen]
    params = load_params(None)
    if "fs" in s:
        f = s["fs"]; params = scaled_friction(params, fs=f, fc=f, sigma0=f, sigma1=f, sigma2=f)
    if "drift" in s:
        sc, t0, t1 = s["drift"]; params = with_drift(params, fs_scale=sc, fc_scale=sc, t_start_s=t0, t_end_s=t1)
    tuning = load_tuning()
    ad = tuning.adaptive._replace(**over) if law == 'adaptive' else tuning.adaptive
    if s.get("start_scale", 1.0) != 1.0:
        ad = scaled_start(ad, s["start_scale"])
    tuning = tuning._replace(adaptive=ad)
    loop = make_loop(law, load_named_profile("paper_sine_random_phase", seed, 40.0), tuning, "main_stage")
    tables = run_offline(loop, make_plant(params, seed=seed, fidelity="main_stage"), load_bench_config(None))
    m = run_metrics(run_tables_to_signals(tables.state, tables.sample, tables.truth))
    return scen, seed, m["error_max_abs_m"], max(m["dead_zone_lag_s"] or [0.0])

def parse(s):
    out = {}
    for kv in filter(None, s.split(",")):
        k, v = kv.split("=")
        out[k] = float(v)
    return out

if __name__ == "__main__":
    a, b = int(sys.argv[1]), int(sys.argv[2])
    law = "adaptive"
    ov = sys.argv[3]
    if ov.startswith("law="):
        law, ov = ov.split(",", 1)[0][4:], ",".join(ov.split(",")[1:])
    over = parse(ov)
    scens = sys.argv[4:] or list(SCEN)
    jobs = [(sc, sd) for sc in scens for sd in range(a, b)]
    with ProcessPoolExecutor(2) as pool:
        res = list(pool.map(run, *zip(*jobs), [over] * len(jobs), [law] * len(jobs)))
    print(f"# law={law} over={over} seeds {a}..{b-1}")
    for sc in scens:
        r = [x for x in res if x[0] == sc]
        e = [x[2] * 1e6 for x in r]
        w = max(r, key=lambda x: x[2])
        print(f"{sc:8s} worst {max(e):7.2f} um (seed {w[1]})  median {statistics.median(e):6.2f}  "
              f"dzlag max {max(x[3] for x in r)*1e3:5.2f} ms  per-seed " + " ".join(f"{v:.1f}" for v in e))
