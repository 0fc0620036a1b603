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
import socket
import subprocess
import sys
import time
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import Iterator

import zenoh

from controller.cli import add_tuning_arguments
from daq.bench_cli import query
from daq.wire import BenchKeys

log = logging.getLogger("run")
SERVICES = ("daq", "recorder", "analysis", "controller")


class PipelineError(RuntimeError):
    """A service of the pipeline failed; the message names it and its last log lines."""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _client(endpoint: str) -> zenoh.Config:
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("listen/endpoints", '["tcp/127.0.0.1:0"]')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    return conf


@contextmanager
def service(name: str, args: list[str], logs: Path) -> Iterator[subprocess.Popen]:
    """A ``valvebench`` subcommand as a child process, logging to ``logs/NAME.log``; SIGTERM
    and wait on exit (SIGKILL after 10 s)."""
    log_file = (logs / f"{name}.log").open("w")
    proc = subprocess.Popen([sys.executable, "-m", "daq.cli", *args], stdout=log_file,
                            stderr=subprocess.STDOUT)
    try:
        yield proc
    finally:
        stop_process(proc)
        log_file.close()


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


def _check_alive(procs: dict[str, subprocess.Popen], logs: Path) -> None:
    for name, proc in procs.items():
        if proc.poll() not in (None, 0) or (proc.poll() == 0 and name != "controller"):
            tail = (logs / f"{name}.log").read_text().splitlines()[-5:]
            raise PipelineError(f"{name} exited with {proc.returncode}: " + " | ".join(tail))


def run_law(law: str, args: argparse.Namespace, folder: Path,
            name: str | None = None) -> dict | None:
    """One controller's run through the whole pipeline, recorded into ``folder/NAME``
    (default: the law); returns the live run metrics."""
    keys = BenchKeys(args.bench_id)
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    name = name or law
    logs = folder / "logs" / name
    logs.mkdir(parents=True, exist_ok=True)
    common = ["--log-level", args.log_level, "--log-format", "json"]
    link = ["--bench-id", keys.bench_id, "--connect", endpoint]
    law_args = ["--law", law, "--seed", str(args.seed), "--profile", args.profile]
    if args.duration:
        law_args += ["--duration", str(args.duration)]
    for option in ("tuning", "friction"):
        if getattr(args, option, None):
            law_args += [f"--{option}", str(getattr(args, option))]
    for assignment in getattr(args, "set", ()):
        law_args += ["--set", assignment]
    cmds = {
        "daq": [*common, "daq", "--bench-id", keys.bench_id, "--listen", endpoint,
                "--sim-mode", args.mode, "--seed", str(args.seed)],
        "recorder": [*common, "record", *link, "--out", str(folder / name)],
        "analysis": [*common, "analysis", *link],
        "controller": [*common, "controller", *link, *law_args],
    }
    with ExitStack() as stack, zenoh.open(_client(endpoint)) as client:
        metrics: queue.Queue = queue.Queue()
        client.declare_subscriber(keys.metrics, lambda s: metrics.put(
            json.loads(s.payload.to_bytes())))
        procs = {n: stack.enter_context(service(n, cmds[n], logs)) for n in SERVICES}
        _wait_alive(client, keys, procs, logs)
        query(client, keys.arm, {"by": "valvebench run"})
        log.info("run started", extra={"law": law, "folder": str(folder / name)})
        while procs["controller"].poll() is None:
            _check_alive(procs, logs)
            _check_armed(query(client, keys.status), law)
            time.sleep(0.5)
        if procs["controller"].returncode != 0:
            _check_alive({"controller": procs["controller"]}, logs)
        return _run_metrics(metrics, timeout_s=10.0)


def _check_armed(status: dict, law: str) -> None:
    """A run whose bench was disarmed before the controller released it is lost: say why."""
    if not status["armed"] and status["trip_reason"] != "released by the controller":
        raise PipelineError(f"{law}: the daq disarmed during the run ({status['trip_reason']});"
                            " the run is incomplete")


def _wait_alive(client: zenoh.Session, keys: BenchKeys, procs, logs: Path,
                timeout_s: float = 60.0) -> None:
    end = time.monotonic() + timeout_s
    wanted = {keys.alive(n) for n in SERVICES}
    while time.monotonic() < end:
        _check_alive(procs, logs)
        if wanted <= {str(r.ok.key_expr) for r in client.liveliness().get(keys.alive_all)
                      if r.ok is not None}:
            return
        time.sleep(0.2)
    raise PipelineError(f"services not up within {timeout_s:.0f} s: see {logs}")


def _run_metrics(metrics: queue.Queue, timeout_s: float) -> dict | None:
    end = time.monotonic() + timeout_s
    while (left := end - time.monotonic()) > 0:
        try:
            m = metrics.get(timeout=left)
        except queue.Empty:
            break
        if m.get("kind") == "run":
            return m
    return None


def add_subparser(subparsers) -> None:
    p = subparsers.add_parser("run", help="the main job: the paper's scenario for each "
                              "controller through the whole pipeline", description=__doc__)
    p.add_argument("--laws", default="pid,feedforward,adaptive")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--profile", default="paper_sine_random_phase")
    p.add_argument("--duration", type=float, default=40.0, help="run length per law (s)")
    p.add_argument("--mode", choices=["lockstep", "realtime"], default="lockstep")
    p.add_argument("--bench-id", default="bench0")
    p.add_argument("--out", default="runs", help="parent folder of the run folder")
    add_tuning_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    folder = Path(args.out) / stamp
    folder.mkdir(parents=True, exist_ok=False)
    started = time.monotonic()
    live, failed = {}, []
    for law in [x.strip() for x in args.laws.split(",") if x.strip()]:
        try:
            live[law] = run_law(law, args, folder)
        except PipelineError as err:  # the other controllers still run
            log.error("run failed", extra={"law": law, "error": str(err)})
            failed.append(f"{law}: {err}")
    (folder / "live_metrics.json").write_text(json.dumps(live, indent=1))
    from analysis.pipeline_report import report

    print(report(folder, live, args))
    for line in failed:
        print(f"failed: {line}")
    print(f"\nrun folder: {folder}  ({time.monotonic() - started:.0f} s)")
    return 1 if failed else 0
