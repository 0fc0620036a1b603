"""Benchmark: a 1-hour 1 kHz run from its MCAP archive to all metrics, beside Parquet.

Generates (once, cached in /tmp) an archive of 3.6 M samples, 3.6 M controller states
and 3.6 M ground-truth messages laid out as :mod:`daq.wire.archive` says, written with
mcap's Writer (zstd, 128 KiB chunks: the recorder's defaults), and the same tables as
Parquet files. Then times

* MCAP → tables (:func:`analysis.archive.read_run`) → :func:`analysis.run.run_metrics`,
* Parquet (pyarrow) → the same tables → :func:`analysis.run.run_metrics`,

each in a fresh process (so that peak RSS is its own), ``--repeat`` times, and prints the
minimum and median times, their ratio, the split read/signals/metrics (of the fastest run),
peak RSS, and the machine. Target: MCAP ≤ 3 s (median), peak ≤ 1 GiB.

    python bench/archive_read.py [--minutes 60] [--compression zstd|lz4|none] [--regenerate]
                                 [--repeat 5] [--skip-crcs]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import time

import numpy as np
import pandas as pd

from analysis.archive import read_run, record_dtype
from analysis.run import SIGNAL_FIELDS, run_metrics, run_tables_to_signals
from daq.wire import SAMPLE, STATE, TRUTH, BenchKeys
from daq.wire.archive import RUN_METADATA

FS = 1000  # Hz
T0_NS = 1_797_000_000_000_000_000
FIELDS = SIGNAL_FIELDS


def synthetic(n: int, seed: int = 0) -> dict[str, np.ndarray]:
    """Structured arrays (codec layouts) of a sine run whose spool sticks at reversals."""
    rng = np.random.default_rng(seed)
    i = np.arange(n, dtype=np.int64)
    t = i / FS
    stamp = T0_NS + i * (1_000_000_000 // FS)
    w = 2 * np.pi / 20.0
    x_ref, v_ref = 7.5e-3 * np.sin(w * t), 7.5e-3 * w * np.cos(w * t)
    x_true = 7.5e-3 * np.sin(w * (t - 0.004)) + 2e-6 * np.sign(v_ref)
    v_true = np.gradient(x_true, t)
    x_meas = x_true + rng.normal(0, 1e-6, n)
    out = {}
    for name, codec in (("sample", SAMPLE), ("state", STATE), ("truth", TRUTH)):
        a = np.zeros(n, record_dtype(codec))
        a["_header"], a["version"] = 0x100, codec.version
        out[name] = a
    s, st, tr = out["sample"], out["state"], out["truth"]
    s["seq"], s["stamp_ns"], s["host_ns"], s["position_m"] = i, stamp, stamp + 50_000, x_meas
    s["p_a_pa"], s["p_b_pa"], s["pilot_current_a"], s["status"] = 2.5e6, 2.4e6, 0.1, 1
    st["sample_seq"], st["stamp_ns"], st["x_ref_m"], st["v_ref_m_s"] = i, stamp, x_ref, v_ref
    st["x_hat_m"], st["v_hat_m_s"], st["error_m"] = x_meas, v_true, x_meas - x_ref
    decay = np.exp(-t / 60.0)
    st["sigma0_hat_n_m"] = 1e6 * (1 - 0.5 * decay)
    st["sigma1_hat_n_s_m"] = 3e3 * (1 - 0.5 * decay)
    st["sigma_hat_n_s_m"] = 1e3 * (1 - 0.5 * decay)
    st["law"] = 3
    tr["stamp_ns"], tr["position_m"], tr["velocity_m_s"] = stamp, x_true, v_true
    return out


def write_mcap(path: str, arrays: dict[str, np.ndarray], compression: str,
               chunk_size: int) -> None:
    from mcap.writer import CompressionType, Writer

    keys = BenchKeys("bench0")
    codecs = {"sample": SAMPLE, "state": STATE, "truth": TRUTH}
    comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
            "none": CompressionType.NONE}[compression]
    with open(path + ".part", "wb") as f:
        w = Writer(f, compression=comp, chunk_size=chunk_size)
        w.start(profile="ros2", library="valvebench bench")
        ids = {}
        for name, codec in codecs.items():
            sid = w.register_schema(codec.schema_name, "ros2msg", codec.schema)
            ids[name] = w.register_channel(getattr(keys, name), "cdr", sid)
        descriptor = {"bench_id": "bench0", "law": "adaptive", "profile": "paper_sine",
                      "seed": 0, "period_s": 1 / FS}
        w.add_metadata(RUN_METADATA, {k: v if isinstance(v, str) else json.dumps(v)
                                      for k, v in descriptor.items()})
        payloads = {k: arrays[k].tobytes() for k in codecs}
        sizes = {k: arrays[k].dtype.itemsize for k in codecs}
        stamps = arrays["sample"]["stamp_ns"].tolist()
        add = w.add_message
        for i, stamp in enumerate(stamps):
            for name in ("sample", "state", "truth"):
                size = sizes[name]
                add(ids[name], stamp + 100_000, payloads[name][i * size:(i + 1) * size],
                    stamp, sequence=i & 0xFFFFFFFF)
        w.finish()
    os.replace(path + ".part", path)


def write_parquet(prefix: str, arrays: dict[str, np.ndarray]) -> None:
    for name, a in arrays.items():  # the dtypes read_run gives (uint64 that fit as int64)
        pd.DataFrame({f: a[f].view(np.int64) if a[f].dtype == np.uint64 else a[f]
                      for f in a.dtype.names if f not in ("_header", "version")}
                     ).to_parquet(f"{prefix}.{name}.parquet", index=False)


def generate(minutes: float, compression: str, chunk_kib: int,
             regenerate: bool) -> tuple[str, str]:
    path = f"/tmp/valvebench_bench_{minutes:g}min_{compression}_{chunk_kib}k.mcap"
    prefix = f"/tmp/valvebench_bench_{minutes:g}min"
    if regenerate or not os.path.exists(path) or not os.path.exists(prefix + ".truth.parquet"):
        t = time.perf_counter()
        arrays = synthetic(int(minutes * 60 * FS))
        write_parquet(prefix, arrays)
        write_mcap(path, arrays, compression, chunk_kib * 1024)
        print(f"generated {path} ({os.path.getsize(path) / 2**20:.0f} MiB) and Parquet "
              f"in {time.perf_counter() - t:.0f} s", flush=True)
    return path, prefix


def measure(kind: str, path: str, validate_crcs: bool = True) -> dict:
    """One timing (s), in this process: read, then metrics."""
    t0 = time.perf_counter()
    if kind == "mcap":
        tables = read_run(path, channels=("sample", "state", "truth"), fields=FIELDS,
                          validate_crcs=validate_crcs).tables
    else:
        tables = {n: pd.read_parquet(f"{path}.{n}.parquet", columns=f)
                  for n, f in FIELDS.items()}
    t1 = time.perf_counter()
    signals = run_tables_to_signals(tables["state"], tables["sample"], tables["truth"])
    t2 = time.perf_counter()
    metrics = run_metrics(signals)
    t3 = time.perf_counter()
    return {"read_s": t1 - t0, "signals_s": t2 - t1, "metrics_s": t3 - t2, "total_s": t3 - t0,
            "rows": len(tables["sample"]), "error_rms_m": metrics["error_rms_m"],
            "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def child(kind: str, path: str, validate_crcs: bool) -> dict:
    flag = [] if validate_crcs else ["--skip-crcs"]
    out = subprocess.run([sys.executable, __file__, "--child", kind, path, *flag],
                         check=True, capture_output=True, text=True, cwd=os.getcwd())
    return json.loads(out.stdout.strip().splitlines()[-1])


def runs(kind: str, path: str, repeat: int, validate_crcs: bool) -> dict:
    """The fastest of ``repeat`` runs, with the ``min_s`` and ``median_s`` of the totals and
    the highest peak RSS."""
    results = [child(kind, path, validate_crcs) for _ in range(repeat)]
    totals = [r["total_s"] for r in results]
    return {**min(results, key=lambda r: r["total_s"]), "min_s": min(totals),
            "median_s": statistics.median(totals),
            "peak_rss_mib": max(r["peak_rss_mib"] for r in results)}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--minutes", type=float, default=60.0)
    p.add_argument("--compression", choices=["zstd", "lz4", "none"], default="zstd")
    p.add_argument("--chunk-kib", type=int, default=128,
                   help="uncompressed chunk size (KiB; default 128, the recorder's)")
    p.add_argument("--regenerate", action="store_true")
    p.add_argument("--repeat", type=int, default=5)
    p.add_argument("--skip-crcs", action="store_true",
                   help="do not check the CRCs of compressed MCAP chunks (the reader's default "
                        "checks them)")
    p.add_argument("--child", nargs=2, help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.child:
        measure(*args.child, not args.skip_crcs)  # warm-up: numba cache, page cache
        print(json.dumps(measure(*args.child, not args.skip_crcs)))
        return
    print(f"machine: {platform.node()} {platform.machine()} {platform.processor()}, "
          f"{os.cpu_count()} cores, Python {platform.python_version()}, "
          f"numpy {np.__version__}, pandas {pd.__version__}")
    path, prefix = generate(args.minutes, args.compression, args.chunk_kib, args.regenerate)
    print(f"archive: {path} ({os.path.getsize(path) / 2**20:.0f} MiB), chunk CRCs "
          f"{'skipped' if args.skip_crcs else 'checked'}; load average before: "
          f"{os.getloadavg()}")
    res = {kind: runs(kind, src, args.repeat, not args.skip_crcs)
           for kind, src in (("mcap", path), ("parquet", prefix))}
    for kind, r in res.items():
        print(f"{kind:<8} {r['rows']:,} samples, {args.repeat} runs: total min "
              f"{r['min_s']:.2f} s, median {r['median_s']:.2f} s; fastest: read "
              f"{r['read_s']:.2f} + signals {r['signals_s']:.2f} + metrics "
              f"{r['metrics_s']:.2f}; peak RSS {r['peak_rss_mib']:.0f} MiB")
    print(f"load average (1, 5, 15 min) after the runs: {os.getloadavg()}")
    m, q = res["mcap"], res["parquet"]
    print(f"MCAP / Parquet (medians): total {m['median_s'] / q['median_s']:.2f}x; fastest "
          f"read {m['read_s'] / q['read_s']:.2f}x; same error RMS: "
          f"{m['error_rms_m'] == q['error_rms_m']}")
    print(f"targets: MCAP ≤ 3 s (median): {'met' if m['median_s'] <= 3 else 'MISSED'}; "
          f"peak ≤ 1 GiB: {'met' if m['peak_rss_mib'] <= 1024 else 'MISSED'}")


if __name__ == "__main__":
    main()
