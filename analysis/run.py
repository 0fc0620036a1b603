"""A run's tables → its metrics: the one place where the controller comparison's figures
(``valvebench simulate --json``) and the batch analysis of archives come from.

Tables are DataFrames with the wire field names, one row per message: ``state``
(:class:`~daq.wire.ControllerState`), ``sample`` (:class:`~daq.wire.BenchSample`) and, from a
simulated bench, ``truth`` (:class:`~daq.wire.SimTruth`). They are joined on the bench stamp.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from analysis.metrics import summarise


#: the wire fields :func:`run_tables_to_signals` reads, per channel
SIGNAL_FIELDS = {"sample": ["seq", "stamp_ns", "position_m", "pilot_current_a"],
                 "state": ["sample_seq", "stamp_ns", "x_ref_m", "v_ref_m_s", "v_hat_m_s"],
                 "truth": ["stamp_ns", "position_m", "velocity_m_s"]}


@dataclass(frozen=True)
class MetricOptions:
    dead_band_m: float = 50e-6  # centre dead band half width d (m)
    dwell_threshold_m_s: float = 1e-4  # |v| below this counts as stuck (m/s)
    settle_s: float = 2.0  # transient excluded from the error band (s)


def run_tables_to_signals(state: pd.DataFrame, sample: pd.DataFrame,
                          truth: pd.DataFrame | None = None) -> pd.DataFrame:
    """One row per answered sample, indexed by run time (s): x_ref, v_ref, x_meas, v_hat, the
    measured pilot current (A) and, with ground truth, x_true and v_true."""
    st = _unique(state, "sample_seq").set_index("stamp_ns")
    out = pd.DataFrame({"x_ref": st["x_ref_m"], "v_ref": st["v_ref_m_s"],
                        "v_hat": st["v_hat_m_s"]})
    smp = _unique(sample, "seq").set_index("stamp_ns")
    out["x_meas"] = smp["position_m"]
    out["current"] = smp["pilot_current_a"]
    if truth is not None and len(truth):
        tr = _unique(truth, "stamp_ns").set_index("stamp_ns")
        out["x_true"] = tr["position_m"]
        out["v_true"] = tr["velocity_m_s"]
    out = out.dropna(subset=["x_meas"]).sort_index()
    out.index = (out.index - out.index[0]) * 1e-9
    out.index.name = "t_s"
    return out


def _unique(table: pd.DataFrame, key: str) -> pd.DataFrame:
    """``table`` without repeated ``key`` values (a recorder may see a message twice); the
    common case, strictly increasing keys, costs one vectorised check."""
    values = table[key].to_numpy()
    if len(values) < 2 or bool(np.all(values[1:] > values[:-1])):
        return table
    return table.drop_duplicates(key)


def run_metrics(signals: pd.DataFrame, opts: MetricOptions = MetricOptions()) -> dict[str, Any]:
    """The comparison figures of one run: on the true position where there is ground truth
    (``error_*``, ``dead_zone_*``, ``reversal_*``), and on the measured position
    (``measured_*``). Without ground truth the unprefixed keys are the measured ones."""
    kw = dict(dead_band_m=opts.dead_band_m, dwell_threshold_m_s=opts.dwell_threshold_m_s,
              settle_s=opts.settle_s, v_ref=signals["v_ref"], current_a=signals.get("current"))
    measured = summarise(signals["x_ref"], signals["x_meas"], v_hat=signals["v_hat"], **kw)
    has_truth = "x_true" in signals and signals["x_true"].notna().all()
    main = summarise(signals["x_ref"], signals["x_true"], v_hat=signals["v_true"], **kw) \
        if has_truth else measured
    return {**main, "ground_truth": bool(has_truth),
            **{f"measured_{k}": v for k, v in measured.items()}}


def json_safe(value: Any) -> Any:
    """``value`` with every non-finite float replaced by None (strict JSON)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    return value
