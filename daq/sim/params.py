"""Plant parameters of the simulated bench: one TOML file → frozen dataclasses, SI units.

Every value in the file carries its source as a comment (``daq/sim/paper_bench.toml``).
:func:`load_params` rejects unknown, missing, mistyped, non-finite and non-physical values with
:class:`ParamsError` naming the file and the dotted key. :func:`check_params` runs the same
value checks on parameters built in code (``dataclasses.replace``, :func:`scaled_friction`).
"""

import dataclasses
import math
import random
import tomllib
from dataclasses import dataclass, field, fields
from importlib import resources
from pathlib import Path
from typing import Any, get_type_hints

DEFAULT_FILE = "paper_bench.toml"
FIDELITIES = ("main_stage", "two_stage")


class ParamsError(ValueError):
    """A plant parameter file or value is invalid; the message names the file and the key."""


def _v(check: str) -> Any:
    """A field without default whose value must satisfy ``check`` (pos, nonneg, neg, any)."""
    return field(metadata={"check": check})


@dataclass(frozen=True)
class Model:
    fidelity: str  # "main_stage" (eq. 13/14) or "two_stage" (eqs. 1-8)
    rate_hz: float = _v("pos")  # internal integration rate (Hz)


@dataclass(frozen=True)
class FrictionRow:
    """LuGre parameters of one direction, signed as in the paper's Table 1 (SI)."""

    fs_n: float = _v("dir")  # static friction F_s (N)
    fc_n: float = _v("dir")  # Coulomb friction F_c (N)
    vs_m_s: float = _v("dir")  # Stribeck velocity v_s (m/s)
    sigma0_n_m: float = _v("pos")  # bristle stiffness (N/m)
    sigma1_n_s_m: float = _v("nonneg")  # bristle damping (N·s/m)
    sigma2_n_s_m: float = _v("nonneg")  # viscous friction (N·s/m)


@dataclass(frozen=True)
class Friction:
    positive: FrictionRow  # used for v > 0
    negative: FrictionRow  # used for v < 0; F_s, F_c, v_s negative


@dataclass(frozen=True)
class MainStage:
    mass_kg: float = _v("pos")  # m_m
    spring_n_m: float = _v("nonneg")  # k_mk
    preload_n: float = _v("nonneg")  # F_mk0, acts as F_mk0·sign(x_m)
    damping_n_s_m: float = _v("nonneg")  # B_mp
    area_m2: float = _v("pos")  # A_m
    stroke_m: float = _v("pos")  # end stop at ±stroke (m)


@dataclass(frozen=True)
class Actuator:
    """Main-stage fidelity: pilot current → force on the main spool."""

    force_per_amp_n_a: float = _v("pos")  # k_f (N/A)
    lag_s: float = _v("nonneg")  # first-order lag time constant (s); 0 = none
    dead_zone_a: float = _v("nonneg")  # pilot overlap expressed in current (A)
    current_limit_a: float = _v("pos")  # amplifier output saturation (A)


@dataclass(frozen=True)
class Pilot:
    ke_n_a: float = _v("pos")  # solenoid force gain k_e (N/A)
    mass_kg: float = _v("pos")  # m_p
    damping_n_s_m: float = _v("nonneg")  # B_pp (transient flow force included)
    spring_n_m: float = _v("nonneg")  # k_pk, each of the two centring springs (2·k_pk acts)
    flow_force_n_m: float = _v("nonneg")  # steady flow force F_ps = k·x_pi (N/m)
    friction_n: float = _v("nonneg")  # Coulomb friction, smoothed with tanh (N)
    friction_v_m_s: float = _v("pos")  # tanh smoothing velocity (m/s)
    overlap_m: float = _v("nonneg")  # x_piv
    stroke_m: float = _v("pos")  # x_ps, pilot spool stop at ±x_ps (m)


@dataclass(frozen=True)
class Hydraulics:
    kq_m2_s: float = _v("pos")  # flow gain k_q
    kc_m3_s_pa: float = _v("nonneg")  # flow-pressure coefficient k_c
    ctp_m3_s_pa: float = _v("nonneg")  # leakage C_tp
    volume_m3: float = _v("pos")  # V_t
    bulk_modulus_pa: float = _v("pos")  # β_e
    supply_pa: float = _v("pos")  # p_s


@dataclass(frozen=True)
class Sensor:
    lvdt_noise_m: float = _v("nonneg")  # RMS
    lvdt_bits: int = _v("pos")
    lvdt_range_m: float = _v("pos")  # ADC spans ±range
    pressure_noise_pa: float = _v("nonneg")  # RMS, each chamber
    pressure_bits: int = _v("pos")
    pressure_range_pa: float = _v("pos")  # ADC spans [0, range]


@dataclass(frozen=True)
class Drift:
    """F_s and F_c (both directions) × factor(t): 1 before t_start, ramp, scale after t_end."""

    fs_scale: float = _v("pos")
    fc_scale: float = _v("pos")
    t_start_s: float = _v("nonneg")
    t_end_s: float = _v("nonneg")  # == t_start_s: a step


@dataclass(frozen=True)
class BenchParams:
    model: Model
    friction: Friction
    main_stage: MainStage
    actuator: Actuator
    pilot: Pilot
    hydraulics: Hydraulics
    sensor: Sensor
    drift: Drift
    source: str = field(default="<code>", metadata={"check": "skip"})  # where they came from


def load_params(path: str | Path | None = None) -> BenchParams:
    """Read and validate a plant parameter TOML; None = the packaged ``paper_bench.toml``."""
    if path is None:
        source = f"daq/sim/{DEFAULT_FILE}"
        text = resources.files(__package__).joinpath(DEFAULT_FILE).read_text()
    else:
        source = str(path)
        try:
            text = Path(path).read_text()
        except OSError as err:
            raise ParamsError(f"{source}: cannot read: {err.strerror}") from err
    try:
        table = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ParamsError(f"{source}: not valid TOML: {err}") from err
    params = _build(BenchParams, table, source, "")
    return check_params(dataclasses.replace(params, source=source))


def _build(cls: type, table: Any, source: str, prefix: str) -> Any:
    """Instantiate dataclass ``cls`` from a TOML table, checking keys and types."""
    if not isinstance(table, dict):
        raise ParamsError(f"{source}: {prefix.rstrip('.') or '<root>'}: expected a table")
    hints = get_type_hints(cls)
    names = [f.name for f in fields(cls) if f.name != "source"]
    for key in table:
        if key not in names:
            raise ParamsError(f"{source}: unknown key {prefix}{key}")
    kwargs = {}
    for name in names:
        key = prefix + name
        if name not in table:
            raise ParamsError(f"{source}: missing key {key}")
        kwargs[name] = _typed(hints[name], table[name], source, key)
    return cls(**kwargs)


def _typed(hint: type, value: Any, source: str, key: str) -> Any:
    if dataclasses.is_dataclass(hint):
        return _build(hint, value, source, key + ".")
    ok = {float: isinstance(value, (int, float)), int: isinstance(value, int),
          str: isinstance(value, str)}[hint] and not isinstance(value, bool)
    if not ok:
        raise ParamsError(f"{source}: {key} must be {hint.__name__}, got {value!r}")
    return float(value) if hint is float else value


def check_params(params: BenchParams) -> BenchParams:
    """Check finiteness, signs and cross-field relations; returns ``params`` unchanged."""
    src = params.source
    _check_values(params, src, "")
    if params.model.fidelity not in FIDELITIES:
        raise ParamsError(f"{src}: model.fidelity must be one of {FIDELITIES}")
    fr = params.friction
    for name in ("sigma0_n_m", "sigma1_n_s_m"):
        if getattr(fr.positive, name) != getattr(fr.negative, name):
            raise ParamsError(f"{src}: friction.negative.{name} must equal the positive row "
                              "(one bristle state z serves both directions)")
    if params.drift.t_end_s < params.drift.t_start_s:
        raise ParamsError(f"{src}: drift.t_end_s must be >= drift.t_start_s")
    if not 2 <= params.sensor.lvdt_bits <= 32 or not 2 <= params.sensor.pressure_bits <= 32:
        raise ParamsError(f"{src}: sensor.lvdt_bits / sensor.pressure_bits must be in 2..32")
    if params.pilot.overlap_m >= params.pilot.stroke_m:
        raise ParamsError(f"{src}: pilot.overlap_m must be < pilot.stroke_m")
    return params


def _check_values(obj: Any, src: str, prefix: str) -> None:
    for f in fields(obj):
        value, key, check = getattr(obj, f.name), prefix + f.name, f.metadata.get("check")
        if f.name == "negative":
            _check_row(value, src, key)
        elif dataclasses.is_dataclass(value):
            _check_values(value, src, key + ".")
        elif check and check != "skip":
            _check_one(value, check, src, key)


def _check_row(row: FrictionRow, src: str, prefix: str) -> None:
    """The negative row: F_s, F_c, v_s keep the paper's negative signs."""
    for f in fields(row):
        check = "negdir" if f.metadata["check"] == "dir" else f.metadata["check"]
        _check_one(getattr(row, f.name), check, src, f"{prefix}.{f.name}")


def _check_one(value: float, check: str, src: str, key: str) -> None:
    if not math.isfinite(value):
        raise ParamsError(f"{src}: {key} must be finite, got {value!r}")
    bad = {"pos": value <= 0, "dir": value <= 0, "nonneg": value < 0,
           "negdir": value >= 0, "any": False}[check]
    if bad:
        want = {"pos": "> 0", "dir": "> 0", "nonneg": ">= 0", "negdir": "< 0"}[check]
        raise ParamsError(f"{src}: {key} must be {want}, got {value!r}")


def scaled_friction(params: BenchParams, fs: float = 1.0, fc: float = 1.0, vs: float = 1.0,
                    sigma0: float = 1.0, sigma1: float = 1.0, sigma2: float = 1.0) -> BenchParams:
    """Both friction rows with their parameters multiplied by the given factors (checked)."""
    def scale(row: FrictionRow) -> FrictionRow:
        return FrictionRow(row.fs_n * fs, row.fc_n * fc, row.vs_m_s * vs, row.sigma0_n_m * sigma0,
                           row.sigma1_n_s_m * sigma1, row.sigma2_n_s_m * sigma2)

    fr = Friction(scale(params.friction.positive), scale(params.friction.negative))
    return check_params(dataclasses.replace(params, friction=fr))


def with_drift(params: BenchParams, fs_scale: float = 1.0, fc_scale: float = 1.0,
               t_start_s: float = 0.0, t_end_s: float | None = None) -> BenchParams:
    """Set the friction drift: F_s, F_c ramp linearly to ×scale over [t_start, t_end] (s);
    ``t_end_s=None`` = a step at ``t_start_s``."""
    end = t_start_s if t_end_s is None else t_end_s
    drift = Drift(float(fs_scale), float(fc_scale), float(t_start_s), float(end))
    return check_params(dataclasses.replace(params, drift=drift))


def at_rate(params: BenchParams, rate_hz: float) -> BenchParams:
    """The same bench integrated at ``rate_hz`` (Hz), e.g. to check that a result does not
    depend on the integration step (daq/sim/lugre.py)."""
    model = dataclasses.replace(params.model, rate_hz=float(rate_hz))
    return check_params(dataclasses.replace(params, model=model,
                                            source=f"{params.source} (at {rate_hz:g} Hz)"))


def random_friction(params: BenchParams, seed: int, spread: float = 0.4,
                    xi: float = 0.7) -> BenchParams:
    """Friction drawn uniformly within ±``spread`` of the file's, for identification studies.

    Drawn independently: F_c, the Stribeck excess F_s − F_c and v_s of each direction, and
    σ0, σ2 (shared by both rows, as in the paper's tables); σ1 then follows eq. (36),
    σ1 + σ2 = 2ξ·√(m_m·(k_mk + σ0)), which is the relation the identification assumes.
    Drawing the excess rather than F_s keeps F_s > F_c; F_s still moves by about ±40 %.
    """
    rng = random.Random(seed)
    draw = lambda v: v * rng.uniform(1.0 - spread, 1.0 + spread)  # noqa: E731
    ms, pos = params.main_stage, params.friction.positive
    sigma0, sigma2 = draw(pos.sigma0_n_m), draw(pos.sigma2_n_s_m)
    sigma1 = max(0.0, 2.0 * xi * math.sqrt(ms.mass_kg * (ms.spring_n_m + sigma0)) - sigma2)

    def row(r: FrictionRow) -> FrictionRow:
        fc = draw(r.fc_n)
        return FrictionRow(fc + draw(r.fs_n - r.fc_n), fc, draw(r.vs_m_s), sigma0, sigma1, sigma2)

    fr = Friction(row(params.friction.positive), row(params.friction.negative))
    return check_params(dataclasses.replace(params, friction=fr,
                                            source=f"{params.source} (random friction, seed {seed})"))
