"""The control loop never sends a non-finite command: it releases the bench and says why."""

from __future__ import annotations

import math

from valvebench.controller.setup import load_named_profile, make_loop
from valvebench.daq.wire import BenchSample, BenchStatus


def _sample(seq: int, position_m: float, enabled: bool = True) -> BenchSample:
    status = int(BenchStatus.ENABLED) if enabled else 0
    return BenchSample(seq, seq * 1_000_000, None, 0, position_m, 2.5e6, 2.5e6, 0.0, seq % 256,
                       status)


def test_a_non_finite_command_releases_the_bench_instead():
    """A NaN position reaching the filter (no daq sends one; a law or estimate gone NaN gives
    the same): 0 A with the amplifier disabled, the run over, the reason kept."""
    for law in ("pid", "feedforward", "adaptive"):
        loop = make_loop(law, load_named_profile("paper_sine"))
        first, _ = loop.answer(_sample(1, 0.0, enabled=False))
        assert first.enable and loop.failure is None
        command, state = loop.answer(_sample(2, math.nan))
        assert (command.current_a, command.enable, state) == (0.0, False, None)
        assert loop.finished and "non-finite command for sample 2" in loop.failure
        assert law in loop.failure
        again, _ = loop.answer(_sample(3, 0.0))  # released: stays released
        assert not again.enable and math.isfinite(again.current_a)
