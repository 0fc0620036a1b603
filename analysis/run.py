"""A run's tables → its metrics: the one place where the controller comparison's figures
(``valvebench simulate --json``) and the batch analysis of archives come from.

Tables are DataFrames with the wire field names, one row per message: ``state``
(:class:`~daq.wire.ControllerState`), ``sample`` (:class:`~daq.wire.BenchSample`) and, from a
simulated bench, ``truth`` (:class:`~daq.wire.SimTruth`). They are joined on the bench stamp.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd

from analysis.metrics import summarise, summarise_friction_estimate
from analysis.spec import STATE_SIGNALS, TRUTH_SIGNALS, MetricOptions

#: the wire fields :func:`run_tables_to_signals` reads, per channel
SIGNAL_FIELDS = {"sample": ["seq", "stamp_ns", "position_m", "pilot_current_a"],
                 "state": ["sample_seq", "stamp_ns", *STATE_SIGNALS.values()],
                 "truth": ["stamp_ns", *TRUTH_SIGNALS.values()]}


def run_tables_to_signals(state: pd.DataFrame, sample: pd.DataFrame,
                          truth: pd.DataFrame | None = None) -> pd.DataFrame:
    """One row per answered sample, indexed by run time (s): the :data:`STATE_SIGNALS` (x_ref,
    v_ref, v̂, the friction estimate and σ̂), x_meas, the measured pilot current (A) and, with
    ground truth, the :data:`TRUTH_SIGNALS` (x_true, v_true, the true friction and σ)."""
    st = _unique(state, "sample_seq").set_index("stamp_ns")
    out = pd.DataFrame({col: st[f] for col, f in STATE_SIGNALS.items() if f in st})
    smp = _unique(sample, "seq").set_index("stamp_ns")
    out["x_meas"] = smp["position_m"]
    out["current"] = smp["pilot_current_a"]
    if truth is not None and len(truth):
        tr = _unique(truth, "stamp_ns").set_index("stamp_ns")
        for col, f in TRUTH_SIGNALS.items():
            if f in tr:
                out[col] = tr[f]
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
    (``measured_*``). Without ground truth the unprefixed keys are the measured ones. The
    friction estimation's figures (:func:`~analysis.metrics.summarise_friction_estimate`:
    ``friction_estimate_*``, ``sigma*_hat_ratio``) are in neither variant: the law's
    estimate against the bench's truth, None without one of them."""
    kw = dict(dead_band_m=opts.dead_band_m, dwell_threshold_m_s=opts.dwell_threshold_m_s,
              settle_s=opts.settle_s, v_ref=signals["v_ref"], current_a=signals.get("current"))
    measured = summarise(signals["x_ref"], signals["x_meas"], v_hat=signals["v_hat"], **kw)
    has_truth = "x_true" in signals and signals["x_true"].notna().all()
    main = summarise(signals["x_ref"], signals["x_true"], v_hat=signals["v_true"], **kw) \
        if has_truth else measured
    return {**main, "ground_truth": bool(has_truth),
            **{f"measured_{k}": v for k, v in measured.items()},
            **_estimation(signals, opts, has_truth)}


def _estimation(signals: pd.DataFrame, opts: MetricOptions, has_truth: bool) -> dict[str, Any]:
    """The friction estimation's figures (F̂_f against the truth; final σ̂ over the true σ)."""
    last = signals.iloc[-1]

    def final(col: str) -> float:
        return float(last.get(col, math.nan))

    nan = pd.Series(math.nan, index=signals.index)
    return summarise_friction_estimate(
        signals["x_ref"], signals["v_ref"], signals.get("f_hat", nan),
        signals["f_true"] if has_truth and "f_true" in signals else None,
        dead_band_m=opts.dead_band_m,
        estimates=(final("s0_hat"), final("s1_hat"), final("s_hat")),
        truth=(final("sigma0"), final("sigma1"), final("sigma2")) if has_truth else (math.nan,) * 3,
        settle_s=opts.estimate_settle_s)


def json_safe(value: Any) -> Any:
    """``value`` with every non-finite float replaced by None (strict JSON)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    return value
