"""Controller tuning file (``tuning.toml``) → frozen parameter tuples and ready-made laws.

Every value in the packaged ``tuning.toml`` states its source in a comment; the derivation is
in ``docs/controller-tuning.md``. Errors are :class:`TuningError` (a ValueError) naming the
file and the key. Relative friction-file paths are resolved against the tuning file's folder.
A file may start with ``base = "NAME"`` (a packaged tuning) or ``base = "FILE.toml"`` (relative
to it): its tables are then laid key by key over that file's, so a variant states only what it
changes (``tuning_smooth.toml``). ``--tuning`` takes a path or a packaged name (:data:`valvebench.controller.choices.PACKAGED`).
Overrides (``--set SECTION.KEY=VALUE`` on the command line) replace values of the file before it
is checked, so a misspelt key is an error there too, and are kept in ``Tuning.overrides``.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NamedTuple

from valvebench.controller import actuator as act
from valvebench.controller.choices import ALL_LAWS, DEFAULT_TUNING, PACKAGED
from valvebench.controller.estimator import EstimatorParams, measurement_variance
from valvebench.controller.laws import (Law, adaptive, adaptive_law, crossing, feedforward,
                                        feedforward_law, identify, identify_law, pid, pid_law)
from valvebench.controller.laws.common import ConfigError, ModelParams, number, read_toml, table
from valvebench.controller.laws.friction import Friction, FrictionFileError, load_friction
from valvebench.controller.spool_ekf import SpoolModel

DEFAULT = PACKAGED[DEFAULT_TUNING]  # the tuning used without --tuning


class TuningError(ConfigError):
    """Invalid tuning file; the message names the file and the key."""


class Tuning(NamedTuple):
    """Everything the loop needs, SI units."""

    period_s: float
    lead_s: float
    estimator: EstimatorParams
    pid: pid.PIDParams
    feedforward: feedforward.FFParams
    adaptive: adaptive.AdaptiveParams
    main_stage_map: act.MainStageMap
    two_stage_map: act.TwoStageMap
    identify: "IdentifyTuning"
    source: str  # the tuning file's path
    overrides: tuple[str, ...] = ()  # the ``section.key=value`` applied to it
    base_source: str | None = None  # the file its ``base`` key names, if any


class IdentifyTuning(NamedTuple):
    """The friction identification's loop: its law's parameters and Kalman filter."""

    law: identify.IdentifyParams
    estimator: EstimatorParams
    pass2_k_p: float = 0.0  # the two-pass sweep's second pass: k_p of its PID (N/m); 0: the law's


def _pid(tab: dict, src: str, freeze: float) -> pid.PIDParams:
    n = lambda k, **kw: number(tab, k, src, **kw)  # noqa: E731
    t_i = math.inf if tab.get("T_i") == math.inf else n("T_i", lo=1e-9)  # inf: no integrator
    return pid.PIDParams(n("k_p", lo=0), t_i, n("T_d", lo=0), n("u_i", default=0),
                         n("u_d", lo=0, default=0), n("f_d", lo=0, default=0),
                         n("i_max_n", lo=0, default=500.0),
                         n("freeze_band_m", lo=0, default=freeze),
                         n("d_speed_m_s", lo=0, default=0.0))


def _friction(tab: dict, key: str, base: Path, src: str,
              override: Friction | None = None) -> Friction:
    """The friction file named by tab[key] (relative to the tuning file), or ``override``."""
    name = tab.get(key)
    if not isinstance(name, str):
        raise TuningError(f"{src}: key {key!r} must be a path string")
    return override or load_friction(base / name)


ESTIMATOR_MODELS = ("constant_velocity", "lugre")


def _estimator(tab: dict, src: str, mech: ModelParams, base: Path,
               friction: Friction | None) -> EstimatorParams:
    """``[estimator]``: the constant-velocity Kalman filter, with ``model = "lugre"`` the spool's
    EKF on top (its ``[estimator.lugre]`` table; docs/controller-tuning.md section 16)."""
    n = lambda k, **kw: number(tab, k, src, **kw)  # noqa: E731
    est = EstimatorParams(n("q", lo=0), measurement_variance(n("noise_rms_m", lo=0),
                                                             n("lsb_m", lo=0)))
    model = tab.get("model", "constant_velocity")
    if model not in ESTIMATOR_MODELS:
        raise TuningError(f"{src}: key [estimator].model must be one of {ESTIMATOR_MODELS}, "
                          f"got {model!r}")
    if "lugre" not in tab:
        if model == "lugre":
            raise TuningError(f"{src}: model = \"lugre\" needs the table [estimator.lugre]")
        return est
    lg = table(tab, "lugre", src)
    m = lambda k, **kw: number(lg, k, src, **kw)  # noqa: E731
    substeps = m("substeps", lo=1, hi=64)
    if substeps != int(substeps):
        raise TuningError(f"{src}: key [estimator.lugre].substeps must be a whole number, "
                          f"got {substeps!r}")
    spool = SpoolModel(mech, _friction(lg, "friction_file", base, src, friction),
                       m("lag_s", lo=0), m("q_v", lo=0), m("q_d", lo=0),
                       m("centre_band_m", lo=0), int(substeps))
    return est._replace(spool=spool) if model == "lugre" else est


def _adaptive(tab: dict, src: str, common: dict, fr: Friction) -> adaptive.AdaptiveParams:
    n = lambda k, **kw: number(tab, k, src, **kw)  # noqa: E731
    scale = n("start_scale", lo=1e-3, default=1.0)
    d = fr.positive
    start = (d.sigma0 * scale, d.sigma1 * scale, (d.sigma1 + d.sigma2) * scale)
    b0 = (n("s0_lo", lo=0) * start[0], n("s0_hi", lo=0) * start[0])
    b1 = (n("s1_lo", lo=0) * start[1], n("s1_hi", lo=0) * start[1])
    b2 = (n("s_lo", lo=0) * start[2], n("s_hi", lo=0) * start[2])
    return adaptive.AdaptiveParams(
        n("k", lo=0), n("lam", lo=0), n("gamma0", lo=0), n("gamma1", lo=0), n("r0", lo=0),
        n("r1", lo=0), n("r2", lo=0), b0, b1, b2, start, common["model"], fr,
        n("track_band_m_s", lo=0, default=0), common["freeze"], common["lead"], common["delay"],
        n("v_eps", lo=0, default=0),
        common["margin"], preload_lag_s=n("preload_lag_s", lo=0, default=0.0),
        inject_v_ref=n("inject_v_ref_m_s", lo=0, default=0.0),
        pid=_feedback(tab, src, common["freeze"]), ramp_s=n("ramp_s", lo=0, default=0.0),
        crossing=_crossing(tab, src, "adaptive"))


def _crossing(tab: dict, src: str, law: str) -> crossing.CrossingParams | None:
    """The ``[law.crossing]`` table (docs/controller-tuning.md section 14), or None: not governed."""
    if "crossing" not in tab:
        return None
    t = table(tab, "crossing", src)
    d = crossing.CrossingParams._field_defaults
    n = lambda k, lo: number(t, k, src, lo=lo, default=d[k])  # noqa: E731
    limits = {"restart_s": 1e-6, "catch_up_s": 1e-6, "advance_over_s": 1e-6}
    try:
        p = crossing.CrossingParams(**{k: n(k, limits.get(k, 0.0)) for k in d})
    except ConfigError as err:  # name the table: [adaptive] and [feedforward] both have one
        raise TuningError(str(err).replace("key '", f"key '{law}.crossing.")) from err
    if not p.flip_s <= p.wait_s:
        raise TuningError(f"{src}: key '{law}.crossing.wait_s' = {p.wait_s!r} must be at least "
                          f"'{law}.crossing.flip_s' = {p.flip_s!r}: the flip waits for the "
                          "spool after its earliest time, not before")
    return p


def _feedback(tab: dict, src: str, freeze: float) -> pid.PIDParams | None:
    """The adaptive law's stabilising feedback: ``feedback = "pid"`` (the [adaptive.pid] table,
    the default when it is there) or ``"paper"`` (−k·ε − m_m·λ·ė + k_mk·x̂; the table, if
    present, is still checked)."""
    form = tab.get("feedback", "pid" if "pid" in tab else "paper")
    if form not in ("pid", "paper"):
        raise TuningError(f"{src}: key 'feedback' must be \"pid\" or \"paper\", got {form!r}")
    checked = _pid(table(tab, "pid", src), src, freeze) if form == "pid" or "pid" in tab else None
    return checked if form == "pid" else None


def _common(doc: dict, src: str) -> dict[str, Any]:
    loop, model, pre = (table(doc, k, src) for k in ("loop", "model", "preload"))
    return dict(
        period=number(loop, "period_s", src, lo=1e-6), lead=number(loop, "lead_s", src, lo=0),
        model=ModelParams(number(model, "m_m", src, lo=1e-6), number(model, "k_mk", src, lo=0),
                          number(model, "F_mk0", src, lo=0)),
        delay=number(pre, "delay_s", src, lo=0), freeze=number(pre, "freeze_band_m", src, lo=0),
        margin=number(pre, "margin_m", src, lo=0, default=math.inf))


def _maps(doc: dict, src: str) -> tuple[act.MainStageMap, act.TwoStageMap]:
    a = table(doc, "actuator", src)
    ms, ts = table(a, "main_stage", src), table(a, "two_stage", src)
    n = lambda t, k, **kw: number(t, k, src, **kw)  # noqa: E731
    return (act.MainStageMap(n(ms, "k_f", lo=1e-9), n(ms, "dead_zone_a", lo=0),
                             n(ms, "current_limit_a", lo=0)),
            act.TwoStageMap(n(ts, "area_m2", lo=1e-12), n(ts, "k_p", lo=0), n(ts, "T_i", lo=1e-9),
                            n(ts, "dead_zone_a", lo=0), n(ts, "current_limit_a", lo=0)))


class _Read(dict):
    """A TOML table that remembers which keys the loader asked for, to name the unknown ones
    (a misspelt key would otherwise fall back silently to its default)."""

    def __init__(self, doc: dict[str, Any]) -> None:
        super().__init__({k: _Read(v) if isinstance(v, dict) else v for k, v in doc.items()})
        self.asked: set[str] = set()

    def __getitem__(self, key: str) -> Any:
        self.asked.add(key)
        return super().__getitem__(key)

    def get(self, key: str, default: Any = None) -> Any:
        self.asked.add(key)
        return super().get(key, default)

    def __contains__(self, key: object) -> bool:
        self.asked.add(str(key))
        return super().__contains__(key)

    def unread(self, prefix: str = "") -> list[str]:
        """Dotted names of the keys never asked for, at any depth."""
        out = []
        for key, val in self.items():
            if key not in self.asked:
                out.append(prefix + key)
            elif isinstance(val, _Read):
                out += val.unread(f"{prefix}{key}.")
        return out


def _override(doc: dict[str, Any], assignment: str) -> None:
    """Apply one ``section.key=value`` (a TOML value, or a bare word as a string) to the parsed
    file ``doc``."""
    name, sep, text = assignment.partition("=")
    keys = name.strip().split(".")
    if not sep or len(keys) < 2 or not all(keys):
        raise TuningError(f"--set {assignment!r}: expected SECTION.KEY=VALUE, "
                          "e.g. feedforward.pid.k_p=5e5")
    try:
        value = tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:  # a bare word: a string, e.g. adaptive.feedback=paper
        value = text.strip()
    tab = doc
    for i, key in enumerate(keys[:-1]):
        inner = tab.get(key)
        if not isinstance(inner, dict):
            raise TuningError(f"--set {assignment!r}: no table [{'.'.join(keys[:i + 1])}]")
        tab = inner
    if isinstance(tab.get(keys[-1]), dict):
        raise TuningError(f"--set {assignment!r}: [{name.strip()}] is a table, set its keys")
    tab[keys[-1]] = value


def tuning_path(name_or_path: str | Path, folder: Path = Path()) -> Path:
    """A packaged tuning by name, or a ``.toml`` path (relative to ``folder``)."""
    if str(name_or_path) in PACKAGED:
        return PACKAGED[str(name_or_path)]
    path = folder / name_or_path
    if path.suffix != ".toml" and not path.exists():
        raise TuningError(f"tuning {str(name_or_path)!r}: no such file or packaged tuning "
                          f"(packaged: {', '.join(PACKAGED)})")
    return path


def _merged(under: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``under`` with every key of ``over`` laid on it, table by table."""
    out = dict(under)
    for key, val in over.items():
        out[key] = (_merged(out[key], val) if isinstance(val, dict)
                    and isinstance(out.get(key), dict) else val)
    return out


def _anchored(doc: dict[str, Any], folder: Path) -> dict[str, Any]:
    """``doc`` with its relative ``friction_file`` paths made absolute against ``folder``."""
    return {k: _anchored(v, folder) if isinstance(v, dict)
            else str(folder / v) if k == "friction_file" and isinstance(v, str) else v
            for k, v in doc.items()}


def _read_layered(path: Path) -> tuple[dict[str, Any], Path | None]:
    """(the parsed file laid over the file its ``base`` key names, that base's path or None).
    One level: a base with a base of its own is refused (the archive attaches both files)."""
    raw = _anchored(read_toml(path, TuningError), path.parent)
    parent = raw.pop("base", None)
    if parent is None:
        return raw, None
    if not isinstance(parent, str):
        raise TuningError(f"{path}: key 'base' must be a packaged name or a path string")
    base = tuning_path(parent, path.parent)
    under = _anchored(read_toml(base, TuningError), base.parent)
    if "base" in under:
        raise TuningError(f"{path}: its base {str(base)!r} has a 'base' of its own (one "
                          f"level only): start from a copy of {base.name}, which keeps its "
                          f"base {under['base']!r}")
    return _merged(under, raw), base


def load_tuning(path: str | Path | None = None, friction: Friction | None = None,
                overrides: Sequence[str] = ()) -> Tuning:
    """Read a tuning file or packaged name (None = the default); ``friction`` overrides the
    friction files, ``overrides`` are ``section.key=value`` assignments applied to it first."""
    path = tuning_path(path) if path is not None else DEFAULT
    base, overrides = path.parent, tuple(overrides)
    raw, base_file = _read_layered(path)
    for assignment in overrides:
        _override(raw, assignment)
    src = " --set ".join((str(path), *overrides))  # errors name the overrides too
    doc = _Read(raw)
    try:
        c = _common(doc, src)
        est = _estimator(table(doc, "estimator", src), src, c["model"], base, friction)
        p_pid = _pid(table(doc, "pid", src), src, c["freeze"])
        ff = table(doc, "feedforward", src)
        fr_ff = _friction(ff, "friction_file", base, src, friction)
        p_ff = feedforward.FFParams(_pid(table(ff, "pid", src), src, c["freeze"]), c["model"],
                                    fr_ff, c["lead"], c["delay"], number(ff, "v_eps", src, lo=0),
                                    c["margin"], crossing=_crossing(ff, src, "feedforward"))
        ad = table(doc, "adaptive", src)
        fr_ad = _friction(ad, "friction_file", base, src, friction)
        p_ad = _adaptive(ad, src, c, fr_ad)
        ms, ts = _maps(doc, src)
        ident = table(doc, "identification", src)
        p_id = IdentifyTuning(identify.IdentifyParams(
            _pid(table(ident, "pid", src), src, 0.0), number(ident, "hold_after_s", src, lo=0),
            number(ident, "k_step_n_m", src, lo=0), number(ident, "open_band_m", src, lo=0),
            number(ident, "lead_s", src, lo=0, default=0.0),
            _friction(ident, "friction_file", base, src) if "friction_file" in ident else None),
            EstimatorParams(number(ident, "q", src, lo=0), est.r_m2),
            number(ident, "pass2_k_p", src, lo=0, default=0.0))
    except (TuningError, FrictionFileError):
        raise
    except ConfigError as err:
        raise TuningError(str(err)) from err
    unknown = doc.unread()
    if unknown:
        raise TuningError(f"{src}: unknown key(s) {unknown}")
    return Tuning(c["period"], c["lead"], est, p_pid, p_ff, p_ad, ms, ts, p_id, str(path),
                  overrides, str(base_file) if base_file else None)


def at_loop_rate(tuning: Tuning, rate_hz: float) -> Tuning:
    """``tuning`` run at another loop rate (Hz): period 1/rate, the reference lead (section 9)
    and the crossing plan's command-counted times (:func:`crossing.at_period`, section 18) kept
    at the same number of periods; gains unchanged (docs/controller-tuning.md)."""
    period = 1.0 / rate_hz
    scale = period / tuning.period_s
    return _model_laws(tuning._replace(period_s=period, lead_s=tuning.lead_s * scale),
                       lambda lead: lead * scale, lambda p: crossing.at_period(p, scale))


def at_command_latency(tuning: Tuning, latency_s: float) -> Tuning:
    """``tuning`` on a bench whose amplifier applies a command ``latency_s`` (s) after the
    sample it answers (the bench config's ``command_latency_s``) instead of one period after,
    every time that waits for a command in flight moved by the difference: the reference lead
    (it stays the middle of the period the command acts over), the crossing plan's ``flip_s``
    and ``dwell_s`` (:func:`crossing.at_command_delay`); and the spool EKF told when each
    command takes over. Unchanged for 0 (the next cycle boundary) or one period
    (docs/controller-tuning.md section 22)."""
    shift = latency_s - tuning.period_s
    if latency_s == 0.0 or shift == 0.0:
        return tuning
    estimator = tuning.estimator._replace(command_delay_s=latency_s)
    moved = tuning._replace(lead_s=tuning.lead_s + shift, estimator=estimator)
    return _model_laws(moved, lambda lead: lead + shift,
                       lambda p: crossing.at_command_delay(p, shift))


def _model_laws(tuning: Tuning, lead: Callable[[float], float],
                plan: Callable[[crossing.CrossingParams | None], crossing.CrossingParams | None]
                ) -> Tuning:
    """``tuning`` with the feed-forward and adaptive laws' reference lead (s) and crossing plan
    mapped by ``lead`` and ``plan``: the two laws that carry their own copies of both."""
    ff, ad = tuning.feedforward, tuning.adaptive
    return tuning._replace(
        feedforward=ff._replace(lead_s=lead(ff.lead_s), crossing=plan(ff.crossing)),
        adaptive=ad._replace(lead_s=lead(ad.lead_s), crossing=plan(ad.crossing)))


def make_law(name: str, tuning: Tuning) -> Law:
    """The named law (one of :data:`ALL_LAWS`) with the tuning's parameters."""
    if name == "pid":
        return pid_law(tuning.pid)
    if name == "identify":
        return identify_law(tuning.identify.law)
    if name == "feedforward":
        return feedforward_law(tuning.feedforward)
    if name == "adaptive":
        return adaptive_law(tuning.adaptive)
    raise ValueError(f"unknown law {name!r}; expected one of {ALL_LAWS}")
