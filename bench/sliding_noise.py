"""What the sliding velocity error is made of: one law on the nominal bench with the packaged
1 µm RMS of LVDT noise and with the noise turned down 1000×, side by side, per seed.

For each run, over the sliding samples (|v_ref| > 1 mm/s, outside the centre band, after the
settling window; the metrics' own mask, on the bench's true velocity): rms(v − v_ref), the
share of its power per frequency band, and the Kalman v̂'s error against the true velocity.
docs/controller-tuning.md section 15 has the figures.

    python bench/sliding_noise.py [--law adaptive] [--tuning smooth] [--set SECTION.KEY=VALUE …]
                                  [--seeds 2] [--duration 20]
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import tempfile
from importlib import resources

import numpy as np

from valvebench.analysis.metrics.sliding import DEFAULT_V_MIN_M_S, sliding_mask
from valvebench.analysis.spec import MetricOptions
from valvebench.controller.cli import add_tuning_arguments
from valvebench.controller.compare import Scenario, run_tables

BANDS_HZ = ((0, 20), (20, 50), (50, 100), (100, 200), (200, 500))
QUIET = 1000.0  # the LVDT noise divided by this in the quiet run


def quiet_bench(folder: str) -> str:
    """The packaged bench file with its LVDT noise divided by QUIET; its path."""
    text = resources.files("valvebench.daq.sim").joinpath("paper_bench.toml").read_text()
    pattern = re.compile(r"^lvdt_noise_m = ([0-9.eE+-]+)", re.M)
    found = pattern.search(text)
    if found is None:
        raise SystemExit("paper_bench.toml: no lvdt_noise_m line to turn down")
    noise = float(found.group(1))
    path = os.path.join(folder, "quiet_bench.toml")
    with open(path, "w") as fh:
        fh.write(pattern.sub(f"lvdt_noise_m = {noise / QUIET:g}", text, count=1))
    return path


def sliding_figures(sc: Scenario, law: str, seed: int) -> dict[str, float]:
    """rms(v − v_ref) (m/s), its power share per band of BANDS_HZ, rms(v̂ − v) (m/s)."""
    tables = run_tables(sc, law, seed)
    st = tables.state
    truth = tables.truth.set_index("stamp_ns").reindex(st["stamp_ns"])
    t = (st["stamp_ns"].to_numpy() - st["stamp_ns"].iloc[0]) * 1e-9
    x_ref, v_ref = st["x_ref_m"].to_numpy(), st["v_ref_m_s"].to_numpy()
    v = truth["velocity_m_s"].to_numpy()
    opts = MetricOptions()
    mask = sliding_mask(t, x_ref, v_ref, settle_s=opts.settle_s, v_min_m_s=DEFAULT_V_MIN_M_S,
                        centre_band_m=opts.dead_band_m)
    err = np.where(mask, v - v_ref, 0.0)
    power = np.abs(np.fft.rfft(err)) ** 2
    freq = np.fft.rfftfreq(len(err), np.median(np.diff(t)))
    out = {"v_err": float(np.sqrt(np.mean(err[mask] ** 2))),
           "v_hat_err": float(np.sqrt(np.mean((st["v_hat_m_s"].to_numpy() - v)[mask] ** 2)))}
    for lo, hi in BANDS_HZ:
        out[f"{lo}-{hi} Hz"] = float(power[(freq >= lo) & (freq < hi)].sum() / power.sum())
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--law", default="adaptive", choices=("pid", "feedforward", "adaptive"))
    add_tuning_arguments(ap)
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--duration", type=float, default=20.0)
    args = ap.parse_args()
    print(f"# machine: {platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}; {args.law}, tuning {args.tuning or 'default'}"
          + "".join(f", --set {a}" for a in args.set) + f"; {args.duration:g} s, nominal bench")
    print(f"{'seed':>4} {'LVDT noise':>10} {'v err mm/s':>10} {'v̂ err mm/s':>11}  "
          + " ".join(f"{f'{lo}-{hi} Hz':>10}" for lo, hi in BANDS_HZ))
    with tempfile.TemporaryDirectory() as folder:
        benches = {"1 µm": None, f"1/{QUIET:g}": quiet_bench(folder)}
        for seed in range(args.seeds):
            for label, path in benches.items():
                sc = Scenario(duration_s=args.duration, tuning=args.tuning,
                              tuning_set=tuple(args.set), friction=args.friction,
                              bench_params=path)
                f = sliding_figures(sc, args.law, seed)
                print(f"{seed:>4} {label:>10} {f['v_err'] * 1e3:>10.3f} {f['v_hat_err'] * 1e3:>11.3f}  "
                      + " ".join(f"{f[f'{lo}-{hi} Hz']:>10.1%}" for lo, hi in BANDS_HZ), flush=True)


if __name__ == "__main__":
    main()
