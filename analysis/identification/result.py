"""The identification's outputs: the friction file the controller loads, and JSON.

The file has the format of :func:`valvebench.controller.laws.friction.load_friction` (SI units, the
negative row signed as the paper's Table 1), plus ``[<row>.ci95]`` tables with the 95 %
confidence half-widths and an ``[identification]`` table naming the runs it came from.
"""

from __future__ import annotations

import datetime
import math
import platform
from pathlib import Path
from typing import Any

from valvebench.daq import __version__

from .fit import Identification
from .toml_text import toml_value
from .two_pass import speeds_by_pass

KEYS = ("F_s", "F_c", "v_s", "sigma0", "sigma1", "sigma2")
UNITS = {"F_s": "N", "F_c": "N", "v_s": "m/s", "sigma0": "N/m", "sigma1": "N*s/m",
         "sigma2": "N*s/m"}
SOURCE = {"F_s": "Stribeck fit (eq. 30)", "F_c": "Stribeck fit (eq. 30)",
          "v_s": "Stribeck fit (eq. 30)", "sigma2": "Stribeck fit (eq. 30)",
          "sigma0": "presliding steps", "sigma1": "eq. (36), xi = {xi}"}


def row(ident: Identification, direction: str) -> dict[str, float]:
    """The six parameters of one direction (magnitudes, SI)."""
    f = ident.stribeck[direction]
    return {"F_s": f.F_s, "F_c": f.F_c, "v_s": f.v_s, "sigma0": ident.presliding.sigma0,
            "sigma1": ident.sigma1[direction], "sigma2": f.sigma2}


def ci95(ident: Identification, direction: str) -> dict[str, float]:
    """95 % confidence half-widths of :func:`row` (same units)."""
    f = ident.stribeck[direction]
    return {**f.ci, "sigma0": ident.presliding.sigma0_ci, "sigma1": ident.sigma1_ci[direction]}


def _num(v: float) -> str:
    return f"{v:.7g}" if math.isfinite(v) else "nan"


def friction_toml(ident: Identification, created: datetime.datetime | None = None) -> str:
    """The friction file's text."""
    created = created or datetime.datetime.now(datetime.timezone.utc)
    lines = ["# LuGre friction of the main spool, identified by `valvebench identify`",
             "# (docs/design.md section 5, paper section 3). SI units; read by",
             "# controller.laws.friction.load_friction. [<row>.ci95]: 95 % confidence half-widths.",
             ""]
    for d in ("positive", "negative"):
        sign = -1.0 if d == "negative" else 1.0
        vals, half = row(ident, d), ci95(ident, d)
        lines.append(f"[{d}]" + ("              # signed as the paper's Table 1" if sign < 0 else ""))
        for k in KEYS:
            v = vals[k] * (sign if k in ("F_s", "F_c", "v_s") else 1.0)
            note = SOURCE[k].format(xi=ident.xi)
            lines.append(f"{k} = {_num(v):<14} # {UNITS[k]}, {note}")
        lines += ["", f"[{d}.ci95]"] + [f"{k} = {_num(half[k])}" for k in KEYS] + [""]
    valve = ident.valve
    lines += ["[identification]",
              f'created_utc = "{created.strftime("%Y-%m-%dT%H:%M:%SZ")}"',
              f'software = "valvebench {__version__}"', f'host = "{platform.node()}"',
              f"runs = {toml_value(list(ident.runs))}",
              f"segments_used = {len(ident.sliding)}", f"segments_left_out = {len(ident.skipped)}",
              f"presliding_steps = {len(ident.presliding.steps)}",
              f"x_s_m = {_num(ident.x_s('positive'))}          # F_c/sigma0 (eq. 32), positive row",
              f"xi = {ident.xi}", *_step_lines(ident),
              f"model = {{ m_m = {_num(valve.m_m)}, k_mk = {_num(valve.k_mk)}, "
              f"F_mk0 = {_num(valve.F_mk0)}, A_m = {_num(valve.A_m)} }}   # kg, N/m, N, m^2 used in eq. (30)/(36)", ""]
    return "\n".join(lines)


def _step_lines(ident: Identification) -> list[str]:
    """The σ1 cross-check from the step response (or why there is none), as TOML lines."""
    step = ident.step_response
    if isinstance(step, str):
        return [f"sigma1_step_response_missing = {toml_value(step)}"]
    return [f"sigma1_step_response = {_num(step.sigma1)}   # N*s/m, cross-check of eq. (36) "
            f"from {step.kicks} kicks",
            f"sigma1_step_response_ci95 = {_num(step.sigma1_ci)}",
            f"amplifier_lag_s = {_num(step.tau_s)}   # fitted with it"]


def write_friction_file(ident: Identification, path: str | Path) -> Path:
    """Write :func:`friction_toml` to ``path``; its path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(friction_toml(ident))
    return path


def as_json(ident: Identification) -> dict[str, Any]:
    """The fitted values (SI), their 95 % half-widths and the data they came from."""
    out: dict[str, Any] = {}
    for d in ("positive", "negative"):
        out[d] = {**row(ident, d), "ci95": ci95(ident, d), "x_s_m": ident.x_s(d),
                  "rms_residual_n": ident.stribeck[d].rms_residual_n,
                  "points": [{"v_m_s": p.v, "F_n": p.F, "run": p.run, "t_s": p.t0}
                             for p in ident.sliding if (p.v > 0) == (d == "positive")]}
    out["presliding_steps"] = [s._asdict() for s in ident.presliding.steps]
    out["runs"] = ident.runs
    out["left_out"] = ident.skipped
    out["steady_speeds_by_pass"] = speeds_by_pass(ident.sliding)  # m/s, per direction and pass
    out["xi"] = ident.xi
    step = ident.step_response
    out["step_response"] = {"reason": step} if isinstance(step, str) else step._asdict()
    out["model"] = ident.valve._asdict()
    return out
