"""Build the simulated bench's plant model of the fidelity its parameters name."""

from __future__ import annotations

from .api import Plant
from .main_stage import MainStagePlant
from .params import BenchParams, check_params, load_params
from .two_stage import TwoStagePlant


def make_plant(params: BenchParams | None = None, seed: int = 0,
               fidelity: str | None = None) -> Plant:
    """A plant from ``params`` (None = the packaged paper parameters); ``fidelity``
    ("main_stage" or "two_stage") overrides ``params.model.fidelity``; ``seed`` seeds the
    sensor noise."""
    params = load_params() if params is None else check_params(params)
    kind = fidelity or params.model.fidelity
    if kind == "main_stage":
        return MainStagePlant(params, seed)
    if kind == "two_stage":
        return TwoStagePlant(params, seed)
    raise ValueError(f"unknown plant fidelity {kind!r}; expected main_stage or two_stage")
