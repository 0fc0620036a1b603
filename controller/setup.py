"""Build a :class:`ControlLoop` from names: law, tuning file, profile, bench fidelity."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from valvebench.controller import actuator
from valvebench.controller.loop import ControlLoop, LoopConfig
from valvebench.controller.actuator import Actuator
from valvebench.controller.choices import ALL_LAWS, FIDELITIES, default_tuning
from valvebench.controller.profiles import Profile, ProfileError, load_profile
from valvebench.controller.tuning import Tuning, load_tuning, make_law


def profile_path(name_or_path: str) -> Path:
    """A packaged profile by name (``controller/profiles/NAME.toml``) or a file path."""
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.exists():
        return path
    packaged = resources.files("valvebench.controller").joinpath("profiles", f"{name_or_path}.toml")
    if not packaged.is_file():
        names = sorted(p.name[:-5] for p in resources.files("valvebench.controller").joinpath(
            "profiles").iterdir() if p.name.endswith(".toml"))
        raise ProfileError(f"profile {name_or_path!r}: no such file or packaged profile "
                           f"(packaged: {', '.join(names)})")
    return Path(str(packaged))


def make_actuator(tuning: Tuning, fidelity: str) -> Actuator:
    """The actuator map for a bench fidelity (``main_stage`` or ``two_stage``)."""
    if fidelity == "main_stage":
        return Actuator(actuator.main_stage_current, tuning.main_stage_map, actuator.MapState())
    if fidelity == "two_stage":
        return Actuator(actuator.two_stage_current, tuning.two_stage_map, actuator.MapState())
    raise ValueError(f"unknown bench fidelity {fidelity!r}; expected one of {FIDELITIES}")


def make_loop(law: str, profile: Profile, tuning: Tuning | None = None,
              fidelity: str = "main_stage") -> ControlLoop:
    """A fresh loop for ``law`` (``pid``, ``feedforward``, ``adaptive`` or ``identify``).

    The spool's EKF (``[estimator] model = "lugre"``) filters only for the laws that carry the
    friction model it predicts with, on the main-stage bench. The PID baseline, which has none,
    filters with the constant-velocity filter of the same tuning: on the EKF a bench whose
    friction is off the model's fooled it (a slip the model held stuck; a ±3 mm limit cycle,
    docs/controller-tuning.md section 19). A two-stage bench's force is its pressure loop's,
    not the main-stage map's that the EKF predicts with."""
    tuning = tuning or load_tuning(default_tuning(fidelity))
    if law not in ALL_LAWS:
        raise ValueError(f"unknown law {law!r}; expected one of {', '.join(ALL_LAWS)}")
    estimator = tuning.identify.estimator if law == "identify" else tuning.estimator
    if law == "pid" or fidelity != "main_stage":
        estimator = estimator._replace(spool=None)  # see the docstring
    return ControlLoop(LoopConfig(make_law(law, tuning), profile, make_actuator(tuning, fidelity),
                                  estimator, tuning.period_s, tuning.lead_s))


def load_named_profile(name_or_path: str, seed: int | None = None,
                       duration_s: float | None = None) -> Profile:
    profile = load_profile(profile_path(name_or_path), seed=seed)
    return profile if duration_s is None else profile._replace(duration_s=duration_s)
