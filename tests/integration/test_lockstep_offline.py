"""A lock-step run across processes over zenoh gives the numbers of the offline run."""

from __future__ import annotations

import json
import subprocess
import sys
from importlib import resources
from pathlib import Path

import pytest
import zenoh

from valvebench.analysis.run import run_metrics, run_tables_to_signals
from valvebench.controller.choices import default_tuning
from valvebench.controller.setup import load_named_profile, make_loop
from valvebench.controller.tuning import at_command_latency, load_tuning
from valvebench.controller.simulate import run_offline
from valvebench.daq.config import BenchConfig, load_bench_config
from valvebench.daq.sim.plant import make_plant
from valvebench.daq.wire import SAMPLE, STATE, TRUTH, BenchKeys
from valvebench.analysis.pipeline import Liveliness
from valvebench.daq.bench_cli import query

from ..conftest import free_port, loopback_config
from ..daq.benchsim import Collector, wait_for

DURATION_S = 3.0
SEED = 4
READY_S = 120.0  # generous cap on a condition that must come true, also on a busy machine
RUN_S = 600.0  # cap on the lock-step run (it takes as long as the machine needs)


def _answered(log_lines: str) -> int:
    """The controller's ``answered`` counter from its last JSON log line."""
    return json.loads(log_lines.strip().splitlines()[-1])["answered"]


def collect_lockstep(law: str, channel: str, bench_config: Path | None = None) -> tuple:
    """daq (lock-step sim) and controller as two processes, both on ``bench_config`` if given;
    this test records and arms."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    keys = BenchKeys("lockstep-test")
    common = ["--bench-id", keys.bench_id,
              *(["--bench-config", str(bench_config)] if bench_config else [])]
    daq = subprocess.Popen([sys.executable, "-m", "valvebench.daq.cli", "daq", *common, "--listen",
                            endpoint, "--channel", channel, "--sim-mode", "lockstep",
                            "--seed", str(SEED)], stderr=subprocess.PIPE, text=True)
    ctl = subprocess.Popen([sys.executable, "-m", "valvebench.daq.cli", "--log-format", "json",
                            "controller", *common,
                            "--connect", endpoint, "--law", law, "--seed", str(SEED),
                            "--duration", str(DURATION_S)], stderr=subprocess.PIPE, text=True)
    try:
        with zenoh.open(loopback_config(connect=endpoint)) as client:
            got = {name: Collector(client, key, codec) for name, key, codec in
                   (("sample", keys.sample, SAMPLE), ("state", keys.state, STATE),
                    ("truth", keys.truth, TRUTH))}
            tokens = Liveliness(client, keys)
            assert wait_for(lambda: tokens.up >= {"daq", "controller"}, READY_S), tokens.up
            tokens.close()
            query(client, keys.arm, {"by": "test"}, timeout_s=30.0)
            assert ctl.wait(timeout=RUN_S) == 0, ctl.stderr.read()
            # everything published has arrived: the last sample, its truth, every state
            last = query(client, keys.status, timeout_s=30.0)["latest_sample"]
            (reply,) = client.get(keys.status, timeout=30.0)
            assert str(reply.ok.encoding) == "application/json"
            states = _answered(ctl.stderr.read())
            assert wait_for(lambda: got["sample"].items.qsize() == last + 1
                            and got["truth"].items.qsize() >= last + 1
                            and got["state"].items.qsize() == states, READY_S)
            for name, codec in (("sample", SAMPLE), ("state", STATE), ("truth", TRUTH)):
                assert got[name].encodings == {f"application/cdr;{codec.schema_name}"}
            return tuple(got[n].drain(0) for n in ("sample", "state", "truth"))
    finally:
        for p in (ctl, daq):
            if p.poll() is None:
                p.terminate()
            p.wait(timeout=READY_S)


def latency_config(folder: Path, latency_s: float) -> Path:
    """The packaged bench config with ``command_latency_s`` set."""
    text = resources.files("valvebench.daq").joinpath("default_bench.toml").read_text()
    path = folder / "bench.toml"
    path.write_text(text.replace("command_latency_s = 0.0", f"command_latency_s = {latency_s!r}"))
    assert load_bench_config(path).command_latency_s == latency_s
    return path


@pytest.mark.parametrize("law,latency_s", [("pid", 0.0), ("adaptive", 0.0), ("adaptive", 3e-4)])
def test_lockstep_over_zenoh_equals_offline(law, latency_s, channel, tmp_path):
    """Also with an amplifier that applies each command 0.3 ms after its sample: the daq's
    simulated bench and the controller's EKF and lead take it from the same bench config."""
    import pandas as pd

    config = latency_config(tmp_path, latency_s) if latency_s else None
    samples, states, truths = collect_lockstep(law, channel, config)
    frame = lambda rows, codec: pd.DataFrame.from_records(rows, columns=list(codec.cls._fields))  # noqa
    live = run_tables_to_signals(frame(states, STATE), frame(samples, SAMPLE),
                                 frame(truths, TRUTH))

    off = offline_signals(law, load_bench_config(config))
    n = min(len(live), len(off))
    assert n >= DURATION_S * 1000 - 1
    pd.testing.assert_frame_equal(live.iloc[:n], off.iloc[:n], check_exact=True)
    assert run_metrics(live.iloc[:n]) == run_metrics(off.iloc[:n])
    if latency_s:  # and the latency took effect
        default = offline_signals(law, load_bench_config())
        assert not default["x_true"].iloc[:n].equals(off["x_true"].iloc[:n])


def offline_signals(law: str, bench: BenchConfig):
    """The offline run of the same law, profile and seed on ``bench``, as analysis signals."""
    tuning = at_command_latency(load_tuning(default_tuning("main_stage")), bench.command_latency_s)
    loop = make_loop(law, load_named_profile("paper_sine_random_phase", SEED, DURATION_S), tuning)
    offline = run_offline(loop, make_plant(None, seed=SEED), bench)
    return run_tables_to_signals(offline.state, offline.sample, offline.truth)
