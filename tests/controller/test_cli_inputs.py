"""Input checked before work starts: ``valvebench run``, ``identify``, ``simulate`` and
``controller`` refuse bad laws, tuning files, overrides, profiles, seeds and durations with one
``error:`` line (exit 2) before they spawn or compute anything."""

from __future__ import annotations

from pathlib import Path

import pytest

from valvebench.daq import cli


@pytest.fixture
def valvebench(monkeypatch, capsys):
    """``valvebench ARGS…`` in this process: (exit code, stderr lines)."""
    monkeypatch.setattr(cli, "setup_logging", lambda *a, **k: None)  # keep pytest's handlers

    def call(*args: str) -> tuple[int, list[str]]:
        code = cli.main(list(args))
        return code, capsys.readouterr().err.splitlines()
    return call


RUN_CASES = {
    "unknown law": (["--laws", "pid,foo"], "'foo'"),
    "no law": (["--laws", ","], "no law"),
    "missing tuning file": (["--tuning", "no-such-tuning.toml"], "no-such-tuning.toml"),
    "misspelt --set key": (["--set", "pid.k_q=3"], "pid.k_q"),
    "missing friction file": (["--friction", "no-such-friction.toml"], "no-such-friction"),
    "unknown profile": (["--profile", "no-such-profile"], "no-such-profile"),
    "negative seed": (["--seed", "-1"], "--seed"),
    "nan duration": (["--duration", "nan"], "--duration nan"),
    "infinite duration": (["--duration", "inf"], "--duration inf"),
    "negative duration": (["--duration", "-3"], "--duration -3"),
    "zero duration": (["--duration", "0"], "--duration 0"),
    "bad bench id": (["--bench-id", "a/b"], "bench id"),
    "missing bench config": (["--bench-config", "no-such-bench.toml"], "no-such-bench.toml"),
}


@pytest.mark.parametrize("case", RUN_CASES)
def test_run_refuses_bad_input_before_spawning_anything(valvebench, tmp_path: Path, case):
    args, named = RUN_CASES[case]
    code, err = valvebench("run", "--out", str(tmp_path), *args)
    assert code == 2
    assert len(err) == 1 and err[0].startswith("error: ") and named in err[0], err
    assert list(tmp_path.iterdir()) == []  # no run folder: nothing was started


@pytest.mark.parametrize("text, named", [
    ("command_latency_s = 0.002\n", "command_latency_s must be in [0, 0.001]"),
    ("[sim]\nenabled = false\n", "a real bench is armed by its operator"),
])
@pytest.mark.parametrize("command", ["run", "identify"])
def test_the_pipeline_refuses_a_bad_or_real_bench_config(valvebench, tmp_path: Path, text,
                                                        named, command):
    """``valvebench run`` and ``identify`` arm the bench themselves: only a simulated one."""
    (tmp_path / "bench.toml").write_text(text)
    out = tmp_path / "runs"
    code, err = valvebench(command, "--out", str(out), "--bench-config",
                           str(tmp_path / "bench.toml"))
    assert code == 2
    assert len(err) == 1 and err[0].startswith("error: ") and named in err[0], err
    assert not out.exists()  # nothing was started


@pytest.mark.parametrize("args, named", [
    (["--seeds", "0"], "--seeds 0"), (["--seeds", "-2"], "--seeds -2"),
    (["--first-seed", "-1"], "--first-seed"), (["--duration", "nan"], "--duration nan"),
    (["--duration", "-1"], "--duration -1"), (["--laws", "foo"], "'foo'"),
    (["--workers", "0"], "--workers"),
])
def test_simulate_refuses_bad_input(valvebench, args, named):
    code, err = valvebench("simulate", *args)
    assert code == 2
    assert len(err) == 1 and err[0].startswith("error: ") and named in err[0], err


@pytest.mark.parametrize("args, named", [
    (["--seed", "-1"], "--seed"), (["--compare-duration", "inf"], "--compare-duration"),
])
def test_identify_refuses_bad_input_before_any_experiment(valvebench, tmp_path, args, named):
    code, err = valvebench("identify", "--out", str(tmp_path), *args)
    assert code == 2
    assert len(err) == 1 and named in err[0], err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("args, named", [
    (["--duration", "nan"], "--duration"), (["--seed", "-1"], "--seed"),
])
def test_controller_refuses_bad_input_before_opening_zenoh(valvebench, args, named):
    code, err = valvebench("controller", *args)
    assert code == 2
    assert len(err) == 1 and named in err[0], err


@pytest.mark.parametrize("args, named", [
    (["status", "--timeout", "0"], "--timeout"), (["start", "--duration", "nan"], "--duration"),
    (["start", "--seed", "-3"], "--seed"),
])
def test_remote_refuses_bad_input_before_connecting(valvebench, args, named):
    code, err = valvebench("remote", *args)
    assert code == 2
    assert len(err) == 1 and named in err[0], err


def test_remote_run_refuses_unknown_laws_before_connecting(valvebench):
    code, err = valvebench("run", "--connect", "tcp/127.0.0.1:9", "--laws", "pid,foo")
    assert code == 2
    assert len(err) == 1 and "'foo'" in err[0], err


def test_run_gives_its_bench_config_to_every_service(tmp_path: Path):
    """Each service's command line, as ``valvebench run --bench-config`` spawns it, parses
    with that service's own parser to the same file."""
    import argparse

    from valvebench.analysis.pipeline import _commands
    from valvebench.daq.wire import BenchKeys

    args = argparse.Namespace(log_level="INFO", seed=0, profile="paper_sine", duration=1.0,
                              mode="lockstep", bench_config="lab.toml")
    cmds = _commands("pid", args, BenchKeys("b"), "tcp/127.0.0.1:9", tmp_path)
    assert set(cmds) == {"daq", "recorder", "analysis", "controller"}
    for argv in cmds.values():
        parsed = cli.build_parser(cli.command_of(argv)).parse_args(argv)
        assert parsed.bench_config == "lab.toml" and parsed.bench_id == "b"
