"""The acquisition service: CAN bus ⇄ zenoh, with command validation and the watchdog.

Threads: the acquisition thread (bus → samples → zenoh, and the sample-count watchdog), the
command thread (commands of other sessions → gate → bus; a session-local command runs in a
zenoh callback), and the watchdog timer thread, woken at the gate's clock deadline and at least
once a period (the clock watchdog, which holds when samples are delayed, and the safe command
while disarmed). The timer thread asks for ``SCHED_FIFO`` where the OS permits it
(:func:`raise_thread_priority`). One lock guards the gate and the bus sends.

The controller's liveliness token is watched: its withdrawal while armed is a trip (a dead
controller, in lock-step the only prompt sign of one, see :mod:`valvebench.daq.actuation`). The daq's own
token is declared last, once the bus is open, every subscription declared and the bench started:
a service that sees it may arm.

A command flood costs almost nothing (:mod:`valvebench.daq.command_budget`): at most
``command.per_sample`` commands since the latest sample are read, so a flood takes the GIL
about ``per_sample`` times a period, not once per command as a callback did (50,000 times a
second, each in competition with the bench and acquisition threads; the sample rate fell to
15–95 % of nominal then, issue 19). Commands left waiting are read on the next sample's budget
and judged by the gate as any late command. ``commands_dropped`` counts session-local commands
dropped before decode, ``command_budget_used_up`` the samples whose budget ran out (a flood, or
a controller sending too many).

``inline`` (the co-located controller, on this service's session): commands are handled in the
thread that publishes them. zenoh delivers a put to a subscriber of the same session inside
``put()`` when the subscriber's callback is not ``indirect``; zenoh-python's default callbacks
are, and hop to a thread of their own: one more thread to wake and GIL hand-over per period,
which took milliseconds now and then on a loaded machine (late commands, watchdog trips).
Commands from other sessions go through the command thread either way. The acquisition thread
stays apart from the controller's, so that a late command is still seen after the next sample.
"""

from __future__ import annotations

import json
import logging
import os
import threading
import time
from collections import deque
from dataclasses import asdict
from typing import TYPE_CHECKING

import can
import zenoh

from . import frames
from .acquisition import Acquisition
from .actuation import CommandGate, Output
from .buses import open_input_bus, open_sim_bus
from .can_log import CanLog
from .command_budget import CommandBudget
from .config import BenchConfig
from .errors import FrameError
from .events import EventSink
from .origin import BenchOrigin
from .realtime import fifo_priority
from .wire import COMMAND, EVENT, SAMPLE, TRUTH, BenchKeys, CodecError
from .wire.messages import BenchSample, EventKind, RejectReason
from .zconf import encoding

if TYPE_CHECKING:
    from .sim.node import SimBenchNode

log = logging.getLogger(__name__)


class DaqService:
    """One bench's acquisition service on an open zenoh ``session`` (context manager);
    ``inline``: handle commands in the publisher's thread (see the module docstring)."""

    def __init__(self, cfg: BenchConfig, session: zenoh.Session, inline: bool = False):
        self.cfg, self.session, self.inline = cfg, session, inline
        self.keys = BenchKeys(cfg.bench_id)
        self.gate = CommandGate(cfg.command, cfg.watchdog, cfg.period_s, lockstep=cfg.lockstep)
        self._lock = threading.Lock()  # the gate and bus sends
        self._stop = threading.Event()
        self._counter = 0  # AmplifierCommand.CommandCounter
        self._last_safe_sample = -1
        self.budget = CommandBudget(cfg.command.per_sample)  # the flood budget
        self._remote_commands: zenoh.Subscriber | None = None  # the ring the command thread reads
        self._reader = threading.Thread(target=self._read_commands, name="daq-commands",
                                        daemon=True)
        self._sample_host_ns: deque[tuple[int, int]] = deque(maxlen=64)  # (seq, host_ns)
        #: sample → accepted command latency at the daq (ns), the most recent ones
        self.latencies_ns: deque[int] = deque(maxlen=200_000)
        self._declared: list = []
        self._event_pub: zenoh.Publisher | None = None
        # events come from any thread (zenoh callbacks, the timer): a put must not overlap the
        # publisher's undeclare ("RuntimeError: Already borrowed" from zenoh, seen under load)
        self._event_lock = threading.Lock()
        self.events = EventSink(self._publish_event)
        self.sim: SimBenchNode | None = None
        self.can_log: CanLog | None = None
        self._timer = threading.Thread(target=self._watch, name="daq-watchdog", daemon=True)
        self.bus = open_input_bus(cfg)
        #: the bench clock's wall-clock origin: stamps the samples and the simulated truth
        self.origin = BenchOrigin()
        self.acquisition = Acquisition(self.bus, self._on_sample, self._on_bad_frame,
                                       self._log_frame if cfg.can_log else None, self.origin)

    # -- lifecycle ----------------------------------------------------------------------------
    def start(self) -> "DaqService":
        """Declare on zenoh, start the bench (if simulated) and the threads, then the token."""
        try:
            self._start()
        except BaseException:
            self.close()
            raise
        return self

    def _start(self) -> None:
        if self.cfg.can_log:
            self.can_log = CanLog(self.cfg.can_log)
        s, k = self.session, self.keys
        # BLOCK, not DROP: the real-time queue holds one express batch, and DROP loses samples
        # whenever a subscriber's thread waits for the GIL for a millisecond (measured).
        self._samples = s.declare_publisher(k.sample, express=True, encoding=encoding(SAMPLE),
                                            priority=zenoh.Priority.REAL_TIME,
                                            congestion_control=zenoh.CongestionControl.BLOCK)
        self._event_pub = s.declare_publisher(k.event, encoding=encoding(EVENT))
        self._remote_commands = s.declare_subscriber(
            k.command, zenoh.handlers.RingChannel(self.cfg.command.per_sample),
            allowed_origin=zenoh.Locality.REMOTE)
        self._declared += [self._samples, self._event_pub, self._remote_commands,
                           s.declare_subscriber(k.command, zenoh.handlers.Callback(
                               self._on_command_sample, indirect=not self.inline),
                                                allowed_origin=zenoh.Locality.SESSION_LOCAL),
                           s.declare_queryable(k.status, self._on_status),
                           s.declare_queryable(k.arm, self._on_arm),
                           s.liveliness().declare_subscriber(k.alive("controller"),
                                                             self._on_controller_alive,
                                                             history=True)]
        if self.cfg.sim.enabled and not self.cfg.replay.file:
            sim = self._create_sim()
            if not self._lockstep:
                sim.start()
        self.acquisition.start()
        self._reader.start()
        self._timer.start()
        self.events.emit(EventKind.SERVICE_START, detail=f"daq on {self.bus.channel_info}")
        if self.cfg.watchdog.arm_on_start:
            self.arm("arm_on_start")
        self._declared.append(s.liveliness().declare_token(k.alive("daq")))  # ready

    def _publish_event(self, event) -> None:
        with self._event_lock:
            if self._event_pub is not None:
                self._event_pub.put(EVENT.encode(event))

    @property
    def _lockstep(self) -> bool:
        return self.sim is not None and self.cfg.lockstep

    def _create_sim(self) -> SimBenchNode:
        from .sim.params import load_params
        from .sim.plant import make_plant
        from .sim.node import SimBenchNode

        params = load_params(self.cfg.sim.params or None)
        make_plant(params).step(0.0, False, self.cfg.period_s)  # load the JIT code first
        plant = make_plant(params, seed=self.cfg.sim.seed)
        truth = self.session.declare_publisher(self.keys.truth, encoding=encoding(TRUTH))
        self._declared.append(truth)
        self.sim = SimBenchNode(open_sim_bus(self.cfg), plant, self.cfg.period_s,
                                lockstep=self.cfg.sim.mode == "lockstep",
                                on_truth=lambda t: truth.put(TRUTH.encode(t)),
                                origin=self.origin, delay_s=self.cfg.command_delay_s)
        return self.sim

    def close(self) -> None:
        """Stop threads, send the safe command, close buses and log; idempotent."""
        if self._stop.is_set():
            return
        self._stop.set()
        self.budget.release()  # the command thread, if it waits for a sample
        self.acquisition.stop()
        if self._timer.is_alive():
            self._timer.join(2.0)
        with self._lock:
            self._send(self.gate.disarm("service stopped"))
        if self.sim is not None:
            self.sim.stop()
            self.sim.bus.shutdown()
        self.events.emit(EventKind.SERVICE_STOP, sample_seq=self.gate.latest_sample)
        with self._event_lock:  # later events (a callback still running) are logged only
            self._event_pub = None
        for entity in reversed(self._declared):
            entity.undeclare()  # the command ring's closes it: its thread returns
        if self._reader.is_alive():
            self._reader.join(2.0)
        self.bus.shutdown()
        if self.can_log is not None:
            self.can_log.stop()

    def __enter__(self) -> "DaqService":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the input ends (replay finished, bus failed) or ``timeout``; True if ended."""
        end = None if timeout is None else time.monotonic() + timeout
        while self.acquisition.running and not self._stop.is_set():
            if end is not None and time.monotonic() >= end:
                return False
            time.sleep(0.05)
        return True

    # -- the bench side -----------------------------------------------------------------------
    def _on_sample(self, sample: BenchSample) -> None:
        with self._lock:  # the gate learns of the sample before anyone can answer it
            out = self.gate.on_sample(sample.seq, time.monotonic())
            self.budget.on_sample()
            self._sample_host_ns.append((sample.seq, sample.host_ns))
            if out is not None:
                self._send(out)
        self._samples.put(SAMPLE.encode(sample))
        if out is not None:
            self._tripped(sample.seq)

    def _on_bad_frame(self, err: FrameError) -> None:
        self.events.emit(EventKind.BAD_FRAME, int(err.code), str(err),
                         sample_seq=self.gate.latest_sample)

    def _log_frame(self, msg: can.Message) -> None:
        if self.can_log is not None:
            self.can_log.write(msg)

    def _send(self, out: Output) -> None:
        """Encode and send one command frame; caller holds the lock."""
        frame = frames.command_frame(out.current_a, out.enable, self._counter, out.sample_seq)
        self._counter = (self._counter + 1) & 0xFF
        if not out.enable:
            self._last_safe_sample = out.sample_seq
        try:
            self.bus.send(frame)
        except can.CanError as err:
            log.error("command frame not sent", extra={"error": str(err)})
            return
        if self.can_log is not None:
            self._log_frame(frame)

    def _watch(self) -> None:
        """The clock watchdog, woken at the gate's deadline (and at least once a period); while
        disarmed, the safe command at most once per sample (a real amplifier wants a steady
        command stream; a lock-step bench just waits instead)."""
        raise_thread_priority()
        while not self._stop.wait(self._until_deadline_s()):
            with self._lock:
                tripped = self.gate.check_clock(time.monotonic())
                latest = self.gate.latest_sample
                keepalive = not self._lockstep and not self.gate.armed
                if tripped is not None or (keepalive and latest > self._last_safe_sample):
                    self._send(self.gate.safe_output())
            if tripped is not None:
                self._tripped(latest)

    def _until_deadline_s(self) -> float:
        """How long the timer may sleep (s): until the gate's clock deadline, at most a period in
        real time (the keep-alive), at most LOCKSTEP_POLL_S in lock-step (no keep-alive there;
        waking every period took the lock 1000 times a second for nothing)."""
        cap = LOCKSTEP_POLL_S if self._lockstep else self.cfg.period_s
        with self._lock:
            deadline = self.gate.clock_deadline_s()
        if deadline is None:
            return cap
        return min(cap, max(deadline - time.monotonic(), 0.0))

    def _on_controller_alive(self, sample: zenoh.Sample) -> None:
        """The controller's token withdrawn while armed: a dead controller, a trip."""
        if sample.kind != zenoh.SampleKind.DELETE:
            return
        with self._lock:
            out = self.gate.trip(f"the controller's liveliness token {sample.key_expr} is gone")
            if out is not None:
                self._send(out)
        if out is not None:
            self._tripped(out.sample_seq)

    def _tripped(self, seq: int) -> None:
        self.events.emit(EventKind.WATCHDOG_TRIP, detail=self.gate.trip_reason, sample_seq=seq)

    # -- the controller side ------------------------------------------------------------------
    def _read_commands(self) -> None:
        """The command thread: commands of other sessions off zenoh's ring, within the budget."""
        assert self._remote_commands is not None  # the ring's handler: close() undeclares it
        self.budget.drain(self._remote_commands.handler, self._on_command_sample, self._stop)

    def _on_command_sample(self, sample: zenoh.Sample) -> None:
        if not self.budget.take():  # a flood: no decode, no lock
            return
        try:
            cmd = COMMAND.decode(sample.payload.to_bytes())
        except CodecError as err:
            with self._lock:
                self.gate.rejected[RejectReason.MALFORMED] += 1
            self._rejected(RejectReason.MALFORMED, str(err))
            return
        with self._lock:
            misses = self.gate.deadline_misses
            result = self.gate.on_command(cmd, time.monotonic())
            if isinstance(result, Output):
                self._send(result)
                self._note_latency(cmd.sample_seq)
            late = self.gate.deadline_misses > misses
        if late:
            self.events.emit(EventKind.DEADLINE_MISS, detail=f"command for sample "
                             f"{cmd.sample_seq} after sample {self.gate.latest_sample}",
                             sample_seq=cmd.sample_seq)
        if not isinstance(result, Output):
            self._rejected(result, f"command seq {cmd.seq} for sample {cmd.sample_seq}",
                           cmd.current_a)

    def _latency_summary(self) -> dict[str, float]:
        """p50/p99/max of the sample → accepted command latency at the daq (µs)."""
        values = sorted(self.latencies_ns)
        if not values:
            return {}
        pick = lambda q: values[min(int(q * len(values)), len(values) - 1)] / 1e3  # noqa
        return {"p50": pick(0.5), "p99": pick(0.99), "max": values[-1] / 1e3,
                "n": len(values)}

    def _note_latency(self, sample_seq: int) -> None:
        for seq, host_ns in reversed(self._sample_host_ns):
            if seq == sample_seq:
                self.latencies_ns.append(time.time_ns() - host_ns)
                return

    def _rejected(self, reason: RejectReason, detail: str, value: float = 0.0) -> None:
        self.events.emit(EventKind.COMMAND_REJECTED, int(reason), f"{reason.name}: {detail}",
                         sample_seq=self.gate.latest_sample, value=value)

    # -- run control --------------------------------------------------------------------------
    def arm(self, by: str) -> None:
        """(Re-)arm the watchdog. A lock-step bench starts on its first arm (so that the
        controller sees sample 0) and is moved on by one safe command on a re-arm (so that the
        controller gets a fresh sample to answer)."""
        with self._lock:
            self.gate.arm(time.monotonic())
            if self._lockstep and self.gate.latest_sample >= 0:
                self._send(self.gate.safe_output())
            if self.sim is not None and self.cfg.lockstep and not self.sim.started:
                self.sim.start()
        self.events.emit(EventKind.ARMED, detail=f"armed by {by}", sample_seq=self.gate.latest_sample)

    def disarm(self, by: str) -> None:
        with self._lock:
            self._send(self.gate.disarm(f"disarmed by {by}"))

    def _on_arm(self, query: zenoh.Query) -> None:
        """``{"action": "arm"|"disarm", "by": NAME}`` (empty payload = arm)."""
        try:
            request = _query_json(query)
            action = request.get("action", "arm")
            if action not in ("arm", "disarm"):
                raise ValueError(f"unknown action {action!r}")
        except ValueError as err:
            query.reply_err(json.dumps({"error": f"arm request: {err}"}))
            return
        by = str(request.get("by", "remote operator"))
        self.disarm(by) if action == "disarm" else self.arm(by)
        query.reply(query.key_expr, json.dumps(self.status()), encoding=encoding())

    def _on_status(self, query: zenoh.Query) -> None:
        query.reply(query.key_expr, json.dumps(self.status()), encoding=encoding())

    def status(self) -> dict:
        """Counters and state, JSON-friendly (the ``daq/status`` queryable's answer)."""
        g, a = self.gate, self.acquisition
        return {
            "bench_id": self.cfg.bench_id, "bus": str(self.bus.channel_info),
            "armed": g.armed, "trip_reason": g.trip_reason, "watchdog_trips": g.trips,
            "deadline_misses": g.deadline_misses, "latency_us": self._latency_summary(),
            "latest_sample": g.latest_sample, "last_answered_sample": g.last_answered,
            "frames_received": a.frames_received,
            "samples": a.samples,
            "bad_frames": {code.name: n for code, n in a.bad_frames.items()},
            "rejected_commands": {r.name: n for r, n in g.rejected.items()},
            "commands_dropped": self.budget.dropped,
            "command_budget_used_up": self.budget.used_up,
            "sim": None if self.sim is None else {"mode": self.cfg.sim.mode,
                                                  "overruns": self.sim.overruns},
            "config": {"source": self.cfg.source, "command": asdict(self.cfg.command),
                       "watchdog": asdict(self.cfg.watchdog), "rate_hz": self.cfg.rate_hz},
        }


#: lock-step: the longest the timer sleeps (s) before it looks at the gate's deadline again (the
#: stall limit is at least 1 s, so this adds at most a tenth of it)
LOCKSTEP_POLL_S = 0.1
#: SCHED_FIFO priority of the watchdog timer thread: above every normal thread, below the
#: kernel's own real-time threads (50)
WATCHDOG_PRIORITY = 10
_priority_refused = threading.Event()  # logged once per process


def raise_thread_priority(priority: int = WATCHDOG_PRIORITY) -> bool:
    """Run the calling thread under ``SCHED_FIFO`` where permitted (Linux: pid 0 is the calling
    thread), one above the process's own ``[realtime]`` priority if that is higher; without the
    privilege keep the normal policy and log that once. True if raised."""
    priority = max(priority, fifo_priority() + 1)
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        return True
    except (AttributeError, OSError) as err:  # no such call on this OS, or no privilege
        if not _priority_refused.is_set():
            _priority_refused.set()
            log.info("watchdog timer at normal priority (SCHED_FIFO not permitted)",
                     extra={"error": str(err)})
        return False


def _query_json(query: zenoh.Query) -> dict:
    """The query's JSON object payload ({} when empty); ValueError when it is not one."""
    raw = query.payload.to_bytes() if query.payload is not None else b""
    value = json.loads(raw) if raw.strip() else {}
    if not isinstance(value, dict):
        raise ValueError("payload must be a JSON object")
    return value
