"""Controllers side by side: per-law aggregates over seeds, and the comparison table with the
paper's figures beside (used by ``valvebench simulate``, ``run`` and ``analyse``)."""

from __future__ import annotations

import math
from typing import Any

#: the paper's steady-state error bands (m), docs/design.md section 4
PAPER_BANDS = {"adaptive": (-4.23e-5, 5.91e-5), "feedforward": (-1.51e-4, 0.76e-4)}


#: sliding-quality figures aggregated as their worst (largest) seed
SLIDING_WORST = ("sliding_velocity_error_rms_m_s", "reverse_motion_share", "chatter_amplitude_m",
                 "current_ripple_a", "measured_sliding_velocity_error_rms_m_s",
                 "friction_estimate_error_rms_n")
#: friction-estimation figures aggregated as the seed farthest from the ideal value
ESTIMATE_FARTHEST = {"friction_estimate_error_mean_n": 0.0, "sigma0_hat_ratio": 1.0,
                     "sigma1_hat_ratio": 1.0, "sigma_hat_ratio": 1.0}


def aggregate(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Figures over seeds: envelope of the bands, worst max |e|, RMS of RMS, all lags, the worst
    seed's sliding quality (the chatter frequency is that of the seed with the largest line) and
    friction estimation (the largest F̂_f error RMS; the mean error and the σ̂ ratios farthest
    from 0 and 1). Runs whose bench tripped (a ``tripped`` reason, no metrics) are listed in
    ``tripped`` and left out of the figures, which are absent when every run tripped."""
    tripped = [r for r in runs if "tripped" in r]
    runs = [r for r in runs if "tripped" not in r]
    if not runs:
        return {"seeds": [], "tripped": tripped, "runs": []}

    def band(key: str) -> list[float]:
        return [min(r[key][0] for r in runs), max(r[key][1] for r in runs)]

    def every(key: str) -> list[float]:
        return [x for r in runs for x in r[key]]

    def worst(key: str) -> float | None:
        values = [r[key] for r in runs if r.get(key) is not None]
        return max(values) if values else None

    def farthest(key: str, ideal: float) -> float | None:
        values = [r[key] for r in runs if r.get(key) is not None]
        return max(values, key=lambda v: abs(v - ideal)) if values else None

    chatter = max(runs, key=lambda r: r.get("chatter_amplitude_m") or 0.0)

    return {
        "seeds": [r["seed"] for r in runs], "ground_truth": all(r["ground_truth"] for r in runs),
        "error_band_m": band("error_band_m"),
        "error_rms_m": math.sqrt(sum(r["error_rms_m"] ** 2 for r in runs) / len(runs)),
        "error_max_abs_m": max(r["error_max_abs_m"] for r in runs),
        "error_p1_m": min(r["error_p1_m"] for r in runs),
        "error_p99_m": max(r["error_p99_m"] for r in runs),
        "measured_error_band_m": band("measured_error_band_m"),
        "measured_error_rms_m": math.sqrt(sum(r["measured_error_rms_m"] ** 2 for r in runs)
                                          / len(runs)),
        "dead_zone_lag_s": every("dead_zone_lag_s"),
        "reversal_dwell_s": every("reversal_dwell_s"),
        **{key: worst(key) for key in SLIDING_WORST},
        **{key: farthest(key, ideal) for key, ideal in ESTIMATE_FARTHEST.items()},
        "chatter_freq_hz": chatter.get("chatter_freq_hz"),
        "runs": runs,
        "tripped": tripped,
    }


def lags_after(run: dict[str, Any], settle_s: float) -> list[float]:
    """One run's dead-zone lags (s) whose passage ended after ``settle_s`` (s): the passages
    issue #14's lag target counts."""
    return [lag for lag, t in zip(run["dead_zone_lag_s"], run["dead_zone_t_s"]) if t > settle_s]


def format_table(result: dict[str, Any]) -> str:
    """A human-readable comparison (µm, ms), the paper's simulated bands beside."""
    head = (f"{'law':<12} {'true band [µm]':>18} {'max|e| µm':>9} {'rms µm':>7} "
            f"{'measured band [µm]':>20} {'dz lag max ms':>13} {'dwell max ms':>12} "
            f"{'paper band [µm]':>17} {'v err mm/s':>10} {'reverse %':>9} {'chatter':>14} "
            f"{'F̂_f err N':>9} {'σ̂0/σ0':>6}")
    lines = [head, "-" * len(head)]
    for law, r in result.items():
        if not r["runs"]:
            lines.append(f"{law:<12} {'every run tripped the bench':>28}")
            continue
        paper = PAPER_BANDS.get(law)
        lines.append(
            f"{law:<12} {_band(r['error_band_m']):>18} {r['error_max_abs_m'] * 1e6:>9.1f} "
            f"{r['error_rms_m'] * 1e6:>7.2f} {_band(r['measured_error_band_m']):>20} "
            f"{_max_ms(r['dead_zone_lag_s']):>13} {_max_ms(r['reversal_dwell_s']):>12} "
            f"{_band(paper) if paper else '—':>17} {_scaled(r.get('sliding_velocity_error_rms_m_s'), 1e3, 3):>10} "
            f"{_scaled(r.get('reverse_motion_share'), 1e2, 1):>9} {_chatter(r):>14} "
            f"{_scaled(r.get('friction_estimate_error_rms_n'), 1.0, 1):>9} "
            f"{_scaled(r.get('sigma0_hat_ratio'), 1.0, 2):>6}")
    seeds = sorted({s for r in result.values() for s in r["seeds"]
                    + [t["seed"] for t in r.get("tripped", ())]})
    lines.append(f"seeds {seeds[0]}..{seeds[-1]} ({len(seeds)}); true error from the bench's "
                 "ground truth after the settling window; sliding (|v_ref| > 1 mm/s, outside the "
                 "centre band): velocity error RMS, share moving against the reference, the "
                 "position error's dominant line above 20 Hz, the friction estimate's error RMS after "
                 "10 s (worst seed); the final σ̂0 over the true σ0 (seed farthest from 1)")
    lines += [f"tripped: {law} seed {t['seed']}: {t['tripped']}"
              for law, r in result.items() for t in r.get("tripped", ())]
    return "\n".join(lines)


def _scaled(value: float | None, scale: float, digits: int) -> str:
    return "—" if value is None else f"{value * scale:.{digits}f}"


def _chatter(r: dict[str, Any]) -> str:
    amp, freq = r.get("chatter_amplitude_m"), r.get("chatter_freq_hz")
    return "—" if amp is None or freq is None else f"{amp * 1e6:.1f} µm@{freq:.0f}Hz"


def _band(b) -> str:
    return f"[{b[0] * 1e6:+.1f}, {b[1] * 1e6:+.1f}]"


def _max_ms(values: list[float]) -> str:
    return f"{max(values) * 1e3:.1f}" if values else "—"
