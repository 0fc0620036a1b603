"""Recovery across processes: the daq is killed and started again while the controller runs;
after the operator re-arms, the controller answers the new daq's samples without being
restarted (lock-step: the bench advances only on the controller's commands)."""

from __future__ import annotations

import signal

import pytest
import zenoh

from analysis.pipeline import Liveliness
from daq.bench_cli import query
from daq.wire import BenchKeys
from tests.conftest import free_port, loopback_config
from tests.deploy.stack import procs, wait_for

KEYS = BenchKeys("recovery-test")
READY_S = 120.0  # generous cap on a service coming up on a busy machine
FLOW_S = 60.0  # generous cap on 300 lock-step periods flowing


def _answered_samples(client: zenoh.Session) -> int:
    """The daq's latest sample: in lock-step it moves on only when commands are accepted."""
    return query(client, KEYS.status, timeout_s=10.0)["latest_sample"]


@pytest.mark.timeout(600)
def test_controller_resumes_after_a_daq_restart(tmp_path, channel):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    daq = ["daq", "--bench-id", KEYS.bench_id, "--listen", endpoint, "--channel", channel,
           "--sim-mode", "lockstep"]
    with procs(tmp_path / "logs") as p, \
            zenoh.open(loopback_config(connect=endpoint)) as client:
        tokens = Liveliness(client, KEYS)
        try:
            p.start("daq", *daq)
            ctl = p.start("controller", "controller", "--bench-id", KEYS.bench_id, "--connect",
                          endpoint, "--law", "pid", "--profile", "steps", "--duration", "600")
            assert wait_for(lambda: tokens.up >= {"daq", "controller"}, READY_S), tokens.up
            query(client, KEYS.arm, {"by": "test"}, timeout_s=10.0)
            assert wait_for(lambda: _answered_samples(client) > 300, FLOW_S)

            p.stop("daq", signal.SIGKILL)
            assert wait_for(lambda: "daq" not in tokens.up, READY_S)
            p.start("daq", *daq)
            assert wait_for(lambda: "daq" in tokens.up, READY_S), p.log("daq")[-2000:]
            assert wait_for(lambda: _answered_samples(client) == -1, READY_S)  # a new daq
            assert query(client, KEYS.arm, {"by": "operator re-arm"}, timeout_s=10.0)["armed"]
            assert wait_for(lambda: _answered_samples(client) > 300, FLOW_S), \
                p.log("controller")[-2000:]
            status = query(client, KEYS.status, timeout_s=10.0)
            assert status["armed"] and status["watchdog_trips"] == 0
            assert ctl.poll() is None  # the same controller process
            assert "new sample sequence" in p.log("controller")
        finally:
            tokens.close()
