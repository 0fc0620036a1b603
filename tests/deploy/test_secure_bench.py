"""The production topology on 127.0.0.1: router with TLS + mTLS + user/password + ACL, every
service and tool a client of it, each in its own process."""

from __future__ import annotations

import json
import signal
import subprocess
import sys

import pytest
import zenoh

from valvebench.daq.bench_cli import NoReply, query
from valvebench.daq.wire import BenchKeys
from tests.conftest import free_port

from .stack import alive, make_secrets, open_role, procs, role_config, wait_for

# a cap for a busy machine (the waits are on conditions); one worker: the bench starts once
pytestmark = [pytest.mark.timeout(900), pytest.mark.xdist_group("secure_bench")]
QUERY_S = 30.0  # a query to a running service through the router, on a busy machine
CLI_S = 300.0  # a CLI command against the running bench
KEYS = BenchKeys("lab-t")
SERVICES = {"daq", "recorder", "analysis", "supervisor"}


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    """(tls folder, Procs, monitor summary path): router, daq, recorder, analysis, supervisor
    and a monitor process, all up."""
    tmp = tmp_path_factory.mktemp("bench")
    tls = make_secrets(tmp, free_port())
    cfg = lambda user: ["--bench-id", KEYS.bench_id, "--config", str(tls / "users" / f"{user}.json5")]  # noqa
    summary = tmp / "monitor.json"
    with procs(tmp / "logs") as p:
        router = p.start("router", "router", "--config", str(tls / "router.json5"))
        p.start("daq", "daq", *cfg("daq"), "--sim-mode", "lockstep")
        p.start("recorder", "record", *cfg("recorder"), "--out", str(tmp / "archive"))
        p.start("analysis", "live", *cfg("analysis"), "--window", "2")
        p.start("supervisor", "supervisor", *cfg("supervisor"), "--archive", str(tmp / "archive"),
                "--controller-config", str(tls / "users" / "controller.json5"),
                "--logs", str(tmp / "logs"))
        p.start("monitor", "monitor", *cfg("monitor"), "--no-screen", "--summary-out", str(summary))
        with open_role(tls, "operator", router) as op:
            assert wait_for(lambda: alive(op, KEYS.alive_all) >= SERVICES), \
                f"services not up: {alive(op, KEYS.alive_all)}"
            assert wait_for(lambda: summary.is_file() and _monitor(summary)["link_up"])
        yield tls, p, summary


def _monitor(summary) -> dict:
    return json.loads(summary.read_text())


def _malformed(session) -> int:
    return query(session, KEYS.status, timeout_s=QUERY_S)["rejected_commands"].get(
        "MALFORMED", 0)


def test_monitor_is_denied_everything_but_reading(bench):
    tls, _, _ = bench
    with zenoh.open(role_config(tls, "monitor")) as mon, \
            zenoh.open(role_config(tls, "controller")) as ctl:
        assert query(mon, KEYS.status, timeout_s=QUERY_S)["bench_id"] == KEYS.bench_id
        for key in (KEYS.command, "valvebench/**", f"{KEYS.root}/*", f"{KEYS.root}/**",
                    "valvebench/*/controller/command"):
            mon.put(key, b"evil")
        mon.delete(KEYS.command)
        for key, payload in ((KEYS.run_start, {"law": "pid"}), (KEYS.arm, {"by": "monitor"}),
                             (KEYS.run_stop, {})):
            with pytest.raises(NoReply):
                query(mon, key, payload, timeout_s=1.0)
        assert list(mon.get("valvebench/**", timeout=1.0)) == []
        # admin spaces (sessions, links, addresses): the router's and the services' stay
        # closed; the only answers are the monitor session's own, about its link to the router
        own = f"@/{mon.info.zid()}/"
        got = [str(r.ok.key_expr) for r in mon.get("@/**", timeout=1.0) if r.ok]
        assert all(key.startswith(own) for key in got), got
        # a round trip through the router after the puts: had it let them through, they would
        # be ahead of the positive control below in the daq's command queue
        assert not query(mon, KEYS.status, timeout_s=QUERY_S)["armed"]
        ctl.put(KEYS.command, b"junk")  # positive control: the controller's put reaches it
        assert wait_for(lambda: _malformed(mon) >= 1)
        assert _malformed(mon) == 1  # the daq saw none of the monitor's


def test_only_the_daq_may_publish_samples(bench):
    tls, _, _ = bench
    with zenoh.open(role_config(tls, "monitor")) as mon, \
            zenoh.open(role_config(tls, "controller")) as ctl, \
            zenoh.open(role_config(tls, "operator")) as op, \
            zenoh.open(role_config(tls, "analysis")) as ana:
        seen: list[bytes] = []  # one subscriber: its callbacks come in the router's order
        sub = mon.declare_subscriber(KEYS.all, lambda s: seen.append(s.payload.to_bytes()))

        def marked(mark: str) -> bool:  # the analysis role may publish metrics
            payload = json.dumps({"kind": "probe", "mark": mark}).encode()
            ana.put(KEYS.metrics, payload)
            return payload in seen
        assert wait_for(lambda: marked("before"))  # the subscription reached the router
        for session in (ctl, op):  # the lock-step bench is not armed yet: no real samples
            session.put(KEYS.sample, b"forged")
            session.put(KEYS.metrics, b"forged")
            query(session, KEYS.status, timeout_s=QUERY_S)  # the router has read the puts
        assert wait_for(lambda: marked("after"))
        sub.undeclare()
        assert b"forged" not in seen


def test_operator_runs_and_monitor_sees_it_live(bench):
    tls, _, summary = bench
    with zenoh.open(role_config(tls, "operator")) as op:
        with pytest.raises(ValueError, match="profile"):
            query(op, KEYS.run_start, {"profile": "/etc/passwd"}, timeout_s=QUERY_S)
        metrics_before = _monitor(summary)["metrics_msgs"]
        state = query(op, KEYS.run_start, {"law": "pid", "profile": "steps",
                                           "duration_s": 4.0, "by": "test"}, timeout_s=CLI_S)
        assert state["state"] == "running" and state["run"]["law"] == "pid"

        def seen_live(m: dict) -> bool:
            return m["samples"] > 100 and m["states"] > 100 and "controller" in m["alive"] \
                and m["metrics_msgs"] > metrics_before
        assert wait_for(lambda: seen_live(_monitor(summary))), _monitor(summary)
        assert wait_for(lambda: query(op, KEYS.run_status)["state"] == "idle")
        assert query(op, KEYS.run_status, timeout_s=QUERY_S)["last_run"]["returncode"] == 0
        query(op, KEYS.run_stop, {}, timeout_s=QUERY_S)  # disarms
        runs = query(op, KEYS.run_list, timeout_s=QUERY_S)["runs"]
        assert runs, "no archived run"
    with zenoh.open(role_config(tls, "monitor")) as mon:  # a monitor may list and summarise
        answer = query(mon, KEYS.run_summary, {"run": runs[-1]["run"]}, timeout_s=CLI_S)
        assert answer["ok"], answer
        assert answer["summary"]["samples"] > 0


def test_remote_run_and_remote_cli(bench):
    tls, p, _ = bench

    def cli(user, *args, timeout=CLI_S):
        return subprocess.run([sys.executable, "-m", "valvebench.daq.cli",
                               *args, "--bench-id", KEYS.bench_id,
                               "--config", str(tls / "users" / f"{user}.json5")],
                              capture_output=True, text=True, timeout=timeout, cwd=p.logs)

    out = cli("operator", "run", "--laws", "pid", "--profile", "steps", "--duration", "3")
    assert out.returncode == 0, out.stderr[-1000:]
    assert '"returncode": 0' in out.stdout and '"runs"' in out.stdout
    # the whole `steps` profile: the PID bangs the spool between the current limits after the
    # 3 → −2 mm step at 6 s and the daq's saturation guard trips; the remote job stops the run
    # (its controller would wait for a re-arm, the lock-step bench with it) and says why
    tripped = cli("operator", "run", "--laws", "pid", "--profile", "steps")
    assert tripped.returncode == 1, tripped.stderr[-1000:]
    assert "failed: pid: the daq disarmed during the run (the current was at its ±2 A limit" \
        in tripped.stdout, tripped.stdout[-2000:]
    # denied: no answer ever comes, so a short wait is enough to see it
    denied = cli("monitor", "remote", "start", "--law", "pid", "--profile", "steps",
                 "--timeout", "10")
    assert denied.returncode == 1 and "no answer" in denied.stderr
    assert '"state": "idle"' in cli("monitor", "remote", "status").stdout


def test_wrong_credentials_are_rejected(bench, tmp_path):
    tls, p, _ = bench
    other = make_secrets(tmp_path, 7447, {"monitor": ("monitor", ["*"])})  # another bench CA
    bad = {
        "wrong password": role_config(tls, "monitor", 1500,
                                      transport__auth__usrpwd__password="not-it"),
        "no certificate": role_config(tls, "monitor", 1500,
                                      drop=("connect_private_key", "connect_certificate")),
        "other CA": role_config(tls, "monitor", 1500, **{
            "transport__link__tls__connect_private_key": str(other / "users/monitor.key"),
            "transport__link__tls__connect_certificate": str(other / "users/monitor.pem")}),
        "other user's password": role_config(tls, "monitor", 1500, **{
            "transport__auth__usrpwd__user": "operator"}),
    }
    for what, conf in bad.items():
        with pytest.raises(zenoh.ZError):
            zenoh.open(conf).close()
            pytest.fail(f"{what}: accepted")
    secrets = [l.split(":", 1)[1] for l in (tls / "credentials.txt").read_text().splitlines()]
    logs = "".join(f.read_text() for f in p.logs.glob("*.log"))
    assert not any(s in logs for s in secrets)


def test_router_restart_trips_watchdog_and_everything_reconnects(bench):
    tls, p, summary = bench
    with zenoh.open(role_config(tls, "operator")) as op:
        query(op, KEYS.run_start, {"law": "pid", "profile": "steps", "duration_s": 600.0},
              timeout_s=CLI_S)
        assert wait_for(lambda: query(op, KEYS.status)["armed"])
        trips = query(op, KEYS.status, timeout_s=QUERY_S)["watchdog_trips"]
        logged_trips = p.log("daq").count("WATCHDOG_TRIP")
        p.stop("router", signal.SIGKILL)
        assert wait_for(lambda: not _monitor(summary)["link_up"])
        # cut off from its controller, the daq drops enable (safe state) on its own
        assert wait_for(lambda: p.log("daq").count("WATCHDOG_TRIP") > logged_trips)
        p.start("router", "router", "--config", str(tls / "router.json5"))
        assert wait_for(lambda: alive(op, KEYS.alive_all) >= SERVICES | {"controller"})
        status = query(op, KEYS.status, timeout_s=QUERY_S)
        assert not status["armed"] and status["watchdog_trips"] > trips  # safe state
        assert wait_for(lambda: _monitor(summary)["link_up"])
        m0 = _monitor(summary)
        assert m0["link_drops"] >= 1 and m0["armed"] is False  # the monitor shows SAFE
        before = query(op, KEYS.status, timeout_s=QUERY_S)["latest_sample"]
        query(op, KEYS.arm, {"by": "test re-arm"}, timeout_s=QUERY_S)
        # a lock-step bench advances only on the controller's commands: data flows again
        assert wait_for(lambda: query(op, KEYS.status)["latest_sample"] > before + 200)
        assert wait_for(lambda: _monitor(summary)["states"] > m0["states"] + 100)
        m1 = _monitor(summary)
        assert m1["samples"] > m0["samples"] and m1["states"] > m0["states"]
        assert query(op, KEYS.run_stop, {}, timeout_s=CLI_S)["state"] == "idle"
        assert not query(op, KEYS.status, timeout_s=QUERY_S)["armed"]
