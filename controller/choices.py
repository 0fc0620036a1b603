"""The names the command lines offer: control laws, packaged tunings, bench fidelities and the
default profile.

Kept free of numpy, scipy and filterpy (this module imports nothing of the controller), so that
a subcommand's options, their defaults and choices, cost nothing to build: ``valvebench
--help`` loads every subcommand's parser.
"""

from __future__ import annotations

from pathlib import Path

_HERE = Path(__file__).parent
#: packaged tunings by name: the stiff loops of the first studies (tuning.toml, which chatter
#: while they slide) and the smooth loops laid over them (docs/controller-tuning.md 13-19)
PACKAGED = {"stiff": _HERE / "tuning.toml", "smooth": _HERE / "tuning_smooth.toml"}
DEFAULT_TUNING = "smooth"  # without --tuning (docs/controller-tuning.md section 19)
LAWS = ("pid", "feedforward", "adaptive")  # the controller comparison
ALL_LAWS = (*LAWS, "identify")  # + the PID that runs the friction identification
FIDELITIES = ("main_stage", "two_stage")  # the bench fidelity, selects the actuator map
DEFAULT_PROFILE = "paper_sine_random_phase"


def default_tuning(fidelity: str = "main_stage") -> str:
    """The packaged tuning used without --tuning on a bench of this fidelity: the smooth loops
    were designed on the main-stage bench; behind the two-stage bench's pressure loop they are
    not stable (0.67-0.75 mm, docs/controller-tuning.md section 19), the stiff ones are."""
    return DEFAULT_TUNING if fidelity == "main_stage" else "stiff"
