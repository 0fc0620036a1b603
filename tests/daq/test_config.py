"""Bench configuration: defaults, overrides, and errors that name the key."""

from __future__ import annotations

import re

import pytest

from valvebench.daq.config import load_bench_config
from valvebench.daq.errors import ConfigError


def test_the_embedded_default_is_a_simulated_bench_on_the_virtual_bus():
    cfg = load_bench_config()
    assert cfg.sim.enabled and cfg.bus["interface"] == "virtual"
    assert cfg.period_s == pytest.approx(1e-3) and cfg.watchdog.periods == 3


def test_a_file_and_overrides(tmp_path):
    path = tmp_path / "bench.toml"
    path.write_text('bench_id = "rig-2"\nrate_hz = 2000\nbus_load_limit = 0.85\n[watchdog]\nperiods = 5\n')
    cfg = load_bench_config(path, **{"watchdog.periods": 7})
    assert (cfg.bench_id, cfg.rate_hz, cfg.watchdog.periods) == ("rig-2", 2000.0, 7)
    assert cfg.source == str(path)


@pytest.mark.parametrize("text,needle", [
    ("rate_hz = -1", "rate_hz must be in [10, 10000]"),
    ("rate_hz = 'fast'", "rate_hz: expected float"),
    ("[watchdog]\nperiod = 3", "unknown key(s) ['period']"),
    ("[command]\ncurrent_limit_a = 3.0\ncurrent_reject_a = 2.0", "current_limit_a"),
    ("[sim]\nmode = 'warp'", "sim.mode"),
    ("rate_hz = nan", "must be finite"),
    ("this is not toml", "not valid TOML"),
])
def test_bad_files_name_the_file_and_key(tmp_path, text, needle):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_bench_config(path)
    assert needle in str(err.value) and "bad.toml" in str(err.value)


def test_a_missing_file():
    with pytest.raises(ConfigError, match="nope.toml"):
        load_bench_config("nope.toml")


@pytest.mark.parametrize("key,value,needle", [
    ("rate_hz", 1e-9, "rate_hz must be in [10, 10000]"),
    ("rate_hz", 1e6, "rate_hz must be in [10, 10000]"),
    ("watchdog.periods", 2**63 - 1, "watchdog.periods must be in [1, 1000]"),
    ("watchdog.periods", 0, "watchdog.periods must be in [1, 1000]"),
    ("watchdog.wall_timeout_s", 1e300, "watchdog.wall_timeout_s must be in [0.001, 1]"),
    ("watchdog.wall_timeout_s", 1e-4, "watchdog.wall_timeout_s must be in [0.001, 1]"),
    ("watchdog.stall_limit_s", 1e6, "watchdog.stall_limit_s must be in [1, 3600]"),
    ("watchdog.saturation_window_s", 1e-4, "watchdog.saturation_window_s must be in [0.001, 10]"),
    ("watchdog.saturation_window_s", 60.0, "watchdog.saturation_window_s must be in [0.001, 10]"),
    ("watchdog.saturated_s", 0.3, "watchdog.saturated_s must be in [0.001, 0.25]"),
    ("command.stale_periods", 1000, "command.stale_periods must be in [1, 10]"),
    ("command.slew_limit_a_s", 1e9, "command.slew_limit_a_s must be in [1, 20000]"),
    ("command.current_limit_a", 0.0, "command.current_limit_a must be in [0.001, 3.2767]"),
    ("command.per_sample", 0, "command.per_sample must be in [1, 100]"),
    ("command_latency_s", -1e-4, "command_latency_s must be in [0, 0.001]"),
    ("command_latency_s", 1.5e-3, "command_latency_s must be in [0, 0.001]"),
])
def test_safety_relevant_values_out_of_their_bounds_are_refused_naming_key_and_bound(
        key, value, needle):
    """Issue 19: a watchdog configured away (periods 2**63-1, wall 1e300) was accepted."""
    with pytest.raises(ConfigError, match=re.escape(needle)) as err:
        load_bench_config(None, **{key: value})
    assert str(err.value).endswith(f"got {value}")


def test_the_periods_bound_follows_the_rate():
    """At most 1 s of periods: 10 at 10 Hz, 1000 at 1 kHz."""
    assert load_bench_config(None, rate_hz=10.0, **{"watchdog.periods": 10,
                                                   "watchdog.wall_timeout_s": 0.1})
    with pytest.raises(ConfigError, match=re.escape("watchdog.periods must be in [1, 10]")):
        load_bench_config(None, rate_hz=10.0, **{"watchdog.periods": 11,
                                                "watchdog.wall_timeout_s": 0.1})


def test_the_command_latency_is_one_period_unless_set_and_at_most_one():
    """0 (the default): the amplifier applies a command at the next cycle boundary."""
    assert load_bench_config().command_delay_s == 1e-3
    assert load_bench_config(command_latency_s=0.3e-3).command_delay_s == 0.3e-3
    assert load_bench_config(rate_hz=500.0, command_latency_s=1.5e-3).command_delay_s == 1.5e-3
    with pytest.raises(ConfigError, match=re.escape("command_latency_s must be in [0, 0.0005]")):
        load_bench_config(rate_hz=2000.0, bus_load_limit=0.85, command_latency_s=0.6e-3)


def test_a_rate_the_bus_cannot_carry_is_refused():
    """Every DBC frame once per cycle, worst-case stuffing: 3 × 135 bits. 2 kHz on 1 Mbit/s is
    81 %, above the default 80 % limit; a 2 Mbit/s bus or a raised limit carries it."""
    from valvebench.daq.config import bus_load
    from valvebench.daq.wire.dbc import bench_database, cycle_bits, frame_bits

    assert frame_bits(8) == 111 + 24 and frame_bits(0) == 47 + 8  # SOF…IFS + stuff bits
    assert cycle_bits() == sum(frame_bits(m.length) for m in bench_database().messages) == 405
    assert bus_load(load_bench_config()) == pytest.approx(0.405)
    with pytest.raises(ConfigError, match=r"rate_hz = 2000 puts 81% worst-case load .* 0\.8"):
        load_bench_config(rate_hz=2000.0)
    assert load_bench_config(rate_hz=2000.0, bus_load_limit=0.85).rate_hz == 2000.0
    assert load_bench_config(rate_hz=2000.0, **{"bus.bitrate": 2_000_000}).rate_hz == 2000.0
    with pytest.raises(ConfigError, match="bus_load_limit must be in"):
        load_bench_config(bus_load_limit=1.5)


def test_zenoh_config_comes_from_ZENOH_CONFIG_unless_named(monkeypatch, tmp_path):
    import argparse

    from valvebench.daq.zconf import add_zenoh_arguments, zenoh_config

    conf = tmp_path / "peer.json5"
    conf.write_text('{ mode: "client", scouting: { multicast: { enabled: false } } }')
    monkeypatch.setenv("ZENOH_CONFIG", str(conf))
    parser = argparse.ArgumentParser()
    add_zenoh_arguments(parser)
    args = parser.parse_args([])
    assert args.config == str(conf)
    assert '"client"' in zenoh_config(args).get_json("mode")
    assert parser.parse_args(["--config", "other.json5"]).config == "other.json5"
    monkeypatch.delenv("ZENOH_CONFIG")
    parser = argparse.ArgumentParser()
    add_zenoh_arguments(parser)
    assert parser.parse_args([]).config is None  # the embedded loopback peer


def test_a_client_listens_on_nothing_unless_told():
    """``--mode client`` without ``--config``: the embedded default's listener (the daq's
    127.0.0.1:7447) is not bound; zenoh binds a client's listen endpoints."""
    import argparse
    import json

    from valvebench.daq.zconf import EMBEDDED_ENDPOINT, add_zenoh_arguments, endpoints, zenoh_config

    parser = argparse.ArgumentParser()
    add_zenoh_arguments(parser)
    client = zenoh_config(parser.parse_args(["--mode", "client", "-e", "tcp/127.0.0.1:1"]),
                          default_listen=[EMBEDDED_ENDPOINT])
    assert endpoints(client, "listen") == []
    told = zenoh_config(parser.parse_args(["--mode", "client", "-l", "tcp/127.0.0.1:0"]),
                        default_listen=[EMBEDDED_ENDPOINT])
    assert endpoints(told, "listen") == ["tcp/127.0.0.1:0"]
    peer = zenoh_config(parser.parse_args([]), default_listen=[EMBEDDED_ENDPOINT])
    assert json.loads(peer.get_json("listen/endpoints")) == [EMBEDDED_ENDPOINT]
