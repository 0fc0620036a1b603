"""The two-pass sweep's pieces on synthetic data (quick): the provisional fit where the checked
one refuses, pass 2's speeds inside pass 1's gaps, the files pass 2 runs with, and which pass
a steady speed came from."""

import numpy as np
import pytest

from valvebench.analysis.identification.errors import IdentificationError
from valvebench.analysis.identification.stribeck import fit_direction, provisional_fit
from valvebench.analysis.identification.fit import Gathered
from valvebench.analysis.identification.two_pass import (GAP_RATIO, PASS2, SOFT, STEP_RATIO,
                                                         pass2_speeds, pass_of, plan,
                                                         speeds_by_pass, unsteady_speeds,
                                                         write_pass2)
from valvebench.controller.laws.friction import PAPER, load_friction
from valvebench.controller.profiles import load_profile
from valvebench.controller.setup import profile_path
from valvebench.controller.tuning import load_tuning

from .test_fit import POS, points

SWEEP = [0.5e-3, 0.65e-3, 0.8e-3, 1.0e-3, 1.3e-3, 1.6e-3, 2.0e-3, 2.5e-3, 3.2e-3, 5.0e-3, 8.0e-3,
         12.5e-3, 16.0e-3, 20.0e-3, 25.0e-3, 32.0e-3, 40.0e-3]  # the packaged identify_sweep


def test_the_provisional_fit_is_the_least_squares_fit_the_checks_refuse() -> None:
    pts = points(POS, [0.5e-3, 0.8e-3, 1.3e-3, 25e-3, 32e-3, 40e-3], noise=1.0, seed=2)
    with pytest.raises(IdentificationError, match="v_s.* not determined"):
        fit_direction(pts, "positive")
    prov = provisional_fit(pts, "positive")
    assert prov.ci["v_s"] > 0.10 * prov.v_s  # what the checks refuse it for
    exact = provisional_fit(points(POS, SWEEP), "positive")
    assert (exact.F_s, exact.F_c, exact.v_s, exact.sigma2) == pytest.approx(POS, rel=1e-5)
    assert exact == fit_direction(points(POS, SWEEP), "positive")  # the same fit when it passes
    with pytest.raises(IdentificationError, match="needs 4"):
        provisional_fit(points(POS, [1e-3])[:3], "positive")


def test_pass_two_sweeps_a_fine_grid_inside_the_gaps_of_either_direction_only() -> None:
    pos = [v for v in SWEEP if not 3.2e-3 < v < 16e-3]  # gap 3.2..16 mm/s
    neg = [v for v in SWEEP if not 1.3e-3 < v < 20e-3]  # gap 1.3..20 mm/s
    sliding = points(POS, pos) + points(POS, neg, sign=-1.0)
    speeds = pass2_speeds(sliding, max(SWEEP))
    assert 1.3e-3 < min(speeds) < 1.3e-3 * STEP_RATIO**1.2
    assert 20e-3 / STEP_RATIO**1.2 < max(speeds) < 20e-3
    ratios = np.diff(np.log(speeds))
    assert np.allclose(ratios, np.log(STEP_RATIO))  # one geometric grid, no duplicates
    assert pass2_speeds(points(POS, SWEEP) + points(POS, SWEEP, sign=-1.0), 40e-3) == []
    assert max(b / a for a, b in zip(SWEEP, SWEEP[1:])) < GAP_RATIO  # pass 1's own spacing
    assert max(pass2_speeds(sliding, 8e-3)) <= 8e-3


def test_pass_two_files_load_as_the_controller_reads_them(tmp_path) -> None:
    plan = write_pass2(tmp_path, PAPER, [4e-3, 6e-3], profile_path("identify_sweep"))
    assert load_friction(plan.friction_file) == PAPER  # repr round-trips every float
    assert "PROVISIONAL" in plan.friction_file.read_text()
    sweep, again = load_profile(profile_path("identify_sweep")), load_profile(plan.profile_file)
    assert again.name == PASS2 and 0 < again.duration_s < sweep.duration_s
    law = load_tuning(overrides=plan.overrides()).identify.law
    assert law.friction == load_friction(plan.friction_file)
    assert law._replace(friction=None) == load_tuning().identify.law  # only the feed-forward
    soft = plan._replace(k_p=1e5)
    law = load_tuning(overrides=soft.overrides()).identify.law
    assert law.pid.k_p == 1e5 and law.friction == PAPER
    plain = load_tuning().identify.law
    assert law._replace(friction=None, pid=law.pid._replace(k_p=plain.pid.k_p)) == plain
    assert load_tuning(overrides=soft.overrides(feedforward=False)).identify.law.friction is None


def test_without_a_provisional_model_pass_two_first_sweeps_the_unsteady_speeds_softly(
        tmp_path) -> None:
    """Like random bench 15's pass 1: steady only at 0.5-1 mm/s (positive) and 0.5-0.65 mm/s
    (negative; 3 segments, too few for even a provisional fit of that direction)."""
    from valvebench.analysis.identification.valve import valve_from
    from valvebench.daq.config import load_bench_config

    sliding = points(POS, SWEEP[:4]) + points(POS, SWEEP[:2], sign=-1.0)[1:4]
    assert unsteady_speeds(sliding, SWEEP) == SWEEP[2:]  # 0.8, 1 mm/s: steady one way only
    assert unsteady_speeds(points(POS, SWEEP) + points(POS, SWEEP, sign=-1.0), SWEEP) == []
    valve = valve_from(load_tuning(), load_bench_config().command.current_limit_a)
    got = Gathered(sliding, [], [], [], ["exp/identify_sweep_seed15.mcap"], [])
    soft = plan(got, valve, tmp_path, profile_path("identify_sweep"), k_p=1e5)
    assert (soft.name, soft.speeds, soft.friction_file) == (SOFT, SWEEP[2:], None)
    assert pass_of(f"exp/{SOFT}_seed15.mcap") == 2
    assert soft.overrides() == ("identification.pid.k_p=100000.0",)  # no feed-forward
    assert load_profile(soft.profile_file).name == SOFT
    assert load_tuning(overrides=soft.overrides()).identify.law.friction is None
    after = got._replace(names=[*got.names, f"exp/{SOFT}_seed15.mcap"])
    with pytest.raises(IdentificationError, match="needs 4"):  # once only: then refused
        plan(after, valve, tmp_path, profile_path("identify_sweep"), k_p=1e5)


def test_steady_speeds_are_told_apart_by_pass() -> None:
    one = points(POS, [1e-3, 20e-3])
    two = [p._replace(run=f"exp/{PASS2}_seed0.mcap") for p in points(POS, [5e-3], sign=-1.0)]
    assert pass_of(f"runs/x/{PASS2}/part0.mcap;runs/x/{PASS2}/part1.mcap") == 2
    assert pass_of("runs/x/identify_sweep_seed0.mcap") == 1
    assert speeds_by_pass(one + two) == {"positive": {1: [1e-3, 20e-3], 2: []},
                                         "negative": {1: [], 2: [5e-3]}}



def test_the_fit_takes_the_runs_in_the_same_order_from_files_and_from_recorder_folders() -> None:
    """Offline files and the pipeline's recorder folders name the passes so that they sort
    differently by name; the fit takes pass 1's runs first either way (the same sums, so the
    pipeline's identification equals the offline one to the last digit)."""
    import pandas as pd

    from valvebench.analysis.identification.fit import RunData, gather
    from valvebench.analysis.identification.valve import valve_from
    from valvebench.daq.config import load_bench_config

    valve = valve_from(load_tuning(), load_bench_config().command.current_limit_a)
    experiments = (PASS2, "identify_steps", "identify_sweep")
    files = [f"exp/{n}_seed0.mcap" for n in experiments]
    folders = [f"exp/{n}/bench0_20261224T081908Z_000.mcap" for n in experiments]
    assert sorted(files)[1] == files[0] and sorted(folders)[-1] == folders[0]  # by name: apart

    def order(names: list[str]) -> list[str]:
        runs = [RunData(n, pd.DataFrame(), pd.DataFrame()) for n in reversed(names)]
        return [n.split("/")[1].removesuffix("_seed0.mcap") for n in gather(runs, valve).names]

    assert order(files) == order(folders) == ["identify_steps", "identify_sweep", PASS2]
