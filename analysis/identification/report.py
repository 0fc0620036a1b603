"""The identification report: Stribeck curves with their data points for both directions (the
paper's Figs 4 and 5), the presliding steps, and Tables 1 and 2 in the paper's units (N, mm/s,
N/(mm/s), N/mm), as Markdown with PNG figures."""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .fit import Identification  # noqa: E402
from .presliding import critical_damping  # noqa: E402
from .result import ci95, row  # noqa: E402
from .stribeck import stribeck  # noqa: E402
from .two_pass import pass_note  # noqa: E402

FIGURES = {"positive": "stribeck_positive.png", "negative": "stribeck_negative.png"}


def stribeck_figure(ident: Identification, direction: str):
    """Steady friction vs velocity: the steady segments and the fitted curve (mm/s, N)."""
    f = ident.stribeck[direction]
    v = np.asarray(f.v)
    grid = np.geomspace(v.min() * 0.8, v.max() * 1.2, 300)
    fig, ax = plt.subplots(figsize=(7, 4.2))
    ax.semilogx(v * 1e3, f.F, "o", ms=4, label="steady segments (eq. 30)")
    ax.semilogx(grid * 1e3, stribeck(grid, f.F_s, f.F_c, f.v_s, f.sigma2), "-",
                label=f"fit: F_s {f.F_s:.2f} N, F_c {f.F_c:.2f} N, v_s {f.v_s * 1e3:.2f} mm/s, "
                      f"σ2 {f.sigma2 * 1e-3:.4f} N/(mm/s)")
    ax.set_xlabel("|v| (mm/s)")
    ax.set_ylabel("|F_fss| (N)")
    ax.set_title(f"Stribeck curve, {direction} direction")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def presliding_figure(ident: Identification):
    """Rest friction against displacement over the presliding steps used (µm, N)."""
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for run in sorted({s.run for s in ident.presliding.steps}):
        steps = [s for s in ident.presliding.steps if s.run == run]
        x = np.concatenate([[0.0], np.cumsum([s.dx for s in steps])]) * 1e6
        ax.plot(x, [steps[0].F1] + [s.F2 for s in steps], "o-", ms=4, label=Path(run).name)
    ax.set_xlabel("x_m − position before the first step (µm)")
    ax.set_ylabel("F_f at rest (N)")
    ax.set_title(f"Presliding steps: σ0 = {ident.presliding.sigma0 * 1e-3:.1f} N/mm")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def _pm(v: float, h: float, scale: float, fmt: str) -> str:
    return f"{v * scale:{fmt}} ± {h * scale:{fmt}}"


def tables(ident: Identification) -> str:
    """Tables 1 and 2 in the paper's layout and units (95 % half-widths after ±)."""
    out = ["**Table 1** — static friction parameters", "",
           "| direction | F_s (N) | F_c (N) | v_s (mm/s) | σ2 (N/(mm/s)) |", "|---|---|---|---|---|"]
    for d, sign in (("positive", 1.0), ("negative", -1.0)):
        r, h = row(ident, d), ci95(ident, d)
        out.append(f"| {d} | {_pm(sign * r['F_s'], h['F_s'], 1, '.4f')} | "
                   f"{_pm(sign * r['F_c'], h['F_c'], 1, '.4f')} | "
                   f"{_pm(sign * r['v_s'], h['v_s'], 1e3, '.3f')} | "
                   f"{_pm(r['sigma2'], h['sigma2'], 1e-3, '.4f')} |")
    out += ["", "**Table 2** — dynamic friction parameters", "",
            "| direction | σ0 (N/mm) | σ1 (N/(mm/s)) | x_s = F_c/σ0 (mm) |", "|---|---|---|---|"]
    for d in ("positive", "negative"):
        r, h = row(ident, d), ci95(ident, d)
        out.append(f"| {d} | {_pm(r['sigma0'], h['sigma0'], 1e-3, '.2f')} | "
                   f"{_pm(r['sigma1'], h['sigma1'], 1e-3, '.4f')} | {ident.x_s(d) * 1e3:.5f} |")
    return "\n".join(out)


def write_report(ident: Identification, out_dir: str | os.PathLike,
                 friction_file: str | None = None) -> Path:
    """``identification.md`` and its figures in ``out_dir``; the report's path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    for d, name in FIGURES.items():
        _save(stribeck_figure(ident, d), out / name)
    _save(presliding_figure(ident), out / "presliding.png")
    v = ident.valve
    text = ["# Friction identification", "",
            f"Runs: {', '.join(ident.runs)}.", "",
            f"Friction file: `{friction_file}`." if friction_file else "", "",
            tables(ident), "",
            f"σ1 from eq. (36), ξ = {ident.xi}, m_m = {v.m_m} kg, k_mk = {v.k_mk:g} N/m; "
            f"F_f = p_L·A_m − k_mk·x_m − F_mk0·sign(x_m) (eq. 30) with A_m = {v.A_m:g} m², "
            f"F_mk0 = {v.F_mk0:g} N.", "",
            step_response_note(ident), "",
            f"Steady segments used: {len(ident.sliding)}; presliding steps used: "
            f"{len(ident.presliding.steps)}.", "",
            ("Steady speeds by sweep pass (pass 2: pass 1's provisional friction fed forward, "
             "or its soft sweep):"),
            "", *(f"- {line}" for line in pass_note(ident.sliding).splitlines()), "",
            "![positive](stribeck_positive.png)", "", "![negative](stribeck_negative.png)", "",
            "![presliding](presliding.png)", ""]
    if ident.skipped:
        text += [f"## Left out ({len(ident.skipped)})", ""] + [f"- {s}" for s in ident.skipped]
    path = out / "identification.md"
    path.write_text("\n".join(text) + "\n")
    return path


def step_response_note(ident: Identification) -> str:
    """σ1 from the step response beside eq. (36)'s, with the damping ratio it implies."""
    step = ident.step_response
    if isinstance(step, str):
        return f"σ1 from the step response: none ({step}); σ1 rests on eq. (36) alone."
    crit = critical_damping(ident.presliding.sigma0, ident.valve)
    xi = {d: (step.sigma1 + f.sigma2) / crit for d, f in ident.stribeck.items()}
    return (f"σ1 from the step response ({step.kicks} open-loop kicks, cross-check): "
            f"{_pm(step.sigma1, step.sigma1_ci, 1e-3, '.4f')} N/(mm/s), i.e. ξ = "
            f"{xi['positive']:.3f} (positive) / {xi['negative']:.3f} (negative) in eq. (36); "
            f"amplifier lag τ = {_pm(step.tau_s, step.tau_ci, 1e3, '.3f')} ms; residual RMS "
            f"{step.rms_residual:.2f}× the noise.")


def _save(fig, path: Path) -> None:
    fig.savefig(path, dpi=110)
    plt.close(fig)
