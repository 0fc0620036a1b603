"""Bench configuration: defaults, overrides, and errors that name the key."""

from __future__ import annotations

import pytest

from daq.config import load_bench_config
from daq.errors import ConfigError


def test_the_embedded_default_is_a_simulated_bench_on_the_virtual_bus():
    cfg = load_bench_config()
    assert cfg.sim.enabled and cfg.bus["interface"] == "virtual"
    assert cfg.period_s == pytest.approx(1e-3) and cfg.watchdog.periods == 3


def test_a_file_and_overrides(tmp_path):
    path = tmp_path / "bench.toml"
    path.write_text('bench_id = "rig-2"\nrate_hz = 2000\n[watchdog]\nperiods = 5\n')
    cfg = load_bench_config(path, **{"watchdog.periods": 7})
    assert (cfg.bench_id, cfg.rate_hz, cfg.watchdog.periods) == ("rig-2", 2000.0, 7)
    assert cfg.source == str(path)


@pytest.mark.parametrize("text,needle", [
    ("rate_hz = -1", "rate_hz must be > 0"),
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
