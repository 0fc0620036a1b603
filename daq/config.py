"""The bench configuration (``--bench-config FILE.toml``), resolved once into a frozen object.

Layers, highest first: CLI options, the bench file, python-can's own configuration (for the
bus: ``~/.canrc``, ``$CAN_INTERFACE`` … through :func:`can.util.load_config`), the packaged
default ``daq/default_bench.toml`` (simulated bench on python-can's virtual bus).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, get_type_hints

from .errors import ConfigError


@dataclass(frozen=True)
class CommandLimits:
    """Validation and clamping of amplifier commands (DESIGN section 6)."""

    current_limit_a: float = 2.0  # |i| is clamped to this (A)
    current_reject_a: float = 3.2  # |i| above this is rejected as out of range (A); DBC range
    slew_limit_a_s: float = 2000.0  # |di/dt| is clamped to this (A/s)
    stale_periods: int = 2  # a command answering a sample this many periods old is stale
    safe_current_a: float = 0.0  # current sent with enable dropped when tripped/disarmed (A)


#: the wall-clock watchdog of a lock-step bench: the bench cannot move without a command, so
#: this only has to catch a controller that died, not a slow one (a loaded machine stalls a
#: Python process for 100 ms now and then, measured)
LOCKSTEP_WALL_TIMEOUT_S = 2.0


@dataclass(frozen=True)
class WatchdogConfig:
    periods: int = 3  # trip after this many bench periods without a valid fresh command
    wall_timeout_s: float = 0.05  # trip after this long with no valid command at all (s)
    arm_on_start: bool = False  # arm without an operator action (embedded demo only)


@dataclass(frozen=True)
class SimConfig:
    enabled: bool = True  # run the simulated bench in this process, on the virtual bus
    params: str = ""  # plant parameter TOML path; "" = the packaged paper parameters
    mode: str = "realtime"  # "realtime" (wall-clock paced) or "lockstep"
    seed: int = 0  # LVDT noise seed


@dataclass(frozen=True)
class ReplayConfig:
    file: str = ""  # CAN log (BLF/ASC/candump …) used as the input bus; "" = no replay
    speed: str = "recorded"  # "recorded" (original timing) or "fast" (as fast as possible)


@dataclass(frozen=True)
class BenchConfig:
    bench_id: str = "bench0"
    rate_hz: float = 1000.0  # bench cycle rate (Hz)
    dead_band_m: float = 50e-6  # centre dead band half width d for dead-zone lag (m)
    bus: dict[str, Any] = field(default_factory=dict)  # python-can Bus kwargs
    can_log: str = ""  # also write every received frame to this python-can log file
    command: CommandLimits = field(default_factory=CommandLimits)
    watchdog: WatchdogConfig = field(default_factory=WatchdogConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    replay: ReplayConfig = field(default_factory=ReplayConfig)
    source: str = "<defaults>"  # where this configuration came from

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz

    @property
    def lockstep(self) -> bool:
        """Whether this daq runs a simulated bench in lock-step."""
        return self.sim.enabled and not self.replay.file and self.sim.mode == "lockstep"

    @property
    def wall_timeout_s(self) -> float:
        """The wall-clock watchdog in force (s): see :data:`LOCKSTEP_WALL_TIMEOUT_S`."""
        wall = self.watchdog.wall_timeout_s
        return max(wall, LOCKSTEP_WALL_TIMEOUT_S) if self.lockstep else wall


def _build(cls: type, table: dict[str, Any], where: str) -> Any:
    hints = get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)} - {"source"}
    unknown = set(table) - names
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {sorted(unknown)}; known: {sorted(names)}")
    values = {}
    for name, value in table.items():
        kind = hints[name]
        if dataclasses.is_dataclass(kind):
            if not isinstance(value, dict):
                raise ConfigError(f"{where}.{name}: expected a table")
            values[name] = _build(kind, value, f"{where}.{name}")
        else:
            values[name] = _check_value(kind, value, f"{where}.{name}")
    return cls(**values)


def _check_value(kind: Any, value: Any, where: str) -> Any:
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    base = getattr(kind, "__origin__", kind)
    if not isinstance(value, base) or (base is int and isinstance(value, bool)):
        raise ConfigError(f"{where}: expected {getattr(base, '__name__', base)}, got {value!r}")
    if base is float and not math.isfinite(value):
        raise ConfigError(f"{where}: must be finite, got {value!r}")
    return value


def _validate(cfg: BenchConfig) -> BenchConfig:
    where = cfg.source
    positive = {"rate_hz": cfg.rate_hz, "dead_band_m": cfg.dead_band_m,
                "command.current_limit_a": cfg.command.current_limit_a,
                "command.slew_limit_a_s": cfg.command.slew_limit_a_s,
                "command.stale_periods": cfg.command.stale_periods,
                "watchdog.periods": cfg.watchdog.periods,
                "watchdog.wall_timeout_s": cfg.watchdog.wall_timeout_s}
    for key, value in positive.items():
        if value <= 0:
            raise ConfigError(f"{where}: {key} must be > 0, got {value}")
    if not cfg.command.current_limit_a <= cfg.command.current_reject_a <= 3.2767:
        raise ConfigError(f"{where}: need command.current_limit_a <= current_reject_a <= 3.2767 A")
    if abs(cfg.command.safe_current_a) > cfg.command.current_limit_a:
        raise ConfigError(f"{where}: command.safe_current_a is beyond current_limit_a")
    if cfg.sim.mode not in ("realtime", "lockstep"):
        raise ConfigError(f"{where}: sim.mode must be 'realtime' or 'lockstep'")
    if cfg.replay.speed not in ("recorded", "fast"):
        raise ConfigError(f"{where}: replay.speed must be 'recorded' or 'fast'")
    return cfg


def load_bench_config(path: str | Path | None = None, **overrides: Any) -> BenchConfig:
    """Read a bench TOML (None = packaged default), apply ``overrides`` (dotted keys allowed:
    ``{"sim.mode": "lockstep"}``), validate and return it; :class:`ConfigError` names the key."""
    if path is None:
        text, source = resources.files(__package__).joinpath("default_bench.toml").read_text(), \
            "daq/default_bench.toml"
    else:
        try:
            text, source = Path(path).read_text(), str(path)
        except OSError as err:
            raise ConfigError(f"bench config {path}: {err.strerror}") from err
    try:
        table = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"bench config {source}: not valid TOML: {err}") from err
    for dotted, value in overrides.items():
        *parents, leaf = dotted.split(".")
        node = table
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    cfg = _build(BenchConfig, table, source)
    return _validate(dataclasses.replace(cfg, source=source))
