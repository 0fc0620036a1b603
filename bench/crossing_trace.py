"""Traces of one centre crossing under the preload, the smooth adaptive law with and without its
crossing plan (docs/controller-tuning.md section 14): position against the reference, the
error, the spool's true velocity, the bench's friction against the law's estimate.

    python bench/crossing_trace.py [--seed 0] [--duration 8] [--out docs/figures/crossing.png]

Both runs are offline (``valvebench simulate``'s path) on the nominal paper bench; the one
without the plan uses ``controller/tuning_smooth.toml`` with its ``[*.crossing]`` tables
removed. The window is the first crossing after the settling window.
"""

from __future__ import annotations

import argparse
import re
import tempfile
from importlib import resources
from pathlib import Path

import numpy as np

from valvebench.controller.compare import Scenario, run_tables

WINDOW_S = (-0.03, 0.12)  # around the reference's zero crossing (s)


def without_plan(folder: Path) -> Path:
    """The smooth tuning file with its crossing tables cut out, written into ``folder`` (its
    base stays the packaged default; the files it names, relative to it, point back into the
    package)."""
    package = resources.files("valvebench.controller")
    text = (package / "tuning_smooth.toml").read_text()
    text = re.sub(r'(_file\s*=\s*)"([^"/]+)"',
                  lambda m: f'{m.group(1)}"{Path(str(package / m.group(2))).as_posix()}"', text)
    out = folder / "smooth_without_plan.toml"
    out.write_text(re.sub(r"\[(adaptive|feedforward)\.crossing\][^\[]*", "", text))
    return out


def crossing_window(seed: int, duration_s: float, tuning: str) -> dict[str, np.ndarray]:
    """The traces around the first zero crossing after 2 s (t from the crossing, s; SI)."""
    t = run_tables(Scenario(laws=("adaptive",), duration_s=duration_s, tuning=tuning),
                   "adaptive", seed)
    st = t.state.set_index("stamp_ns")
    truth = t.truth.set_index("stamp_ns").reindex(st.index)
    time_s = (st.index.to_numpy() - st.index[0]) * 1e-9
    xr = st["x_ref_m"].to_numpy()
    k = next(i for i in np.where(np.diff(np.sign(xr)) != 0)[0] if time_s[i] > 2.0)
    tc = time_s[k]
    sel = (time_s >= tc + WINDOW_S[0]) & (time_s <= tc + WINDOW_S[1])
    return {"t": time_s[sel] - tc, "x_ref": xr[sel], "x": truth["position_m"].to_numpy()[sel],
            "v": truth["velocity_m_s"].to_numpy()[sel], "v_ref": st["v_ref_m_s"].to_numpy()[sel],
            "f": truth["friction_n"].to_numpy()[sel], "f_hat": st["friction_hat_n"].to_numpy()[sel]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--duration", type=float, default=8.0, help="run length (s)")
    ap.add_argument("--out", default="docs/figures/crossing.png")
    args = ap.parse_args()
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with tempfile.TemporaryDirectory() as tmp:
        runs = {"without the plan (section 13)": crossing_window(
                    args.seed, args.duration, str(without_plan(Path(tmp)))),
                "with the plan (sections 14, 23)": crossing_window(args.seed, args.duration, "smooth")}
    fig, ax = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
    for (name, r), colour in zip(runs.items(), ("tab:red", "tab:blue")):
        ms = r["t"] * 1e3
        ax[0].plot(ms, r["x"] * 1e6, color=colour, label=f"x, {name}")
        ax[1].plot(ms, (r["x"] - r["x_ref"]) * 1e6, color=colour, label=name)
        ax[2].plot(ms, r["v"] * 1e3, color=colour, label=name)
        ax[3].plot(ms, r["f"], color=colour, label=f"bench, {name}")
        ax[3].plot(ms, r["f_hat"], color=colour, ls="--", label=f"law's estimate, {name}")
        print(f"{name}: max |e| {np.abs(r['x'] - r['x_ref']).max() * 1e6:.1f} µm, "
              f"max |v| {np.abs(r['v']).max() * 1e3:.1f} mm/s in the window")
    ax[0].plot(ms, r["x_ref"] * 1e6, "k:", label="x_ref (the test profile)")
    ax[2].plot(ms, r["v_ref"] * 1e3, "k:", label="v_ref")
    for a, label in zip(ax, ("position (µm)", "error x − x_ref (µm)", "velocity (mm/s)",
                             "friction (N)")):
        a.set_ylabel(label)
        a.grid(alpha=0.3)
        a.legend(fontsize=7, loc="best")
    ax[0].set_ylim(-300, 300)
    ax[-1].set_xlabel(f"t − the reference's zero crossing (ms); seed {args.seed}, nominal bench")
    fig.suptitle("The smooth adaptive law at a centre crossing under the 50 N preload")
    fig.tight_layout()
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90)
    print(f"figure: {out}")


if __name__ == "__main__":
    main()
