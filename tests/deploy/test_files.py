"""The deploy/ files: certificates and secrets, rendered configs, run requests, the screen."""

from __future__ import annotations

import re
import stat

import pytest
import zenoh
from rich.console import Console

from valvebench.analysis.monitor.state import MonitorState
from valvebench.analysis.monitor.view import render
from valvebench.analysis.supervisor import RunRequestError, parse_start
from valvebench.daq import acl
from valvebench.daq.acl import load_inventory, render_router
from valvebench.daq.errors import ConfigError
from valvebench.daq.wire import BenchKeys, Time
from valvebench.daq.wire.messages import ControllerState

from .stack import ROOT, make_secrets

ROLES = ("daq", "controller", "recorder", "analysis", "supervisor", "operator", "monitor")


@pytest.fixture(scope="module")
def tls(tmp_path_factory):
    return make_secrets(tmp_path_factory.mktemp("certs"), 17447,
                        {"alice": ("operator", ["*"])})


def test_secrets_are_private_and_configs_render(tls):
    mode = lambda p: stat.S_IMODE(p.stat().st_mode)  # noqa: E731
    secret = [tls / "ca.key", tls / "router.key", tls / "credentials.txt", tls / "router.json5",
              tls / "users" / "alice.key", tls / "users" / "alice.json5"]
    assert all(mode(p) == 0o600 for p in secret) and mode(tls) == 0o700
    users = dict(line.split(":", 1) for line in (tls / "credentials.txt").read_text().split())
    assert set(users) == {"alice"} and len(users["alice"]) == 48
    text = (tls / "users" / "alice.json5").read_text()
    assert users["alice"] in text and "@" not in text.replace("@/", "")
    zenoh.Config.from_file(str(tls / "router.json5"))
    zenoh.Config.from_file(str(tls / "users" / "alice.json5"))


def test_every_role_has_a_template_and_a_policy():
    router = (ROOT / "deploy" / "zenoh" / "router.json5").read_text()
    default = load_inventory(ROOT / "deploy" / "inventory.toml")
    assert set(ROLES) == set(acl.ROLES) == {role for role, _ in default.values()}
    for role in ROLES:
        assert (ROOT / "deploy" / "zenoh" / f"{role}.json5").is_file()
    # the template holds the default inventory's rendering: no hand edit drifts from it
    assert render_router(router, default) == router
    assert '"default_permission": "deny"' in router and "gossip: { enabled: false }" in router


def test_bad_inventories_are_named(tmp_path):
    for text, culprit in (('[users.x]\nrole = "root"\nbenches = ["*"]', "role 'root'"),
                          ('[users.x]\nrole = "daq"\nbenches = ["a/b"]', "bench id 'a/b'"),
                          ('[users.x]\nrole = "daq"', "benches must be a list"),
                          ('[users."x y"]\nrole = "daq"\nbenches = ["*"]', "user name"),
                          ("", "no [users.NAME] tables")):
        path = tmp_path / "inventory.toml"
        path.write_text(text)
        with pytest.raises(ConfigError, match=re.escape(culprit)):
            load_inventory(path)


def test_start_requests_are_checked():
    assert parse_start({"law": "pid", "profile": "steps", "seed": 3})["seed"] == 3
    for bad in ({"law": "rm -rf"}, {"profile": "../../etc/passwd"}, {"seed": "1"},
                {"duration_s": -1}, {"profile": "steps", "tuning": "/tmp/x.toml"}):
        with pytest.raises(RunRequestError):
            parse_start(bad)


def test_supervisor_keys_live_under_the_bench_root():
    k = BenchKeys("lab-a")
    assert {k.run_status, k.run_start, k.run_stop, k.run_list, k.run_summary} == {
        f"valvebench/lab-a/supervisor/{x}" for x in ("status", "start", "stop", "runs",
                                                     "summary")}


def test_the_screen_shows_link_loss_and_the_loop():
    st = MonitorState()
    st.on_link(True)
    st.on_state(ControllerState(1, 1, Time(0, 1), 1e-3, 0.0, 1e-3, 0.0, 0.0, 2e-6, 0.0,
                                *[0.0] * 8, 40.0, 3))
    st.on_metrics({"kind": "window", "dead_zone_lag_s": [0.012], "error_band_m": [-1e-6, 2e-6]})
    st.on_link(False)
    console = Console(record=True, width=120)
    console.print(render(st, "valvebench monitor: valvebench/lab-a"))
    screen = console.export_text()
    assert "LINK DOWN" in screen and "reconnecting" in screen and "12.0" in screen
    assert st.snapshot()["link_drops"] == 1
