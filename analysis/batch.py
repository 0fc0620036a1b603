"""Batch analysis of archives: one row per run, and the controllers side by side.

A run is one archive file, or the files the recorder split it into (same run descriptor in
``valvebench.run``, same recording in ``valvebench.recorder``, distinct ``split_index``):
their tables are concatenated in split order. Every run goes through
:func:`analysis.run.run_metrics` (the figures of ``valvebench simulate``) and
:func:`analysis.metrics.summarise_health`. A file that fails gives a row with ``error`` set;
the batch goes on.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Mapping, Sequence

import pandas as pd

from analysis.archive import (DEFAULT_CHANNELS, ArchiveError, RunArchive, peek_metadata,
                              read_run)
from analysis.metrics import summarise_health
from analysis.run import SIGNAL_FIELDS, MetricOptions, run_metrics, run_tables_to_signals
from daq.wire import ControlLaw

#: the wire fields the analysis needs (the estimates' figures read the signals' σ̂ fields)
FIELDS = dict(SIGNAL_FIELDS, state=SIGNAL_FIELDS["state"] + ["law"])
#: list-valued metrics kept in the row as a count (their max is a metric of its own)
COUNTED = ("dead_zone_lag_s", "reversal_dwell_s")
#: the figures compared side by side, per law: mean, min, max over runs
MAIN_FIGURES = ("error_band_lo_m", "error_band_hi_m", "error_rms_m", "error_max_abs_m",
                "measured_error_band_lo_m", "measured_error_band_hi_m", "measured_error_rms_m",
                "dead_zone_lag_max_s", "reversal_dwell_max_s",
                "sliding_velocity_error_rms_m_s", "reverse_motion_share", "chatter_freq_hz",
                "chatter_amplitude_m", "current_ripple_a", "friction_estimate_error_rms_n",
                "friction_estimate_error_mean_n", "sigma0_hat_ratio", "sigma1_hat_ratio",
                "sigma_hat_ratio", "deadline_misses",
                "watchdog_trips", "seq_missing")
Progress = Callable[[int, int, str], None]  # (runs done, runs in all, current label)


@dataclass
class RunResult:
    """One run: its flat ``row``, the full ``metrics`` (lists kept), warnings, figures."""

    files: list[str]
    row: dict[str, Any]
    metrics: dict[str, Any] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    figures: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.row.get("error")


@dataclass
class BatchResult:
    runs: pd.DataFrame  # one row per run
    by_law: pd.DataFrame  # MAIN_FIGURES × (mean, min, max) rows, one column per law
    results: list[RunResult]

    @property
    def warnings(self) -> list[str]:
        return [w for r in self.results for w in r.warnings]


def find_archives(paths: Iterable[str | os.PathLike]) -> tuple[list[str], list[RunResult]]:
    """The ``.mcap`` files of ``paths`` (files as given, folders recursively, sorted) and an
    error result for each path that does not exist."""
    files, missing = [], []
    for p in map(Path, paths):
        if p.is_dir():
            files += sorted(str(f) for f in p.rglob("*.mcap") if f.is_file())
        elif p.exists():
            files.append(str(p))
        else:
            missing.append(_failed([str(p)], f"{p}: no such file or directory"))
    return list(dict.fromkeys(files)), missing


def group_runs(files: list[str]) -> tuple[list[list[str]], list[RunResult]]:
    """Files grouped into runs and an error result per file that is not MCAP.

    Files are parts of one run if the recorder split them: the same run descriptor, the
    same recorder ``started`` and distinct ``split_index`` values (their order); any other
    file is a run of its own. Runs come in the order of their first file."""
    groups: dict[str, list[tuple[int, int, str]]] = {}
    failed = []
    for i, path in enumerate(files):
        try:
            descriptor, recorder, start = peek_metadata(path)
        except ArchiveError as err:
            failed.append(_failed([path], str(err)))
            continue
        split = recorder.get("split_index")
        key = f"#{i}"
        if descriptor and isinstance(split, int):
            key = json.dumps([descriptor, recorder.get("started")], sort_keys=True, default=str)
        groups.setdefault(key, []).append((split if isinstance(split, int) else 0, start, path))
    runs = []
    for parts in groups.values():
        if len({split for split, *_ in parts}) < len(parts):  # copies, not splits
            runs += [[path] for *_, path in parts]
        else:
            runs.append([path for *_, path in sorted(parts)])
    return runs, failed


def read_parts(files: list[str], warnings: list[str],
               channels: Sequence[str] = DEFAULT_CHANNELS,
               fields: Mapping[str, Sequence[str]] | None = None
               ) -> tuple[RunArchive, dict[str, pd.DataFrame]]:
    """Read the archive files of one run (in order), adding their warnings to ``warnings``:
    the first file's archive and the tables of all files concatenated."""
    parts = []
    for path in files:
        archive = read_run(path, channels, fields)
        warnings += archive.warnings
        parts.append(archive)
    tables = {n: pd.concat([a.tables[n] for a in parts], ignore_index=True)
              if len(parts) > 1 else parts[0].tables[n] for n in parts[0].tables}
    return parts[0], tables


def analyse_run(files: list[str], options: MetricOptions = MetricOptions(),
                figures_dir: str | os.PathLike | None = None) -> RunResult:
    """Read, concatenate and analyse the archive files of one run."""
    warnings: list[str] = []
    try:
        first, tables = read_parts(files, warnings, fields=FIELDS)
        result = _analyse_tables(files, first, tables, options, figures_dir)
    except ArchiveError as err:
        return _failed(files, str(err), warnings)
    except Exception as err:  # a bad file never stops the batch  # noqa: BLE001
        return _failed(files, f"{type(err).__name__}: {err}", warnings)
    result.warnings = warnings + result.warnings
    result.row["warnings"] = len(result.warnings)
    return result


def _analyse_tables(files, first, tables, options, figures_dir) -> RunResult:
    if not len(tables["sample"]) or not len(tables["state"]):
        raise ValueError("no samples or no controller states in the archive")
    truth = tables.get("truth")
    signals = run_tables_to_signals(tables["state"], tables["sample"],
                                    truth if truth is not None and len(truth) else None)
    metrics = run_metrics(signals, options)
    d = first.descriptor
    health = summarise_health(tables["sample"], tables.get("event"),
                              period_s=d.get("period_s") if _number(d.get("period_s"))
                              else None)
    row = {"file": ";".join(files), "bench_id": d.get("bench_id", first.bench_id),
           "law": d.get("law") or _law(tables["state"]), "seed": d.get("seed"),
           "profile": d.get("profile"), "duration_s": float(signals.index[-1]),
           "samples": len(tables["sample"]), **flatten(metrics), **health, "error": None}
    result = RunResult(list(files), row, {**row, **metrics, "descriptor": d})
    if figures_dir is not None:
        from analysis.figures import run_figures

        try:
            result.figures = run_figures(signals, tables["state"], metrics, figures_dir,
                                         _stem(files[0]))
        except Exception as err:  # a figure never costs a run its figures  # noqa: BLE001
            result.warnings.append(f"{files[0]}: figures failed ({type(err).__name__}: {err})")
    return result


def flatten(metrics: dict[str, Any]) -> dict[str, Any]:
    """Scalar columns of :func:`run_metrics`: ``[lo, hi]`` pairs as ``*_lo_*``/``*_hi_*``,
    the lags and dwells as their count (``*_count``); other lists (times) dropped."""
    out = {}
    for key, value in metrics.items():
        if not isinstance(value, list):
            out[key] = value
            continue
        base, unit = key.rsplit("_", 1)
        if key.endswith(("band_m", "window_s")):
            out[f"{base}_lo_{unit}"], out[f"{base}_hi_{unit}"] = value
        elif key.removeprefix("measured_") in COUNTED:
            out[f"{base}_count"] = len(value)
    return out


def side_by_side(runs: pd.DataFrame) -> pd.DataFrame:
    """The controllers side by side: rows (figure, mean|min|max), one column per law, over
    the runs that succeeded (``runs`` row = how many)."""
    good = runs[runs["error"].isna()] if "error" in runs else runs
    if good.empty:
        return pd.DataFrame()
    figures = [f for f in MAIN_FIGURES if f in good]
    by_law = good.groupby("law", sort=False)
    stats = by_law[figures].agg(["mean", "min", "max"]).T
    stats.loc[("runs", "count"), :] = by_law.size()
    stats.index.names = ["figure", "stat"]
    return stats


def iter_runs(paths: Iterable[str | os.PathLike], options: MetricOptions = MetricOptions(),
              figures_dir: str | os.PathLike | None = None,
              progress: Progress | None = None) -> Iterator[RunResult]:
    """Analyse the runs of ``paths`` one after the other (one run in memory at a time)."""
    files, missing = find_archives(paths)
    yield from missing
    groups, failed = group_runs(files)
    yield from failed
    for i, group in enumerate(groups):
        if progress:
            progress(i, len(groups), os.path.basename(group[0]))
        yield analyse_run(group, options, figures_dir)
    if progress:
        progress(len(groups), len(groups), "")


def analyse(paths: Iterable[str | os.PathLike], options: MetricOptions = MetricOptions(),
            figures_dir: str | os.PathLike | None = None,
            progress: Progress | None = None) -> BatchResult:
    """All runs of ``paths``: the per-run table, the side-by-side table, the results."""
    results = list(iter_runs(paths, options, figures_dir, progress))
    runs = pd.DataFrame([r.row for r in results])
    if "error" not in runs:
        runs["error"] = None
    return BatchResult(runs, side_by_side(runs), results)


def analyse_paths(paths: Iterable[str | os.PathLike], out: str | os.PathLike | None = None,
                  *, options: MetricOptions = MetricOptions(),
                  figures_dir: str | os.PathLike | None = None,
                  progress: Progress | None = None) -> pd.DataFrame:
    """One row per run of ``paths`` (files or folders of MCAP), written to ``out`` (``.csv``
    or ``.parquet``) if given."""
    runs = analyse(paths, options, figures_dir, progress).runs
    if out is not None:
        write_table(runs, out)
    return runs


def write_table(table: pd.DataFrame, out: str | os.PathLike) -> None:
    """``table`` as CSV or Parquet (by the suffix of ``out``; Parquet needs pyarrow)."""
    suffix = Path(out).suffix.lower()
    if suffix == ".parquet":
        try:
            table.to_parquet(out, index=False)
        except ImportError as err:
            raise ValueError(f"{out}: Parquet needs pyarrow, a dependency of valvebench "
                             "(pip install pyarrow)") from err
    elif suffix == ".csv":
        table.to_csv(out, index=False)
    else:
        raise ValueError(f"{out}: expected a .csv or .parquet file name")


def _failed(files: list[str], error: str, warnings: list[str] | None = None) -> RunResult:
    if not any(f in error for f in files):
        error = f"{';'.join(files)}: {error}"
    return RunResult(list(files), {"file": ";".join(files), "error": error,
                                   "warnings": len(warnings or [])}, {}, list(warnings or []))


def _law(state: pd.DataFrame) -> str | None:
    if "law" not in state or not len(state):
        return None
    code = int(state["law"].mode().iloc[0])
    return ControlLaw(code).name.lower() if code in ControlLaw._value2member_map_ else str(code)


def _number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) \
        and math.isfinite(value) and value > 0


def _stem(path: str) -> str:
    return Path(path).stem
