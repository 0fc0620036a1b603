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
from .wire.dbc import cycle_bits


@dataclass(frozen=True)
class CommandLimits:
    """Validation and clamping of amplifier commands (docs/design.md section 6)."""

    current_limit_a: float = 2.0  # |i| is clamped to this (A)
    current_reject_a: float = 3.2  # |i| above this is rejected as out of range (A); DBC range
    slew_limit_a_s: float = 2000.0  # |di/dt| is clamped to this (A/s)
    stale_periods: int = 2  # a command answering a sample this many periods old is stale
    safe_current_a: float = 0.0  # current sent with enable dropped when tripped/disarmed (A)
    per_sample: int = 8  # commands read per bench sample; the rest never decoded (daq.service)


@dataclass(frozen=True)
class WatchdogConfig:
    periods: int = 3  # trip after this many bench periods without a valid fresh command
    wall_timeout_s: float = 0.05  # real time: trip after this long with no valid command (s)
    stall_limit_s: float = 60.0  # lock-step: trip after this long without progress (s)
    saturated_s: float = 0.125  # trip when the current was at its limit for more than this …
    saturation_window_s: float = 0.25  # … of the last this long (s); saturated_s = window: off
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
class RealtimeConfig:
    """Opt-in process settings of the 1 kHz services, daq and controller (daq/realtime.py;
    applied at start, before any service thread exists, so that every thread inherits them)."""

    priority: int = 0  # SCHED_FIFO priority of the process's threads (1 … 48); 0 = normal
    cpus: list[int] = field(default_factory=list)  # CPU affinity; [] = any CPU
    lock_memory: bool = False  # mlockall: no page fault on the 1 kHz path


@dataclass(frozen=True)
class BenchConfig:
    bench_id: str = "bench0"
    unit_under_test: str = ""  # the valve on the bench (model, serial): the report's cover
    operator: str = ""  # who runs the bench: the report's cover
    rate_hz: float = 1000.0  # bench cycle rate (Hz)
    command_latency_s: float = 0.0  # sample → amplifier applying its answer (s); 0: one period
    dead_band_m: float = 50e-6  # centre dead band half width d for dead-zone lag (m)
    bus: dict[str, Any] = field(default_factory=dict)  # python-can Bus kwargs
    bus_load_limit: float = 0.8  # refuse a rate_hz whose worst-case CAN load exceeds this share
    can_log: str = ""  # also write every received frame to this python-can log file
    command: CommandLimits = field(default_factory=CommandLimits)
    watchdog: WatchdogConfig = field(default_factory=WatchdogConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    replay: ReplayConfig = field(default_factory=ReplayConfig)
    realtime: RealtimeConfig = field(default_factory=RealtimeConfig)
    source: str = "<defaults>"  # where this configuration came from

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz

    @property
    def command_delay_s(self) -> float:
        """How long after sample k the command answering it starts to drive the valve (s):
        ``command_latency_s``, or one period (the next cycle boundary) when that is 0."""
        return self.command_latency_s or self.period_s

    @property
    def lockstep(self) -> bool:
        """Whether this daq runs a simulated bench in lock-step."""
        return self.sim.enabled and not self.replay.file and self.sim.mode == "lockstep"


def _build(cls: type, table: dict[str, Any], where: str) -> Any:
    hints = get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)} - {"source"}
    unknown = set(table) - names
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {sorted(unknown)}; known: {sorted(names)}")
    values = {}
    for name, value in table.items():
        kind = hints[name]
        if isinstance(kind, type) and dataclasses.is_dataclass(kind):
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


#: Hard bounds of the safety-relevant values, whatever the file says (issue 19); each key is
#: refused outside [low, high] with the reason. Keys whose bound depends on ``rate_hz`` are
#: given per period in :func:`_bounds`.
RATE_HZ = (10.0, 10_000.0)  # Hz: below, a period-count watchdog takes seconds to answer (and
#                             1e-9 Hz asked the plant to integrate 1e9 s in one step); above,
#                             a Python daq cannot keep the period, nor CAN carry the frames
MAX_WATCHDOG_S = 1.0  # s: the longest a valve may stay enabled on a dead controller's last
#                       command in real time (watchdog.periods × period, wall_timeout_s)
STALL_LIMIT_S = (1.0, 3600.0)  # s: lock-step only (the bench waits for its controller, so a
#                                 slow machine is no fault); longer leaves a dead run armed
SATURATION_WINDOW_S = 10.0  # s: a limit cycle banging between the current limits for longer
#                              hammers a real valve's stops and pilot; a window is kept per period
STALE_PERIODS = (1, 10)  # periods: an older answer reacts to a state long gone
PER_SAMPLE = (1, 100)  # commands: a controller sends one per sample (a late one, a release and
#                        a resend fit in a few); more per sample is a flood that costs samples
SLEW_LIMIT_A_S = (1.0, 20_000.0)  # A/s: 2 A in 0.1 ms is beyond any pilot amplifier's
#                                    current loop; faster would be no limit at all
CURRENT_LIMIT_A = 3.2767  # A: the DBC's CurrentDemand range
RT_PRIORITY = (0, 48)  # SCHED_FIFO: the watchdog timer runs one above; 50 and up: kernel IRQs
NOMINAL_BITRATE = 1_000_000  # bit/s: the bench bus when [bus] names none (virtual, or python-can's
#                              own configuration): the simulated bench stands for the real one


def bus_load(cfg: BenchConfig) -> float:
    """Worst-case share of the CAN bus one bench cycle per period takes (every DBC frame once,
    most stuff bits) at ``cfg.rate_hz`` and the bus's bit rate."""
    return cycle_bits() * cfg.rate_hz / float(cfg.bus.get("bitrate") or NOMINAL_BITRATE)


def _bounds(cfg: BenchConfig) -> dict[str, tuple[float, float, float, str]]:
    """key → (value, low, high, reason) of the bounded values of ``cfg`` but ``rate_hz``."""
    w, c, period = cfg.watchdog, cfg.command, 1.0 / cfg.rate_hz
    return {
        "watchdog.periods": (w.periods, 1, max(1, int(MAX_WATCHDOG_S / period)),
                             f"at most {MAX_WATCHDOG_S} s of periods at rate_hz"),
        "watchdog.wall_timeout_s": (w.wall_timeout_s, period, MAX_WATCHDOG_S,
                                    "from one period (shorter trips a healthy loop) to "
                                    f"{MAX_WATCHDOG_S} s enabled without a valid command"),
        "watchdog.stall_limit_s": (w.stall_limit_s, *STALL_LIMIT_S,
                                   "lock-step stall limit; a dead controller's token trips first"),
        "watchdog.saturation_window_s": (w.saturation_window_s, period, SATURATION_WINDOW_S,
                                         f"from one period to {SATURATION_WINDOW_S} s of a "
                                         "saturated current"),
        "watchdog.saturated_s": (w.saturated_s, period, w.saturation_window_s,
                                 "from one period to the window (the window: never trips)"),
        "command.stale_periods": (c.stale_periods, *STALE_PERIODS,
                                  "an older answer reacts to a state long gone"),
        "command.per_sample": (c.per_sample, *PER_SAMPLE,
                               "a controller sends one per sample; more is a flood"),
        "command.slew_limit_a_s": (c.slew_limit_a_s, *SLEW_LIMIT_A_S,
                                   "faster than a pilot amplifier's current loop is no limit"),
        "command.current_limit_a": (c.current_limit_a, 1e-3, CURRENT_LIMIT_A,
                                    "the DBC's CurrentDemand range"),
        "command_latency_s": (cfg.command_latency_s, 0.0, period,
                              "0: the next cycle boundary; later than one period the bench's "
                              "latch and the controller's estimator hold too few commands"),
    }


def _check_bound(where: str, key: str, value: float, low: float, high: float, why: str) -> None:
    if not low <= value <= high:
        raise ConfigError(f"{where}: {key} must be in [{low:g}, {high:g}] ({why}), got {value}")


def _validate(cfg: BenchConfig) -> BenchConfig:
    where = cfg.source
    if cfg.dead_band_m <= 0:
        raise ConfigError(f"{where}: dead_band_m must be > 0, got {cfg.dead_band_m}")
    _check_bound(where, "rate_hz", cfg.rate_hz, *RATE_HZ,  # first: the others depend on it
                 "the rates a Python daq and a CAN bus can keep")
    for key, bound in _bounds(cfg).items():
        _check_bound(where, key, *bound)
    _check_bound(where, "bus_load_limit", cfg.bus_load_limit, 0.01, 1.0, "a share of the bus")
    if bus_load(cfg) > cfg.bus_load_limit:
        raise ConfigError(
            f"{where}: rate_hz = {cfg.rate_hz:g} puts {bus_load(cfg):.0%} worst-case load on the "
            f"{float(cfg.bus.get('bitrate') or NOMINAL_BITRATE) / 1e6:g} Mbit/s bus "
            f"({cycle_bits()} bits per cycle), above bus_load_limit = {cfg.bus_load_limit:g}")
    if not cfg.command.current_limit_a <= cfg.command.current_reject_a <= CURRENT_LIMIT_A:
        raise ConfigError(f"{where}: need command.current_limit_a <= current_reject_a <= 3.2767 A")
    if abs(cfg.command.safe_current_a) > cfg.command.current_limit_a:
        raise ConfigError(f"{where}: command.safe_current_a is beyond current_limit_a")
    if cfg.sim.mode not in ("realtime", "lockstep"):
        raise ConfigError(f"{where}: sim.mode must be 'realtime' or 'lockstep'")
    if cfg.replay.speed not in ("recorded", "fast"):
        raise ConfigError(f"{where}: replay.speed must be 'recorded' or 'fast'")
    _check_bound(where, "realtime.priority", cfg.realtime.priority, *RT_PRIORITY,
                 "0 = normal scheduling; SCHED_FIFO below the kernel's interrupt threads (50), "
                 "one below the watchdog timer's")
    if not all(isinstance(c, int) and not isinstance(c, bool) and c >= 0
               for c in cfg.realtime.cpus):
        raise ConfigError(f"{where}: realtime.cpus must be CPU numbers >= 0, "
                          f"got {cfg.realtime.cpus!r}")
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
