"""The control loop never sends a non-finite command: it releases the bench and says why. A
loop that bangs the current between its limits trips the bench's saturation guard. A run that
starts with the spool off the profile's start blends into it (a bumpless start)."""

from __future__ import annotations

import math

import pytest

from valvebench.analysis.comparison import aggregate, format_table, lags_after
from valvebench.controller.compare import Scenario, run_one
from valvebench.controller.errors import BenchTrip, RunFailure
from valvebench.controller.profiles import START_SPEED_M_S, START_TOLERANCE_M, bumpless_start
from valvebench.controller.setup import load_named_profile, make_loop
from valvebench.controller.simulate import run_offline
from valvebench.daq.cli import main
from valvebench.daq.config import load_bench_config
from valvebench.daq.sim.params import load_params
from valvebench.daq.sim.plant import make_plant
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


def _steps(tmp_path, name: str, level_m: float, at_s: float, duration_s: float,
           rise_s: float = 0.1) -> str:
    """A steps profile file: from 0 to ``level_m`` (m) at ``at_s`` (s), rising in ``rise_s``."""
    path = tmp_path / f"{name}.toml"
    path.write_text(f'[profile]\nkind = "steps"\nlevels = [[{at_s}, {level_m}]]\n'
                    f'rise_s = {rise_s}\nduration_s = {duration_s}\n')
    return str(path)


@pytest.fixture
def fast_step(tmp_path):
    """A 3 mm position step in 1 ms at 0.05 s, held to 0.8 s."""
    return _steps(tmp_path, "step", 3.0e-3, 0.05, 0.8, rise_s=1.0e-3)


def test_a_saturated_limit_cycle_trips_the_bench_and_a_loop_that_holds_the_step_does_not(
        fast_step):
    """The stiff PID (the default's PID, docs/controller-tuning.md section 20) bangs the spool
    between the ±2 A limits after the step; the default's feed-forward holds it."""
    with pytest.raises(BenchTrip, match=r"pid: the bench tripped at sample \d+ \(0\.\d+ s\): "
                                        r"the current was at its ±2 A limit for 0\.126 s of the last "
                                        r"0\.2\d\d s") as err:
        run_offline(make_loop("pid", load_named_profile(fast_step)),
                    make_plant(load_params(), seed=0), load_bench_config())
    assert isinstance(err.value, RunFailure) and isinstance(err.value, RuntimeError)
    held = run_offline(make_loop("feedforward", load_named_profile(fast_step)),
                       make_plant(load_params(), seed=0), load_bench_config())
    assert abs(held.truth["position_m"].iloc[-1] - 3.0e-3) < 1e-4


def test_simulate_reports_the_trip_and_fails(fast_step, capsys):
    assert main(["simulate", "--laws", "pid", "--profile", fast_step]) == 1
    out = capsys.readouterr()
    assert "pid           every run tripped the bench" in out.out
    assert "tripped: pid seed 0: pid: the bench tripped at sample 221 (0.221 s)" in out.out
    assert "error: 1 run(s) tripped the bench" in out.err


def test_the_bumpless_start_begins_at_the_spool_and_ends_on_the_profile():
    profile = load_named_profile("steps")
    assert bumpless_start(profile, START_TOLERANCE_M) is None  # a fresh bench: no blend
    blend = bumpless_start(profile, 2.9e-3)
    assert blend.sample(0.0) == (2.9e-3, 0.0, 0.0)  # where the spool is, at rest
    assert blend.sample(blend.duration_s) == (0.0, 0.0, 0.0)
    peak = max(abs(blend.sample(k * blend.duration_s / 100)[1]) for k in range(101))
    assert peak == pytest.approx(START_SPEED_M_S, rel=1e-3)
    loop = make_loop("pid", profile)
    loop.answer(_sample(1, 2.9e-3, enabled=False))
    _, state = loop.answer(_sample(2, 2.9e-3))
    assert (state.x_ref_m, state.v_ref_m_s) == (2.9e-3, 0.0)


def test_a_run_after_a_run_starts_where_the_spool_was_left_without_a_trip(tmp_path):
    """The first run leaves the spool at 2.9 mm (in lock-step the bench waits between runs;
    on a real bench the centring springs do not overcome the stiction there). Without the
    blend the stiff PID saturates on that step and trips the bench at 0.15 s."""
    plant, bench = make_plant(load_params(), seed=0), load_bench_config()
    run_offline(make_loop("feedforward", load_named_profile(_steps(tmp_path, "a", 2.9e-3, 0.05,
                                                                       0.5))), plant, bench)
    then = run_offline(make_loop("pid", load_named_profile(_steps(tmp_path, "b", 1e-3, 2.4, 3.0))),
                       plant, bench)
    x = then.truth["position_m"].to_numpy()
    assert abs(x[0] - 2.9e-3) < 2e-5 and abs(x[-1] - 1e-3) < 2e-5
    assert abs(then.state["error_m"]).max() < 2e-4  # the step it was: 2.9 mm


def test_the_lags_after_the_settling_window_are_those_of_later_passages():
    """``lags_after`` (issue #14's lag target, bench/controller_study.py): a passage counts when
    the reference left the band after the window; start-up passages do not."""
    run = {"dead_zone_lag_s": [0.030, 0.006, 0.007], "dead_zone_t_s": [0.4, 3.1, 13.1]}
    assert lags_after(run, 2.0) == [0.006, 0.007]
    assert lags_after(run, 20.0) == []


def test_a_study_goes_on_past_a_tripped_seed_and_lists_it(tmp_path):
    """``compare`` (``simulate``, ``bench/controller_study.py``): a run whose bench tripped is
    kept out of the figures and listed with its reason, and the other seeds still count."""
    held = run_one(Scenario(laws=("feedforward",), profile=_steps(tmp_path, "c", 1e-3, 0.5, 3.0)),
                   "feedforward", 0)
    tripped = {"law": "feedforward", "seed": 1, "tripped": "feedforward: the bench tripped at …"}
    result = aggregate([held, tripped])
    assert result["seeds"] == [0] and result["tripped"] == [tripped]
    assert result["error_max_abs_m"] == held["error_max_abs_m"] and result["runs"] == [held]
    table = format_table({"feedforward": result, "pid": aggregate([{**tripped, "law": "pid"}])})
    assert "seeds 0..1 (2)" in table and "pid           every run tripped the bench" in table
    assert "tripped: feedforward seed 1: feedforward: the bench tripped at …" in table
