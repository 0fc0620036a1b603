"""Friction identification on the simulated bench (offline, the daq's own frames and command
gate; 1 µm LVDT noise): the paper's parameters and random sets within ±40 % are recovered to the
issue's tolerances, σ1 from the step response agrees with the bench's, and bad or insufficient
data gives an error naming what is missing."""

import re
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import pytest

from valvebench.analysis.identification.errors import IdentificationError
from valvebench.analysis.identification.experiment import offline_run, read_runs, run_offline
from valvebench.analysis.identification.fit import identify
from valvebench.analysis.identification.step_response import StepResponse
from valvebench.analysis.identification.two_pass import PASS2, SOFT
from valvebench.analysis.identification.valve import valve_from
from valvebench.controller.compare import Scenario
from valvebench.controller.laws.friction import load_friction
from valvebench.controller.tuning import load_tuning
from valvebench.daq.config import load_bench_config
from valvebench.daq.sim.params import DEFAULT_FILE, load_params, random_friction

# one identification: ~100 s idle; the paper bench's is test_identify_cli's too: one worker
pytestmark = [pytest.mark.timeout(1500), pytest.mark.xdist_group("identification")]
TOLERANCE = {"F_s": 0.02, "F_c": 0.02, "v_s": 0.10, "sigma2": 0.10, "sigma0": 0.10,
             "sigma1": 0.20}
RANDOM = [1, 2, 3, 4, 5]  # random_friction seeds, within ±40 % of the paper's
QUICK = {None}  # the quick suite: the paper's bench (its identification is the CLI tests' too)


def cases(*numbers: int | None) -> list:
    """``numbers`` as parameters; those not in QUICK in the slow tier (~100 s each)."""
    return [pytest.param(c, id="paper" if c is None else f"random{c}",
                         marks=() if c in QUICK else pytest.mark.slow) for c in numbers]


CASES = cases(None, *RANDOM)
STEP_CASES = cases(None, 2)  # σ1 from the step response checked against the bench's
# random bench 4 was refused by the single pass (issue #5): no speed between 0.8 and 20 mm/s
# (positive) slid steadily, v_s +- 29 %. The two-pass sweep's second pass (softer k_p, a speed
# grid inside that gap) finds steady speeds at 0.89-1.97 and 12.1-30 mm/s, and it is fitted
# within tolerance (docs/identification.md). Before the second-difference test and the
# tolerance-wide interval limits it was fitted silently out of tolerance: F_s -2.6 %, v_s
# +12.9 % (positive), F_c +3.2 %, sigma2 -20 % (negative)
REFUSED: dict[int, str] = {}
VALVE = valve_from(load_tuning(), load_bench_config().command.current_limit_a)
SIM = Path(__file__).parents[2] / "daq" / "sim"


def _identify(case: int | None, folder: str):
    """(identification or the IdentificationError that refused it, reader notes) of ``case``:
    the paper's experiments already in ``folder`` (None), else a random bench run there with
    its own noise (seed = its number), as bench/identification_study.py."""
    runs = [Path(folder)] if case is None else \
        run_offline(Path(folder), seed=case, random_friction=case)
    runs, notes = read_runs(runs)
    try:
        return identify(runs, VALVE), notes
    except IdentificationError as err:
        return err, notes


@pytest.fixture(scope="module")
def identified(offline, tmp_path_factory):
    """``identified(case)``, lazily (``-m`` may deselect a case): the paper bench from the
    CLI's run (conftest); the first random case asked for runs all five, two at a time."""
    cache: dict = {}

    def get(case):
        if case is None and case not in cache:
            cache[None] = _identify(None, str(offline[0] / "experiments"))
        elif case not in cache:
            folders = [str(tmp_path_factory.mktemp(f"case{c}")) for c in RANDOM]
            with ProcessPoolExecutor(2) as pool:
                cache.update(zip(RANDOM, pool.map(_identify, RANDOM, folders)))
        return cache[case]
    return get


def truth(case, direction: str) -> dict[str, float]:
    params = load_params() if case is None else random_friction(load_params(), case)
    r = getattr(params.friction, direction)
    return {"F_s": abs(r.fs_n), "F_c": abs(r.fc_n), "v_s": abs(r.vs_m_s),
            "sigma2": r.sigma2_n_s_m, "sigma0": r.sigma0_n_m, "sigma1": r.sigma1_n_s_m}


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("direction", ["positive", "negative"])
def test_parameters_are_recovered_or_refused(identified, case, direction: str) -> None:
    """Within the issue's tolerances, or a refusal naming what is missing: never a silent
    poor fit. (Refusals: a bench whose Stribeck minimum the stroke cannot reach in steady
    sliding, docs/identification.md.)"""
    ident, notes = identified(case)
    assert notes == []
    if case in REFUSED:
        assert isinstance(ident, IdentificationError), ident
        assert re.search(REFUSED[case], str(ident)), str(ident)
        return
    if isinstance(ident, IdentificationError):
        assert case is not None, f"the paper's bench was refused: {ident}"
        assert "steady" in str(ident) and "mm/s" in str(ident)
        return
    fit = ident.stribeck[direction]
    got = {"F_s": fit.F_s, "F_c": fit.F_c, "v_s": fit.v_s, "sigma2": fit.sigma2,
           "sigma0": ident.presliding.sigma0, "sigma1": ident.sigma1[direction]}
    true = truth(case, direction)
    errors = {k: got[k] / true[k] - 1.0 for k in true}
    assert all(abs(errors[k]) <= TOLERANCE[k] for k in true), errors
    assert len(ident.presliding.steps) >= 6


@pytest.mark.slow
def test_most_random_benches_are_identified(identified) -> None:
    refused = [c for c in RANDOM if isinstance(identified(c)[0], IdentificationError)]
    assert len(refused) <= 1, {c: str(identified(c)[0]) for c in refused}


@pytest.mark.slow
def test_a_bench_too_unsteady_for_a_model_is_swept_softly_before_the_gap_sweep(tmp_path) -> None:
    """Random bench 15: pass 1 slides steadily only at 0.5-1 mm/s positive and 0.5-0.65 mm/s
    negative, too few segments for a provisional model. Pass 2 sweeps pass 1's unsteady
    speeds softly first; the model fitted then is near the bench's, the gap sweep feeds it
    forward, and the identification is within tolerance or refused naming what is missing
    (measured: refused, nothing steady in 3.2-23.9 mm/s positive: docs/identification.md)."""
    paths = run_offline(tmp_path, seed=15, random_friction=15)
    assert [p.name for p in paths[2:]] == [f"{SOFT}_seed15.mcap", f"{PASS2}_seed15.mcap"]
    model = load_friction(tmp_path / "pass2_friction.toml")
    for direction in ("positive", "negative"):
        true, got = truth(15, direction), getattr(model, direction)
        errors = {k: getattr(got, k) / true[k] - 1.0 for k in ("F_s", "F_c", "v_s", "sigma2")}
        assert all(abs(e) <= 0.05 for e in errors.values()), (direction, errors)
    runs, notes = read_runs(paths)
    assert notes == []
    try:
        ident = identify(runs, VALVE)
    except IdentificationError as err:
        assert re.search(r"not determined .* steady speeds is [\d.]+\.\.[\d.]+ mm/s", str(err))
        return
    for direction in ("positive", "negative"):
        true, fit = truth(15, direction), ident.stribeck[direction]
        assert all(abs(getattr(fit, k) / true[k] - 1.0) <= TOLERANCE[k]
                   for k in ("F_s", "F_c", "v_s", "sigma2")), (direction, fit)


@pytest.mark.parametrize("case", STEP_CASES)
def test_sigma1_from_the_step_response_matches_the_bench(identified, case) -> None:
    """The cross-check of eq. (36): within its 95 % interval of the bench's σ1, the interval
    within 25 %, and the LuGre model explains the kicks to the noise (RMS of the scaled
    residuals about 1)."""
    ident, _ = identified(case)
    step = ident.step_response
    assert isinstance(step, StepResponse), step
    true = truth(case, "positive")["sigma1"]
    assert abs(step.sigma1 - true) <= step.sigma1_ci, (step, true)
    assert step.sigma1_ci <= 0.25 * true and step.kicks >= 100
    assert step.rms_residual <= 1.1
    assert step.tau_s == pytest.approx(load_params().actuator.lag_s, rel=0.15)


@pytest.mark.parametrize("case", CASES)
def test_every_identified_bench_gets_the_step_response_cross_check(identified, case) -> None:
    ident, _ = identified(case)
    if isinstance(ident, IdentificationError):
        return
    step = ident.step_response
    assert isinstance(step, StepResponse), step
    assert step.kicks >= 100 and step.rms_residual <= 1.1


def _write_profile(tmp_path: Path, speeds: list[float]) -> str:
    path = tmp_path / "sweep.toml"
    path.write_text(f"""[profile]
kind = "sweep"
speeds_m_s = {speeds}
low_m = 0.5e-3
high_m = 7.0e-3
accel_m_s2 = 0.5
cruise_s = 0.6
""")
    return str(path)


def _fit_one(profile: str, law: str = "identify", bench_config: str | None = None,
             bench_params: str | None = None, duration_s: float | None = None):
    tables = offline_run(Scenario(laws=(law,), profile=profile, bench_config=bench_config,
                                  bench_params=bench_params, duration_s=duration_s), law, 0)
    valve = valve_from(load_tuning(), load_bench_config(bench_config).command.current_limit_a)
    from valvebench.analysis.identification.fit import RunData
    return identify([RunData(profile, tables.sample, tables.state)], valve)


def test_a_run_without_constant_velocity_is_an_error() -> None:
    with pytest.raises(IdentificationError, match="no steady constant-velocity segment"):
        _fit_one("paper_sine", law="pid", duration_s=3.0)


def test_too_few_speeds_is_an_error(tmp_path: Path) -> None:
    with pytest.raises(IdentificationError, match=r"speed\(s\).*needs at least 5"):
        _fit_one(_write_profile(tmp_path, [0.5e-3, 0.8e-3, 32e-3]))


def test_a_saturated_command_is_an_error(tmp_path: Path) -> None:
    cfg = tmp_path / "bench.toml"
    cfg.write_text((Path(__file__).parents[2] / "daq" / "default_bench.toml").read_text()
                   .replace("current_limit_a = 2.0", "current_limit_a = 0.6"))
    with pytest.raises(IdentificationError, match=r"at its ±0\.6 A limit .* lower the fastest "
                                                  r"speed or raise \[command\]\.current_limit_a"):
        _fit_one(_write_profile(tmp_path, [0.5e-3, 32e-3]), bench_config=str(cfg))


def test_a_stribeck_minimum_beyond_the_fastest_speed_is_reported(tmp_path: Path) -> None:
    """F_s twice F_c and little viscous friction: at every speed the stroke allows (<= 40 mm/s)
    the spool stick-slips, so F_c and σ2 cannot come from steady runs; the fit must say so."""
    text = (SIM / DEFAULT_FILE).read_text()
    for old, new in (("fs_n = 151.0767", "fs_n = 169.3"), ("fc_n = 122.1845", "fc_n = 80.4"),
                     ("fs_n = -141.0647", "fs_n = -125.9"), ("fc_n = -102.6461", "fc_n = -66.4")):
        text = text.replace(old, new)
    text = text.replace("sigma2_n_s_m = 547.5", "sigma2_n_s_m = 394.6")
    params = tmp_path / "bench_params.toml"
    params.write_text(text)
    speeds = [0.5e-3, 0.8e-3, 1.3e-3, 2e-3, 3.2e-3, 5e-3, 8e-3, 12.5e-3, 20e-3, 32e-3, 40e-3]
    with pytest.raises(IdentificationError, match=r"needs at least 5.*stick-slip"):
        _fit_one(_write_profile(tmp_path, speeds), bench_params=str(params))
