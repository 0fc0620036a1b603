"""The simulated amplifier's timing (daq/sim/cycle.py): a command drives the plant from the
bench's command delay after the sample it answers, one period by default."""

from __future__ import annotations

import pytest

from valvebench.daq.sim.cycle import BenchCycle
from valvebench.daq.sim.params import BenchParams
from valvebench.daq.sim.plant import make_plant

T = 1e-3
COMMANDS = (0.4, 1.2, -0.8, 0.9, 0.0)  # A: each answers the cycle's sample


def driven(paper: BenchParams, delay_s: float | None) -> list[tuple[float, float]]:
    """(position m, velocity m/s) of the truth after each cycle, answering every sample."""
    cycle = BenchCycle(make_plant(paper), T, delay_s=delay_s)
    out = []
    for k, current in enumerate(COMMANDS):
        cycle.take_command({"CurrentDemand": current, "Enable": 1, "AnswersAlive": k})
        cycle.advance()
        t = cycle.truth()
        out.append((t.position_m, t.velocity_m_s))
    return out


def by_hand(paper: BenchParams, delay_s: float) -> list[tuple[float, float]]:
    """The same plant stepped piecewise: the previous answer for delay_s, then this one."""
    plant, held, out = make_plant(paper), 0.0, []
    for current in COMMANDS:
        plant.step(held, held != 0.0, delay_s)
        if delay_s < T:
            plant.step(current, True, T - delay_s)
        held = current
        t = plant.truth()
        out.append((t.position_m, t.velocity_m_s))
    return out


@pytest.mark.parametrize("delay_s", [T, 0.3e-3, 0.05e-3])
def test_a_command_drives_the_plant_from_the_delay_after_its_sample(paper, delay_s):
    assert driven(paper, delay_s) == by_hand(paper, delay_s)


def test_the_default_is_the_next_cycle_boundary_and_a_shorter_delay_answers_sooner(paper):
    default = driven(paper, None)
    assert default == driven(paper, T)
    sooner = driven(paper, 0.3e-3)
    assert abs(sooner[1][1]) > abs(default[1][1])  # each answer acts 0.7 ms sooner


@pytest.mark.parametrize("delay_s", [0.0, -1e-4, 1.5e-3])
def test_a_delay_outside_one_period_is_refused(paper, delay_s):
    with pytest.raises(ValueError, match=r"command delay .* not within \(0, 0.001\] s"):
        BenchCycle(make_plant(paper), T, delay_s=delay_s)
