"""``valvebench run``: the main job. For each controller, the daq (simulated bench), recorder,
live analysis and controller run as separate processes linked by zenoh on 127.0.0.1; the job
arms the bench, waits for the controller's profile to end, stops everything with SIGTERM,
then analyses the recorded archives and prints the comparison with the paper's figures.

Lock-step by default: the result does not depend on the machine's load, and equals
``valvebench simulate`` for the same seed. ``--mode realtime`` paces the bench by the clock.
"""

from __future__ import annotations

import argparse
import datetime
import json
import logging
import queue
import signal
import subprocess
import sys
import threading
import time
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import zenoh

from valvebench.controller.choices import DEFAULT_PROFILE, LAWS
from valvebench.controller.cli import (add_tuning_arguments, check_count, check_duration,
                                       parse_laws, tuning_from)
from valvebench.daq.bench_cli import NoReply, lost_run, query
from valvebench.daq.config import load_bench_config
from valvebench.daq.shutdown import child_env
from valvebench.daq.wire import BenchKeys
from valvebench.daq.zconf import free_loopback_port, loopback_peer

log = logging.getLogger("run")
SERVICES = ("daq", "recorder", "analysis", "controller")
STARTUP_STALL_S = 60.0  # start-up failed when no service not yet up progressed (CPU, log) so long
STARTUP_CAP_S = 900.0  # the longest any start-up may take, progress or not
QUERY_TIMEOUT_S = 30.0  # a query to a live service on a busy machine
METRICS_CAP_S = 300.0  # the longest to wait for the live analysis' run metrics after a run


class PipelineError(ChildProcessError):
    """A service of the pipeline failed; the message names it and its last log lines."""


@dataclass
class Child:
    """A ``valvebench`` subcommand running as a child process, logging to ``log_path``."""

    name: str
    proc: subprocess.Popen
    log_path: Path

    def tail(self, lines: int = 5) -> str:
        """The last ``lines`` lines of its log, joined by `` | ``."""
        try:
            text = self.log_path.read_text(errors="replace")
        except OSError:
            return "(no log)"
        return " | ".join(text.splitlines()[-lines:]) or "(empty log)"

    def progress(self) -> tuple[int, int]:
        """What grows while it works: its log's size (B) and its CPU time (clock ticks; 0
        where /proc is not available)."""
        try:
            size = self.log_path.stat().st_size
        except OSError:
            size = 0
        try:
            fields = Path(f"/proc/{self.proc.pid}/stat").read_text().rsplit(")", 1)[1].split()
            ticks = int(fields[11]) + int(fields[12])  # utime + stime
        except (OSError, IndexError, ValueError):
            ticks = 0
        return size, ticks

    def failed(self, finished_ok: bool = False) -> str | None:
        """Why it is no longer running (None while it runs, or ended with 0 when
        ``finished_ok``)."""
        code = self.proc.poll()
        if code is None or (code == 0 and finished_ok):
            return None
        return f"{self.name} exited with {code}: {self.tail()}"


@contextmanager
def service(name: str, args: list[str], logs: Path) -> Iterator[Child]:
    """A ``valvebench`` subcommand as a child process, logging to ``logs/NAME.log``; SIGTERM
    and wait on exit (SIGKILL after 10 s). It also gets SIGTERM if this process is killed
    outright (daq.shutdown.follow_parent)."""
    path = logs / f"{name}.log"
    with path.open("w") as log_file:
        proc = subprocess.Popen([sys.executable, "-m", "valvebench.daq.cli", *args],
                                stdout=log_file, stderr=subprocess.STDOUT,
                                env=child_env())
    try:
        yield Child(name, proc, path)
    finally:
        stop_process(proc)


def stop_process(proc: subprocess.Popen, timeout_s: float = 10.0) -> None:
    """SIGTERM and wait; SIGKILL if it has not ended within ``timeout_s``."""
    if proc.poll() is not None:
        return
    proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def _check_running(children: dict[str, Child], finished_ok: tuple[str, ...] = ()) -> None:
    """:class:`PipelineError` naming every child that ended (``finished_ok`` may end with 0)."""
    why = [w for c in children.values() if (w := c.failed(c.name in finished_ok))]
    if why:
        raise PipelineError("; ".join(why))


class Liveliness:
    """The services whose liveliness token is up, as seen by ``session`` (kept current by a
    liveliness subscriber with history)."""

    def __init__(self, session: zenoh.Session, keys: BenchKeys):
        self._up: set[str] = set()
        self._changed = threading.Condition()
        self._sub = session.liveliness().declare_subscriber(keys.alive_all, self._on_token,
                                                            history=True)

    def _on_token(self, sample: zenoh.Sample) -> None:
        name = str(sample.key_expr).rsplit("/", 1)[-1]
        with self._changed:
            if sample.kind == zenoh.SampleKind.PUT:
                self._up.add(name)
            else:
                self._up.discard(name)
            self._changed.notify_all()

    @property
    def up(self) -> set[str]:
        with self._changed:
            return set(self._up)

    def wait_change(self, timeout_s: float) -> None:
        """Return after a token came or went, or after ``timeout_s``."""
        with self._changed:
            self._changed.wait(timeout_s)

    def close(self) -> None:
        self._sub.undeclare()


def wait_ready(tokens: Liveliness, children: dict[str, Child], stall_s: float = STARTUP_STALL_S,
               cap_s: float = STARTUP_CAP_S, poll_s: float = 0.5) -> None:
    """Return once every child's liveliness token is up. :class:`PipelineError` naming the
    services not up, with their log tails, when one exits, when none of those not yet up has
    shown progress (CPU time, log output) for ``stall_s`` (one may wait for another, e.g. for
    the daq it connects to), or after ``cap_s`` in all."""
    started = last_progress = time.monotonic()
    seen = {n: c.progress() for n, c in children.items()}
    while missing := sorted(set(children) - tokens.up):
        _check_running(children)
        now = time.monotonic()
        for name in missing:
            if (progress := children[name].progress()) != seen[name]:
                seen[name], last_progress = progress, now
        if now - last_progress > stall_s or now - started > cap_s:
            why = (f"not up within {cap_s:.0f} s" if now - started > cap_s
                   else f"no progress for {stall_s:.0f} s")
            raise PipelineError(f"{', '.join(missing)} not up ({why}): " + "; ".join(
                f"{n}: {children[n].tail()}" for n in missing))
        tokens.wait_change(poll_s)


def run_law(law: str, args: argparse.Namespace, folder: Path,
            name: str | None = None) -> dict | None:
    """One controller's run through the whole pipeline, recorded into ``folder/NAME``
    (default: the law); returns the live run metrics."""
    check_simulated(args.bench_config)
    keys = BenchKeys(args.bench_id)
    endpoint = f"tcp/127.0.0.1:{free_loopback_port()}"
    name = name or law
    logs = folder / "logs" / name
    logs.mkdir(parents=True, exist_ok=True)
    cmds = _commands(law, args, keys, endpoint, folder / name)
    with ExitStack() as stack:
        client = stack.enter_context(zenoh.open(loopback_peer(connect=endpoint)))
        metrics: queue.Queue = queue.Queue()
        client.declare_subscriber(keys.metrics, lambda s: metrics.put(
            json.loads(s.payload.to_bytes())))
        tokens = Liveliness(client, keys)
        stack.callback(tokens.close)
        children = {n: stack.enter_context(service(n, cmds[n], logs)) for n in SERVICES}
        wait_ready(tokens, children)
        query(client, keys.arm, {"by": "valvebench run"}, timeout_s=QUERY_TIMEOUT_S)
        log.info("run started", extra={"law": law, "folder": str(folder / name)})
        controller = children["controller"].proc
        while controller.poll() is None:
            _check_running(children, finished_ok=("controller",))
            _check_armed(_status(client, keys, children["daq"]))
            tokens.wait_change(0.5)
        _check_running({"controller": children["controller"]}, finished_ok=("controller",))
        return _run_metrics(metrics, children["analysis"])


def _commands(law: str, args: argparse.Namespace, keys: BenchKeys, endpoint: str,
              out: Path) -> dict[str, list[str]]:
    """The command line of each service of one run."""
    common = ["--log-level", args.log_level, "--log-format", "json"]
    config = args.bench_config  # every service takes it
    bench = ["--bench-id", keys.bench_id, *(["--bench-config", str(config)] if config else [])]
    link = [*bench, "--connect", endpoint]
    law_args = ["--law", law, "--seed", str(args.seed), "--profile", args.profile]
    if args.duration is not None:
        law_args += ["--duration", str(args.duration)]
    for option in ("tuning", "friction"):
        if getattr(args, option, None):
            law_args += [f"--{option}", str(getattr(args, option))]
    for assignment in getattr(args, "set", ()):
        law_args += ["--set", assignment]
    return {
        "daq": [*common, "daq", *bench, "--listen", endpoint,
                "--sim-mode", args.mode, "--seed", str(args.seed)],
        "recorder": [*common, "record", *link, "--out", str(out)],
        "analysis": [*common, "live", *link],
        "controller": [*common, "controller", *link, *law_args],
    }


def _status(client: zenoh.Session, keys: BenchKeys, daq: Child) -> dict:
    """The daq's status; a query left unanswered is asked again while the daq runs."""
    while True:
        try:
            return query(client, keys.status, timeout_s=QUERY_TIMEOUT_S)
        except NoReply:
            _check_running({"daq": daq})


def _check_armed(status: dict) -> None:
    """A run whose bench was disarmed before the controller released it is lost: say why."""
    lost = lost_run(status)
    if lost is not None:
        raise PipelineError(lost)


def _run_metrics(metrics: queue.Queue, analysis: Child,
                 cap_s: float = METRICS_CAP_S) -> dict | None:
    """The live analysis' metrics of the whole run, which it publishes once no state has come
    for its idle time; None if it ends first, or after ``cap_s``."""
    end = time.monotonic() + cap_s
    while time.monotonic() < end:
        try:
            m = metrics.get(timeout=0.5)
        except queue.Empty:
            if analysis.proc.poll() is not None and metrics.empty():
                return None
            continue
        if m.get("kind") == "run":
            return m
    return None


def check_simulated(bench_config: str | None) -> None:
    """:class:`ValueError` unless ``bench_config`` (None: the embedded one) runs the simulated
    bench: the pipeline arms the bench itself, which on a real one is the operator's act."""
    bench = load_bench_config(bench_config)
    if not bench.sim.enabled or bench.replay.file:
        raise ValueError(f"--bench-config {bench_config}: the pipeline arms and drives the "
                         "simulated bench; a real bench is armed by its operator (valvebench "
                         "daq, controller and bench arm: docs/design.md section 6)")


def check_inputs(args: argparse.Namespace) -> tuple[str, ...]:
    """The laws of ``valvebench run``, after checking every input a service would refuse, so
    that a typo fails at once instead of after the services started (:class:`ValueError`)."""
    from valvebench.controller.setup import load_named_profile

    laws = parse_laws(args.laws)
    check_duration(args.duration)
    check_count(args.seed, "--seed", lo=0)
    BenchKeys(args.bench_id)
    check_simulated(args.bench_config)
    tuning_from(args)
    load_named_profile(args.profile, args.seed, args.duration)
    return laws


def add_subparser(subparsers) -> None:
    p = subparsers.add_parser("run", help="the main job: the paper's scenario for each "
                              "controller through the whole pipeline", description=__doc__)
    p.add_argument("--laws", default=",".join(LAWS), help="comma-separated laws")
    p.add_argument("--seed", type=int, default=0, help="seed of a random-phase profile")
    p.add_argument("--profile", default=DEFAULT_PROFILE,
                   help="test profile: packaged name or FILE.toml")
    p.add_argument("--duration", type=float, default=40.0, help="run length per law (s)")
    p.add_argument("--mode", choices=["lockstep", "realtime"], default="lockstep",
                   help="how the simulated bench is paced")
    p.add_argument("--bench-id", default="bench0",
                   help="bench id: keys are valvebench/<bench-id>/…")
    p.add_argument("--out", default="runs", help="parent folder of the run folder")
    p.add_argument("--bench-config", metavar="FILE.toml",
                   help="the simulated bench's configuration, for every service (default: the "
                        "embedded one; e.g. its rate_hz or command_latency_s)")
    add_tuning_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    laws = check_inputs(args)
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    folder = Path(args.out) / stamp
    folder.mkdir(parents=True, exist_ok=False)
    started = time.monotonic()
    live, failed = {}, []
    for law in laws:
        try:
            live[law] = run_law(law, args, folder)
        except PipelineError as err:  # the other controllers still run
            log.error("run failed", extra={"law": law, "error": str(err)})
            failed.append(f"{law}: {err}")
    (folder / "live_metrics.json").write_text(json.dumps(live, indent=1))
    from valvebench.analysis.pipeline_report import report

    print(report(folder, live, args))
    for line in failed:
        print(f"failed: {line}")
    print(f"\nrun folder: {folder}  ({time.monotonic() - started:.0f} s)")
    return 1 if failed else 0
