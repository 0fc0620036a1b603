"""Reversal dwell: how long the spool stays stuck after the reference reverses (s)."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pandas as pd

from ._signals import FiniteTally, crossing_time, require_finite, unpack
from .errors import MetricsError, MisalignedInputError
from .velocity import DEFAULT_SMOOTHING_S, SignChanges, SignCluster, smoothed_slope

DEFAULT_MIN_SPACING_S = 0.05


@dataclass(frozen=True, slots=True)
class Reversal:
    """One reversal of the reference velocity, ``direction`` the new sign (±1).

    The spool is stuck from ``t_stop_s`` (|v̂| fell below the threshold) to ``t_move_s`` (v̂
    reached the threshold in the new direction). The reference itself needs until
    ``t_ref_move_s`` to reach the threshold speed again, so only the time beyond it counts:
    ``dwell_s = t_move_s − max(t_stop_s, t_ref_move_s)``, ≥ 0 (a spool that follows the
    reference exactly has no dwell, whatever the threshold). NaN (``completed`` False) if the
    spool did not move in the new direction before the next reversal or the end of the data.
    """

    t_reversal_s: float
    direction: int
    t_ref_move_s: float
    t_stop_s: float
    t_move_s: float
    dwell_s: float
    completed: bool


@dataclass(frozen=True, slots=True)
class ReversalDwell:
    """All reversals in time order, and the largest completed dwell (s, NaN if none)."""

    reversals: tuple[Reversal, ...]
    max_dwell_s: float

    @property
    def n_incomplete(self) -> int:
        """Reversals after which the spool never moved in the new direction."""
        return sum(not r.completed for r in self.reversals)


def reversal_dwell(x_ref: pd.Series, *, threshold_m_s: float, v_hat: pd.Series | None = None,
                   x_m: pd.Series | None = None, v_ref: pd.Series | None = None,
                   min_spacing_s: float = DEFAULT_MIN_SPACING_S,
                   smoothing_s: float = DEFAULT_SMOOTHING_S) -> ReversalDwell:
    """Dwell (s) of the spool at each reversal of the reference ``x_ref`` (m).

    Reversals are sign changes of ``v_ref`` (m/s) if given, else of ``np.gradient(x_ref, t)``,
    merged within ``min_spacing_s`` (s). The spool velocity is ``v_hat`` (m/s) if given, else
    :func:`estimate_velocity` of ``x_m`` (m) with ``smoothing_s``. Stuck means
    |v̂| < ``threshold_m_s``. All series share one time index (s) and must be finite.
    The run is one window of :class:`ReversalDwellStream`.
    """
    stream = ReversalDwellStream(threshold_m_s=threshold_m_s, min_spacing_s=min_spacing_s)
    if v_hat is None and x_m is None:
        raise MetricsError("reversal_dwell needs v_hat or x_m")
    t, s = unpack(x_ref=x_ref, v_ref=v_ref, v_hat=v_hat, x_m=None if v_hat is not None else x_m)
    for name, x in s.items():
        require_finite(name, t, x)
    if t.size > 1:  # (np.gradient needs two samples; fewer hold no reversal)
        vr = s["v_ref"] if v_ref is not None else np.gradient(s["x_ref"], t)
        vh = s["v_hat"] if v_hat is not None else smoothed_slope(t, s["x_m"], smoothing_s)
        stream.add(t, vr, vh)
    return stream.result()


class ReversalDwellStream:
    """:func:`reversal_dwell` of a run given a window at a time (v_ref and v̂ in m/s).

    Each sign-change cluster of ``v_ref`` (:class:`SignChanges`) is a candidate reversal from
    its first change on; for it, v̂ and v_ref are searched for the first sample at or after
    the reversal that reaches the threshold in the new direction. Each signal is reduced to
    its threshold state (−1, 0, +1: v ≤ −thr, |v| < thr, v ≥ thr) and only its changes
    ("events", :class:`_ThresholdEvents`) matter: the move is the first event into the new
    direction, and v̂'s stop before it is the event that left the previous moving state (the
    move itself, or the event just before it). State carried between windows:

    - per signal, the last sample and the last two events, with their crossing times: never
      more, however often a chattering v̂ crosses ±thr (a move found is resolved at once, a
      search not yet successful needs no event it has passed; the event before the last is
      for a reversal that falls on the previous window's last sample);
    - the sign-change detector's last samples and open cluster (:class:`SignChanges`);
    - the candidates not yet final: a reversal is final when the next reversal is known
      (its dwell counts only moves before it) and both moves were found or the data passed
      the next reversal (then a later move is too late: NaN). That is the open cluster and
      the one or two reversals before it;
    - the finished :class:`Reversal` list (it is the result) and the non-finite tallies.
    """

    def __init__(self, *, threshold_m_s: float, min_spacing_s: float = DEFAULT_MIN_SPACING_S):
        if not threshold_m_s > 0:
            raise MetricsError(f"threshold_m_s must be > 0 m/s, got {threshold_m_s!r}")
        self._signs = SignChanges(min_spacing_s)
        self._spool = _ThresholdEvents(threshold_m_s)
        self._ref = _ThresholdEvents(threshold_m_s)
        self._finite = {name: FiniteTally(name) for name in ("v_ref", "v_hat")}
        self._open: deque[_Candidate] = deque()
        self._done: list[Reversal] = []
        self._n = 0  # samples so far
        self._t_last = -np.inf  # time (s) of the last sample

    def add(self, t: np.ndarray, v_ref: np.ndarray, v_hat: np.ndarray) -> None:
        """One window: times ``t`` (s, float64, strictly increasing, continuing the previous
        window's), reference velocity ``v_ref`` (m/s) and spool velocity ``v_hat`` (m/s),
        same length. An empty window is ignored."""
        t, vr, vh = (np.asarray(a, dtype=np.float64) for a in (t, v_ref, v_hat))
        self._check_window(t, vr, vh)
        if t.size == 0:
            return
        for name, x in (("v_ref", vr), ("v_hat", vh)):
            self._finite[name].add(t, x, self._n)
        if not any(tally.count for tally in self._finite.values()):  # else result() raises
            self._open.extend(_Candidate(c) for c in self._signs.add(t, vr))
            self._locate(t)
            self._search(self._spool, t, vh, spool=True)
            self._search(self._ref, t, vr, spool=False)
        self._n += t.size
        self._t_last = float(t[-1])
        self._retire()

    def result(self) -> ReversalDwell:
        """The reversals of every window so far (:class:`NonFiniteInputError` if a sample
        was NaN/Inf), as if the data ended here."""
        for tally in self._finite.values():
            tally.check()
        rest = [c for c in self._open if c.cluster.is_reversal]  # the open cluster ends here
        t_next = [c.cluster.t_s for c in rest[1:]] + [np.inf]
        out = self._done + [_finish(c, tn) for c, tn in zip(rest, t_next)]
        done = np.array([r.dwell_s for r in out if r.completed])
        return ReversalDwell(tuple(out), float(done.max()) if done.size else float("nan"))

    def _check_window(self, t: np.ndarray, vr: np.ndarray, vh: np.ndarray) -> None:
        if t.ndim != 1 or vr.shape != t.shape or vh.shape != t.shape:
            raise MisalignedInputError(f"window: t, v_ref and v_hat must be 1-D of one length, "
                                       f"got shapes {t.shape}, {vr.shape}, {vh.shape}")
        if t.size and not (t[0] > self._t_last and np.all(np.diff(t) > 0)):
            raise MisalignedInputError("window: times must be strictly increasing and after "
                                       f"the previous window's last (t={self._t_last!r} s)")

    def _locate(self, t: np.ndarray) -> None:
        """Sample index of each new candidate's reversal: the first at or after it."""
        for c in self._open:
            if c.i_rev is None:
                if c.cluster.t_s <= self._t_last:  # a new one at the previous window's end
                    c.i_rev = self._n - 1
                elif (j := int(np.searchsorted(t, c.cluster.t_s, side="left"))) < t.size:
                    c.i_rev = self._n + j

    def _search(self, events: _ThresholdEvents, t: np.ndarray, v: np.ndarray,
                spool: bool) -> None:
        """Feed ``events`` this window and note the moves it finds for the candidates."""
        todo = [c for c in self._open
                if c.i_rev is not None and (c.spool if spool else c.ref) is None]
        start = np.array([c.i_rev for c in todo], dtype=np.int64)
        direction = np.array([c.cluster.direction for c in todo], dtype=np.int64)
        found, t_move, t_stop = events.add(t, v, start, direction)
        for c, f, m, s in zip(todo, found, t_move, t_stop):
            if f and spool:
                c.spool = (m, s)
            elif f:
                c.ref = m

    def _retire(self) -> None:
        """Move the candidates that are final to the result; drop the rejected clusters."""
        self._open = deque(c for c in self._open if c.cluster.is_reversal or not c.cluster.closed)
        while len(self._open) > 1 and self._open[1].cluster.closed:
            c, t_next = self._open[0], self._open[1].cluster.t_s
            passed = c.i_rev is not None and self._t_last >= t_next  # searched that far
            if not ((c.spool is not None or passed) and (c.ref is not None or passed)):
                break
            self._done.append(_finish(self._open.popleft(), t_next))

    def _held(self) -> tuple[int, int]:
        """(events kept by the two signals, candidates not final): the state besides the
        result, bounded."""
        return self._spool.kept.i.size + self._ref.kept.i.size, len(self._open)


@dataclass(slots=True)
class _Candidate:
    """A sign-change cluster of v_ref and what was found after it so far."""

    cluster: SignCluster
    i_rev: int | None = None  # first sample at/after the reversal time, once seen
    spool: tuple[np.float64, np.float64] | None = None  # v̂: (t_move, t_stop) in s, once found
    ref: np.float64 | None = None  # time (s) v_ref reached the threshold, once found


def _finish(c: _Candidate, t_next: float) -> Reversal:
    """The reversal ``c``, the next one at ``t_next`` (s): moves from then on are too late."""
    nan = np.float64(np.nan)
    t_move = c.spool[0] if c.spool is not None and c.spool[0] < t_next else nan
    t_stop = c.spool[1] if np.isfinite(t_move) and c.spool is not None else nan
    t_ref = c.ref if c.ref is not None and c.ref < t_next else nan
    t_ref_move = np.fmax(t_ref, c.cluster.t_s)
    dwell = np.maximum(t_move - np.maximum(t_stop, t_ref_move), 0.0)
    return Reversal(c.cluster.t_s, c.cluster.direction, float(t_ref_move), float(t_stop),
                    float(t_move), float(dwell), bool(np.isfinite(dwell)))


class _Events(NamedTuple):
    """Threshold-state changes of a signal: at sample ``i`` the state went from ``q0`` to
    ``q1``; ``c0`` and ``c1`` (s) are the crossings of ``q0``·thr and ``q1``·thr between
    samples i − 1 and i (meaningless for a state 0)."""

    i: np.ndarray
    q0: np.ndarray
    q1: np.ndarray
    c0: np.ndarray
    c1: np.ndarray

    def join(self, later: _Events) -> _Events:
        return _Events(*(np.concatenate(ab) for ab in zip(self, later)))

    def tail(self, n: int) -> _Events:
        return _Events(*(a[-n:] for a in self))


_NO_EVENTS = _Events(np.empty(0, np.int64), np.empty(0, np.int8), np.empty(0, np.int8),
                     np.empty(0), np.empty(0))


class _ThresholdEvents:
    """The threshold state of one signal fed a window at a time, and the first move of each
    query: the first sample at/after a start sample whose state is the query's direction d.
    Keeps the last sample, the first sample's time and the last two events (``kept``): a
    move at the window's first sample (te[0], the previous window's last) needs the event
    before it."""

    def __init__(self, thr: float):
        self.thr = thr
        self.kept = _NO_EVENTS
        self._n = 0  # samples so far
        self._t0 = np.nan  # time (s) of sample 0
        self._last: tuple[float, float] | None = None  # last sample (t s, v m/s)

    def add(self, t: np.ndarray, v: np.ndarray, start: np.ndarray,
            d: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One window of times ``t`` (s) and values ``v`` (m/s, non-empty); for each query
        (``start`` sample, direction ``d``): (found, move time, time the state before the move
        was left (the move time if it was d already), s). A start before the previous sample
        searches from there on (the earlier samples were searched already)."""
        base = max(self._n - 1, 0)  # sample index of te[0]
        te, ve = (t, v) if self._last is None else (np.concatenate(([self._last[0]], t)),
                                                    np.concatenate(([self._last[1]], v)))
        self._t0 = t[0] if self._n == 0 else self._t0
        q = (ve >= self.thr).astype(np.int8) - (ve <= -self.thr).astype(np.int8)
        j = np.flatnonzero(q[1:] != q[:-1]) + 1  # te indices of this window's events
        ev = self.kept.join(_Events(j + base, q[j - 1], q[j],
                                    crossing_time(te, ve, j, q[j - 1] * self.thr),
                                    crossing_time(te, ve, j, q[j] * self.thr)))
        out = self._moves(ev, te, q, np.maximum(start, base) - base, base, d)
        self.kept, self._last = ev.tail(2), (float(t[-1]), float(v[-1]))
        self._n += t.size
        return out

    def _moves(self, ev: _Events, te: np.ndarray, q: np.ndarray, k: np.ndarray, base: int,
               d: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`add`'s answers for the queries starting at ``te[k]``."""
        if k.size == 0:
            return np.zeros(0, bool), np.empty(0), np.empty(0)
        at = np.searchsorted(ev.i, k + base, side="left")  # first event at/after the start
        event_at = np.append(ev.i, -1)[at] == k + base
        already = (q[k] == d) & ~event_at
        r = np.full(k.size, -1)
        for s in (1, -1):
            into = np.flatnonzero(ev.q1 == s)
            sel = d == s
            r[sel] = np.append(into, -1)[np.searchsorted(into, at[sel], side="left")]
        found = already | (r >= 0)
        if ev.i.size == 0:
            return found, te[k], te[k]
        r = np.maximum(r, 0)  # (the answers where r < 0 and not already are not used)
        before = np.where(r >= 1, ev.c0[r - 1], self._t0)  # the event before the move left …
        t_stop = np.where(ev.q0[r] != 0, ev.c0[r], before)  # … unless the move came from −d
        return found, np.where(already, te[k], ev.c1[r]), np.where(already, te[k], t_stop)
