"""Run health: sample gaps (sequence numbers, bench stamps) and event counts by kind."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from daq.wire.messages import EventKind

from .errors import MetricsError

DEFAULT_GAP_FACTOR = 1.5  # a stamp interval longer than this many periods is a gap


@dataclass(frozen=True, slots=True)
class SampleGaps:
    """Gaps in a sample table; seq counts in samples, times in s."""

    n_samples: int
    seq_missing: int  # sequence numbers absent between the first and the last
    seq_gaps: int  # runs of missing sequence numbers
    seq_max_gap: int  # longest run of missing sequence numbers
    seq_disorder: int  # steps (in table order) where seq did not increase
    period_s: float  # nominal period used for the stamp check
    time_gaps: int  # stamp intervals longer than gap_factor periods
    time_max_interval_s: float  # longest interval between consecutive stamps


def sample_gaps(samples: pd.DataFrame, *, period_s: float | None = None,
                gap_factor: float = DEFAULT_GAP_FACTOR) -> SampleGaps:
    """Gaps in ``samples`` (columns ``seq`` and ``stamp_ns``: bench clock, integer ns).

    Missing sequence numbers are counted on the sorted unique ``seq``; ``seq_disorder`` counts
    duplicates and reorderings in table order. ``period_s`` (s) defaults to the median
    positive stamp interval.
    """
    _require_columns(samples, ("seq", "stamp_ns"), "samples")
    seq = samples["seq"].to_numpy(dtype=np.int64)
    stamp = np.sort(samples["stamp_ns"].to_numpy(dtype=np.int64))
    step = np.diff(np.unique(seq)) - 1
    missing = step[step > 0]
    dt = np.diff(stamp) * 1e-9
    if period_s is None:
        positive = dt[dt > 0]
        period_s = float(np.median(positive)) if positive.size else float("nan")
    return SampleGaps(
        n_samples=int(seq.size), seq_missing=int(missing.sum()), seq_gaps=int(missing.size),
        seq_max_gap=int(missing.max()) if missing.size else 0,
        seq_disorder=int(np.count_nonzero(np.diff(seq) <= 0)), period_s=float(period_s),
        time_gaps=int(np.count_nonzero(dt > gap_factor * period_s)),
        time_max_interval_s=float(dt.max()) if dt.size else 0.0)


@dataclass(frozen=True, slots=True)
class EventCounts:
    """Events per kind name (every :class:`EventKind`, 0 if absent; unknown kinds as
    ``KIND_<n>``): ``occurrences`` from the running ``count`` field, ``rows`` as received."""

    occurrences: dict[str, int] = field(default_factory=dict)
    rows: dict[str, int] = field(default_factory=dict)


def event_counts(events: pd.DataFrame) -> EventCounts:
    """Count ``events`` (columns ``host_ns, kind, code, count, value, detail``) by kind.

    ``count`` is the sender's running total per (kind, code), so rate-limited events still
    count: per (kind, code) in ``host_ns`` order, the first row counts 1 and each later row
    adds its increase of ``count`` (its whole ``count`` after a drop: a service restart).
    Groups whose ``count`` is never positive are counted by rows.
    """
    _require_columns(events, ("host_ns", "kind", "code", "count"), "events")
    occurrences = {k.name: 0 for k in EventKind}
    rows = dict(occurrences)
    ordered = events.sort_values("host_ns", kind="stable")
    for (kind, _code), group in ordered.groupby(["kind", "code"], sort=True):
        name = _kind_name(int(kind))
        counts = group["count"].to_numpy(dtype=np.int64)
        rows[name] = rows.get(name, 0) + counts.size
        occurrences[name] = occurrences.get(name, 0) + _occurrences(counts)
    return EventCounts(occurrences, rows)


def _occurrences(counts: np.ndarray) -> int:
    if not (counts > 0).any():
        return int(counts.size)
    step = np.diff(counts)
    return int(1 + np.where(step > 0, step, np.where(step < 0, counts[1:], 0)).sum())


def _kind_name(kind: int) -> str:
    try:
        return EventKind(kind).name
    except ValueError:
        return f"KIND_{kind}"


def _require_columns(table: pd.DataFrame, columns: tuple[str, ...], name: str) -> None:
    if not isinstance(table, pd.DataFrame):
        raise MetricsError(f"{name}: expected a pandas DataFrame, got {type(table).__name__}")
    absent = [c for c in columns if c not in table.columns]
    if absent:
        raise MetricsError(f"{name}: missing column(s) {absent}; has {list(table.columns)}")
