"""Benchmark: what a user runs, `valvebench analyse` on a 1 kHz run's MCAP archive, beside its
floor and Parquet.

Generates (once, cached in /tmp) an archive of N minutes (3 × 60 000 messages a minute:
samples, controller states, ground truth) laid out as :mod:`valvebench.daq.wire.archive` says, written
with mcap's Writer (zstd, 128 KiB chunks: the recorder's defaults), and the same tables as
Parquet files. Then, each in a fresh process, ``--repeat`` times, interleaved:

* ``cli``: ``valvebench analyse --json FILE``, wall time from the shell (start-up included);
* ``batch``: :func:`valvebench.analysis.batch.analyse` in a warm process (what the CLI calls);
* ``floor``: the zstd decompression of the same chunks (read, decompress, nothing else; one
  thread);
* ``parquet``: the same tables from Parquet (pyarrow) → :func:`valvebench.analysis.run.run_metrics`.

Prints the machine and its load, the median and minimum of each, the ratios to the floor
(medians), peak RSS of each, and whether the CLI and the in-process analysis agree. Targets
(issue #20): the CLI on a 1-hour archive ≤ 1.5× the floor; on a 3-hour archive peak RSS
≤ 1 GiB.

``--many N`` instead analyses N copies of an archive of ``--minutes`` (say 5) from the shell:
one ``valvebench analyse DIR`` command with one worker and with two, and N commands of one file
each, beside the in-process analysis of one file (targets: the cost per archive ≤ 2× the
in-process time, issue #20; two workers ≥ 1.7× one, issue #17).

``--paths`` times the reader's two ways of copying messages in process on the same archive
(by the chunks' Message Indexes with numpy, and the numba kernel) and numba's start-up in a
fresh process, and prints the file size above which the kernel pays for its start-up: what
``valvebench.analysis._reader.KERNEL_ABOVE_MESSAGES`` is set near.

    python bench/archive_read.py [--minutes 60] [--repeat 3] [--regenerate]
    python bench/archive_read.py --minutes 5 --many 40
    python bench/archive_read.py --minutes 60 --paths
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

from valvebench.analysis.archive import record_dtype
from valvebench.analysis.run import SIGNAL_FIELDS, run_metrics, run_tables_to_signals
from valvebench.daq.wire import SAMPLE, STATE, TRUTH, BenchKeys
from valvebench.daq.wire.archive import RUN_METADATA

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


def floor(path: str) -> dict:
    """Read every chunk of ``path`` and decompress it (one thread, no CRC): the floor."""
    from valvebench.analysis import _mcap as m

    t0 = time.perf_counter()
    size = 0
    with open(path, "rb") as f:
        f.seek(8)
        for op, _, body in m.records(f, os.fstat(f.fileno()).st_size, (m.OP_CHUNK,)):
            if op == m.OP_CHUNK:
                size += m.decompress(body, False).size
    return {"total_s": time.perf_counter() - t0, "bytes": size}


def batch(path: str) -> dict:
    """:func:`valvebench.analysis.batch.analyse` of ``path`` in this (warm) process."""
    from valvebench.analysis.batch import analyse

    t0 = time.perf_counter()
    result = analyse([path])
    total = time.perf_counter() - t0
    return {"total_s": total, "error_rms_m": result.results[0].metrics["error_rms_m"]}


def by_path(kernel_above: int):
    """:func:`batch` with the reader's choice of copy forced (``kernel_above`` messages)."""
    def run(path: str) -> dict:
        from valvebench.analysis import _reader

        _reader.KERNEL_ABOVE_MESSAGES = kernel_above
        c0 = time.process_time()
        return {**batch(path), "cpu_s": time.process_time() - c0}
    return run


def numba_start(_: str) -> dict:
    """What the kernel costs before its first message in a fresh process: numba's import
    and loading the cached machine code."""
    t0 = time.perf_counter()
    import numpy as np

    from valvebench.analysis import _kernel, _slots

    slots = _slots.Slots(1)
    _kernel.walk(np.zeros(0, np.uint8), 0, 0, np.full(1 << 16, _slots.SKIP, np.int64),
                 *slots.args())
    return {"total_s": time.perf_counter() - t0}


def parquet(prefix: str) -> dict:
    """The tables from Parquet, then the same signals and metrics as the CLI."""
    t0 = time.perf_counter()
    tables = {n: pd.read_parquet(f"{prefix}.{n}.parquet", columns=f) for n, f in FIELDS.items()}
    metrics = run_metrics(run_tables_to_signals(tables["state"], tables["sample"],
                                                tables["truth"]))
    return {"total_s": time.perf_counter() - t0, "error_rms_m": metrics["error_rms_m"]}


KINDS = {"floor": floor, "batch": batch, "parquet": parquet, "by_index": by_path(1 << 62),
         "by_kernel": by_path(-1), "numba_start": numba_start}
COLD = {"numba_start"}  # measured once per process, without a warm-up


def child(kind: str, source: str) -> dict:
    """One measurement in a fresh process (warmed up once: numba's cache, page cache), with
    that process's peak RSS."""
    if kind == "cli":
        return cli([source])
    out = subprocess.run([sys.executable, __file__, "--child", kind, source], check=True,
                         capture_output=True, text=True, cwd=os.getcwd())
    return json.loads(out.stdout.strip().splitlines()[-1])


def cli(paths: list[str], workers: int = 1) -> dict:
    """``valvebench analyse --json --workers N PATHS`` from the shell: wall time and its peak
    RSS (the largest of its processes)."""
    import tempfile

    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        t0 = time.perf_counter()
        proc = subprocess.Popen([sys.executable, "-m", "valvebench.daq.cli",
                                 "analyse", "--no-progress",
                                 "--json", "--workers", str(workers), *paths], stdout=out,
                                stderr=err, cwd=os.getcwd())
        _, status, usage = os.wait4(proc.pid, 0)  # this child's own rusage
        total = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        err.seek(0)
        if proc.returncode != 0:
            raise RuntimeError(f"valvebench analyse failed: {err.read().decode()[-2000:]}")
        runs = json.loads(out.read())["runs"]
    return {"total_s": total, "error_rms_m": runs[0]["error_rms_m"], "runs": len(runs),
            "peak_rss_mib": usage.ru_maxrss / 1024}


def run_child(kind: str, source: str) -> None:
    if kind not in COLD:
        KINDS[kind](source)  # warm-up
    out = KINDS[kind](source)
    out["peak_rss_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps(out))


def summary(results: list[dict]) -> dict:
    totals = [r["total_s"] for r in results]
    return {**results[0], "min_s": min(totals), "median_s": statistics.median(totals),
            "peak_rss_mib": max(r["peak_rss_mib"] for r in results)}


def single(path: str, prefix: str, repeat: int) -> None:
    sources = {"cli": path, "batch": path, "floor": path, "parquet": prefix}
    results: dict[str, list[dict]] = {k: [] for k in sources}
    for _ in range(repeat):  # interleaved: a change of load touches every kind alike
        for kind, source in sources.items():
            results[kind].append(child(kind, source))
    res = {k: summary(v) for k, v in results.items()}
    base = res["floor"]["median_s"]
    for kind, r in res.items():
        print(f"{kind:<8} median {r['median_s']:6.2f} s  min {r['min_s']:6.2f} s  "
              f"{r['median_s'] / base:5.2f}x the floor   peak RSS {r['peak_rss_mib']:5.0f} MiB")
    print(f"floor: {res['floor']['bytes'] / 2**20:.0f} MiB of records decompressed")
    print(f"load average (1, 5, 15 min) after the runs: {os.getloadavg()}")
    c = res["cli"]
    print(f"same error RMS (CLI, batch, Parquet): {c['error_rms_m']}, "
          f"{res['batch']['error_rms_m']}, {res['parquet']['error_rms_m']}")
    print(f"CLI start-up and writing the JSON: {c['median_s'] - res['batch']['median_s']:.2f} s"
          f" (CLI − in-process, medians)")
    print(f"targets: CLI ≤ 1.5x the floor: {'met' if c['median_s'] <= 1.5 * base else 'MISSED'};"
          f" CLI peak ≤ 1 GiB: {'met' if c['peak_rss_mib'] <= 1024 else 'MISSED'}")


def paths(path: str, repeat: int) -> None:
    """The reader's two ways of copying messages on ``path``, and the break-even file size
    that ``analysis._reader.KERNEL_ABOVE_MESSAGES`` should be near."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        stats = make_reader(f).get_summary().statistics
    n = stats.message_count
    kinds = ("by_index", "by_kernel", "numba_start")
    res = {k: [] for k in kinds}
    for _ in range(repeat):
        for kind in kinds:
            res[kind].append(child(kind, path))
    med = {k: statistics.median(r["total_s"] for r in v) for k, v in res.items()}
    cpu = {k: statistics.median(r["cpu_s"] for r in res[k]) for k in kinds[:2]}
    for k in kinds[:2]:
        print(f"{k:<10} in-process median {med[k]:6.2f} s wall, {cpu[k]:6.2f} s CPU "
              f"({1e9 * med[k] / n:.0f} ns a message, {n} messages)")
    print(f"numba start-up in a fresh process (import, cached code): median "
          f"{med['numba_start']:.2f} s")
    saving = (med["by_index"] - med["by_kernel"]) / n
    if saving > 0:
        print(f"the kernel saves {1e9 * saving:.0f} ns a message: it pays for its start-up "
              f"above {med['numba_start'] / saving / 1e6:.1f} M messages (the reader's "
              f"threshold: {_reader_threshold() / 1e6:.1f} M)")
    else:
        print("the index-driven copy was as fast as the kernel here: no break-even")
    print(f"load average (1, 5, 15 min) after the runs: {os.getloadavg()}")


def _reader_threshold() -> int:
    from valvebench.analysis._reader import KERNEL_ABOVE_MESSAGES

    return KERNEL_ABOVE_MESSAGES


def archive_hours(path: str) -> float:
    """The bench time an archive spans (h), from its summary, read by mcap's own reader."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        stats = make_reader(f).get_summary().statistics
    return (stats.message_end_time - stats.message_start_time) / 3.6e12


def many(path: str, n: int, repeat: int) -> None:
    """N copies of ``path``: one command over the folder, N commands, in-process per file."""
    import tempfile

    with tempfile.TemporaryDirectory(prefix="valvebench_many_") as tmp:
        files = []
        for i in range(n):
            files.append(os.path.join(tmp, f"run-{i:03d}.mcap"))
            os.link(path, files[-1]) if os.stat(path).st_dev == os.stat(tmp).st_dev \
                else __import__("shutil").copy(path, files[-1])
        inproc = summary([child("batch", path) for _ in range(repeat)])["median_s"]
        timed = {}
        for workers in (1, 2):
            t0 = time.perf_counter()
            runs = cli([tmp], workers)["runs"]
            timed[f"valvebench analyse --workers {workers} DIR ({runs} runs)"] = \
                time.perf_counter() - t0
        t0 = time.perf_counter()
        for f in files:
            cli([f])
        timed[f"{n} × valvebench analyse FILE"] = time.perf_counter() - t0
    print(f"{n} archives of {os.path.getsize(path) / 2**20:.0f} MiB: in-process analysis "
          f"{inproc:.2f} s per archive (median of {repeat})")
    for label, total in timed.items():
        print(f"  {label}: {total:.1f} s, {total / n:.2f} s per archive = "
              f"{total / n / inproc:.2f}x in-process")
    one, two, shell = timed.values()
    print(f"--workers 2 / --workers 1: {one / two:.2f}x faster (target ≥ 1.7x, issue #17)")
    hours = n * archive_hours(path)
    print(f"cost per archive-hour (bench time): --workers 1 {one / hours:.1f} s, "
          f"--workers 2 {two / hours:.1f} s")
    print(f"load average (1, 5, 15 min) after the runs: {os.getloadavg()}")
    print(f"target: ≤ 2x in-process per archive: one command "
          f"{'met' if one / n <= 2 * inproc else 'MISSED'}, one command per file "
          f"{'met' if shell / n <= 2 * inproc else 'MISSED'}")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--minutes", type=float, default=60.0)
    p.add_argument("--compression", choices=["zstd", "lz4", "none"], default="zstd")
    p.add_argument("--chunk-kib", type=int, default=128,
                   help="uncompressed chunk size (KiB; default 128, the recorder's)")
    p.add_argument("--regenerate", action="store_true")
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--many", type=int, metavar="N", help="N copies from the shell")
    p.add_argument("--paths", action="store_true",
                   help="the reader's copy by index against its numba kernel, in process")
    p.add_argument("--child", nargs=2, help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.child:
        run_child(*args.child)
        return
    print(f"machine: {platform.node()} {platform.machine()} {platform.processor()}, "
          f"{os.cpu_count()} cores, Python {platform.python_version()}, "
          f"numpy {np.__version__}, pandas {pd.__version__}")
    path, prefix = generate(args.minutes, args.compression, args.chunk_kib, args.regenerate)
    print(f"archive: {path} ({os.path.getsize(path) / 2**20:.0f} MiB); load average before: "
          f"{os.getloadavg()}", flush=True)
    if args.many:
        many(path, args.many, args.repeat)
    elif args.paths:
        paths(path, args.repeat)
    else:
        single(path, prefix, args.repeat)


if __name__ == "__main__":
    main()
