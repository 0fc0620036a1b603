"""The monitor's screen (rich): one table per concern, drawn from a MonitorState."""

from __future__ import annotations

import math
import time

from rich.console import Group
from rich.panel import Panel
from rich.table import Table
from rich.text import Text

from .state import SERVICES, MonitorState


def _um(x: float | None) -> str:
    return "—" if x is None or not math.isfinite(x) else f"{x * 1e6:+9.1f} µm"


def _num(x: float | None, fmt: str = "{:.4g}") -> str:
    return "—" if x is None or not math.isfinite(x) else fmt.format(x)


def render(st: MonitorState, title: str) -> Group:
    return Group(_link(st, title), _loop(st), _services(st), _events(st))


def _link(st: MonitorState, title: str) -> Panel:
    since = time.monotonic() - st.link_changed
    if st.link_up:
        text = Text(f"LINK UP ({since:.0f} s)  drops: {st.link_drops}", style="bold green")
    else:
        text = Text(f"LINK DOWN for {since:.0f} s: reconnecting to the router…  "
                    f"drops: {st.link_drops}", style="bold white on red")
    return Panel(text, title=title, expand=True)


def _loop(st: MonitorState) -> Table:
    t = Table(title="control loop", expand=True, show_header=False)
    t.add_column(style="cyan", no_wrap=True)
    t.add_column(justify="right")
    t.add_column(style="cyan", no_wrap=True)
    t.add_column(justify="right")
    m, s = st.metrics, st.status
    band = "—" if st.error_min_m > st.error_max_m else \
        f"[{_um(st.error_min_m).strip()}, {_um(st.error_max_m).strip()}]"
    lags = m.get("dead_zone_lag_s") or []
    lat = s.get("latency_us") or {}
    rows: list[tuple[str, str, str, str | Text]] = [
        ("position x_m", _um(st.position_m), "samples / states", f"{st.samples} / {st.states}"),
        ("reference x_d", _um(st.x_ref_m), "compute (µs)", _num(st.compute_us, "{:.0f}")),
        ("error e", _um(st.error_m), "loop latency p50/p99 (µs)",
         f"{_num(lat.get('p50'), '{:.0f}')} / {_num(lat.get('p99'), '{:.0f}')}"),
        ("error band so far", band, "deadline misses", str(s.get("deadline_misses", "—"))),
        ("band (last metrics)", " … ".join(_um(x).strip() for x in m.get("error_band_m", [])) or "—",
         "watchdog", _watchdog(s)),
        ("dead-zone lag (ms)", " ".join(f"{x * 1e3:.1f}" for x in lags[-8:]) or "—",
         "metrics msgs", f"{st.metrics_msgs} ({m.get('kind', '—')})"),
    ]
    for k, v in list(st.estimates.items()):
        rows.append((k, _num(v), "", ""))
    for r in rows:
        t.add_row(*r)
    return t


def _watchdog(s: dict) -> Text:
    if not s:
        return Text("unknown", style="yellow")
    if s.get("armed"):
        return Text(f"ARMED (trips {s.get('watchdog_trips', 0)})", style="bold green")
    return Text(f"SAFE: {s.get('trip_reason') or 'not armed'} (trips "
                f"{s.get('watchdog_trips', 0)})", style="bold red")


def _services(st: MonitorState) -> Table:
    t = Table(title="services (liveliness)", expand=True)
    for name in SERVICES:
        t.add_column(name, justify="center")
    t.add_row(*[Text("up", style="green") if n in st.alive else Text("down", style="red")
                for n in SERVICES])
    return t


def _events(st: MonitorState) -> Table:
    t = Table(title="events", expand=True, show_header=False)
    t.add_column(no_wrap=True)
    t.add_column(no_wrap=True, style="magenta")
    t.add_column()
    for e in st.events:
        t.add_row(*e)
    run = st.run
    if run:
        t.add_row("run", str(run.get("state", "—")), str(run.get("run", {}) or ""))
    return t
