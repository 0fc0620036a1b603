"""``valvebench identify`` as a user runs it: offline experiments → friction file, JSON and
report; refitting the recorded runs with ``--from`` gives the same values; bad inputs are
reported by name; through the pipeline (four processes over zenoh, lock-step) it gives the
offline result."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from valvebench.controller.laws.friction import load_friction
from valvebench.controller.profiles import load_profile

from .conftest import identify

# the first setup identifies the paper bench (conftest); test_identify_sim shares it: one worker
pytestmark = [pytest.mark.timeout(1500), pytest.mark.xdist_group("identification")]


def test_offline_run_writes_friction_file_json_and_report(offline) -> None:
    folder, result = offline
    names = {p.name for p in folder.iterdir()}
    assert {"friction.toml", "identification.json", "identification.md", "presliding.png",
            "stribeck_positive.png", "stribeck_negative.png", "experiments"} <= names
    assert sorted(p.name for p in (folder / "experiments").iterdir()) == [
        "identify_steps_seed0.mcap", "identify_sweep_pass2.toml",
        "identify_sweep_pass2_seed0.mcap", "identify_sweep_seed0.mcap", "pass2_friction.toml"]
    friction = load_friction(folder / "friction.toml")  # the controller's loader
    for direction in ("positive", "negative"):
        row = getattr(friction, direction)
        for key in ("F_s", "F_c", "v_s", "sigma0", "sigma1", "sigma2"):
            assert getattr(row, key) == pytest.approx(result[direction][key], rel=1e-6)
    assert json.loads((folder / "identification.json").read_text())["positive"]["F_s"] == \
        result["positive"]["F_s"]
    report = (folder / "identification.md").read_text()
    assert "Table 1" in report and "F_s (N)" in report and "σ0 (N/mm)" in report


def test_the_second_pass_sweeps_pass_ones_gaps_with_the_provisional_model(offline) -> None:
    """The paper bench's pass 1 leaves a gap in the unstable band (docs/identification.md):
    pass 2 runs inside it with pass 1's provisional model fed forward, and the fit uses the
    steady segments of both passes, saying which speeds came from which."""
    folder, result = offline
    experiments = folder / "experiments"
    plan = load_profile(experiments / "identify_sweep_pass2.toml")
    assert plan.name == "identify_sweep_pass2"
    provisional = load_friction(experiments / "pass2_friction.toml")
    for direction in ("positive", "negative"):  # near the result, not it
        assert getattr(provisional, direction).F_s == pytest.approx(result[direction]["F_s"],
                                                                    rel=0.02)
    by_pass = result["steady_speeds_by_pass"]
    assert any(by_pass[d]["2"] for d in by_pass) and all(by_pass[d]["1"] for d in by_pass)
    assert any("identify_sweep_pass2" in p["run"] for d in ("positive", "negative")
               for p in result[d]["points"])
    report = (folder / "identification.md").read_text()
    assert "pass 1: " in report and "pass 2: " in report


def test_refit_from_the_archives_gives_the_same_values(offline, tmp_path) -> None:
    folder, result = offline
    proc = identify("--from", str(folder / "experiments"), "--json", "--out", str(tmp_path))
    assert proc.returncode == 0, proc.stderr[-2000:]
    again = json.loads(proc.stdout)
    for direction in ("positive", "negative"):
        for key in ("F_s", "F_c", "v_s", "sigma0", "sigma1", "sigma2"):
            assert again[direction][key] == result[direction][key]


def test_the_controller_runs_with_the_identified_file(offline) -> None:
    folder, _ = offline
    proc = subprocess.run([sys.executable, "-m", "valvebench.daq.cli",
                           "simulate", "--laws", "feedforward",
                           "--duration", "3", "--friction", str(folder / "friction.toml"),
                           "--json"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert json.loads(proc.stdout)["feedforward"]["error_max_abs_m"] < 1e-3


def test_a_file_that_is_not_mcap_is_named(tmp_path) -> None:
    bad = tmp_path / "notes.mcap"
    bad.write_text("not an archive")
    proc = identify("--from", str(bad), "--out", str(tmp_path / "out"))
    assert proc.returncode == 2
    assert str(bad) in proc.stderr and "no readable run" in proc.stderr


def test_runs_without_identification_experiments_are_refused(tmp_path) -> None:
    runs = tmp_path / "runs"
    proc = subprocess.run([sys.executable, "-m", "valvebench.daq.cli", "simulate", "--laws", "pid",
                           "--duration", "3", "--out", str(runs)], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    proc = identify("--from", str(runs), "--out", str(tmp_path / "out"))
    assert proc.returncode == 2 and "no steady constant-velocity segment" in proc.stderr


@pytest.mark.slow  # ~4 min idle: 153 s of experiments, lock-step through four processes
@pytest.mark.timeout(2500)  # a cap for a hang; ~9 min with the slow tier's other worker
def test_pipeline_run_equals_offline(offline, tmp_path) -> None:
    """daq, recorder, live analysis and controller as processes over zenoh (lock-step): the
    recorded experiments fit to the offline run's values."""
    _, result = offline
    proc = identify("--json", "--out", str(tmp_path), timeout=2400)
    assert proc.returncode == 0, proc.stderr[-2000:]
    piped = json.loads(proc.stdout)
    # The recorded samples, states and pass 2's files are the same bit for bit (the recorder
    # keeps one more sample after the release, which no fit uses). The fits take the runs in
    # pass order (fit._run_order): by name alone the files and the recorder folders sorted the
    # passes differently and F_c came out 1.3e-9 relative apart.
    for direction in ("positive", "negative"):
        for key in ("F_s", "F_c", "v_s", "sigma0", "sigma1", "sigma2"):
            assert piped[direction][key] == pytest.approx(result[direction][key], rel=1e-12)
