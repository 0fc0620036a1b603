"""``valvebench supervisor``: run control of a bench over zenoh (queryables).

On the bench PC beside the daq, recorder and analysis services, it answers
``<root>/supervisor/{status,start,stop,runs,summary}`` (:class:`valvebench.daq.wire.BenchKeys`):

* ``start`` ``{"law": …, "profile": NAME, "seed": N, "duration_s": S, "fidelity": …}`` spawns
  ``valvebench controller`` (like ``valvebench run``) with the controller's own zenoh config,
  waits for its liveliness token and arms the daq; ``stop`` ends it and disarms the daq. A
  supervisor that dies, even by SIGKILL, takes its controller with it (SIGTERM).
  The router lets only the ``operator`` role query these two (deploy/zenoh/router.json5).
* ``runs`` lists the archived runs of the recorder's folder; ``summary`` ``{"run": NAME}``
  analyses one with :func:`valvebench.analysis.batch.analyse_run` (the batch figures).

Parameters are checked strictly: a remote user names a packaged profile, never a file.
"""

from __future__ import annotations

import argparse
import json
import logging
import re
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import zenoh

from valvebench.controller.choices import DEFAULT_PROFILE, FIDELITIES, LAWS
from valvebench.daq.bench_cli import query
from valvebench.daq.service_cli import add_bench_arguments
from valvebench.daq.shutdown import child_env, stop_on_signals
from valvebench.daq.wire import BenchKeys

from valvebench.analysis.pipeline import stop_process
from valvebench.daq.zconf import (EMBEDDED_ENDPOINT, Declared, add_zenoh_arguments, encoding,
                                  open_session, zenoh_config)

log = logging.getLogger("supervisor")
_NAME = re.compile(r"^[A-Za-z0-9_.-]+$")
PROFILES_DIR = Path(__file__).resolve().parent.parent / "controller" / "profiles"


class RunRequestError(ValueError):
    """A start/stop/summary request that the supervisor refuses; the message says why."""


def parse_start(request: dict) -> dict:
    """The checked run parameters of a start request."""
    unknown = set(request) - {"law", "profile", "seed", "duration_s", "fidelity", "by"}
    if unknown:
        raise RunRequestError(f"unknown parameters {sorted(unknown)}")
    run = {"law": request.get("law", "adaptive"), "profile": request.get("profile", DEFAULT_PROFILE),
           "seed": request.get("seed", 0), "duration_s": request.get("duration_s"),
           "fidelity": request.get("fidelity", "main_stage")}
    if run["law"] not in LAWS:
        raise RunRequestError(f"law must be one of {', '.join(LAWS)}")
    if run["fidelity"] not in FIDELITIES:
        raise RunRequestError(f"fidelity must be one of {', '.join(FIDELITIES)}")
    if not (isinstance(run["profile"], str) and _NAME.match(run["profile"])
            and (PROFILES_DIR / f"{run['profile']}.toml").is_file()):
        raise RunRequestError("profile must name a packaged profile: " + ", ".join(
            sorted(p.stem for p in PROFILES_DIR.glob("*.toml"))))
    if not isinstance(run["seed"], int) or isinstance(run["seed"], bool):
        raise RunRequestError("seed must be an integer")
    d = run["duration_s"]
    if d is not None and not (isinstance(d, (int, float)) and 0 < d <= 3600):
        raise RunRequestError("duration_s must be in (0, 3600]")
    return run


class Supervisor:
    """Run control of one bench on an open ``session``; one controller process at a time."""

    def __init__(self, session: zenoh.Session, keys: BenchKeys, archive: Path,
                 controller_zenoh: list[str], log_dir: Path):
        self.session, self.keys, self.archive = session, keys, archive
        self.controller_zenoh, self.log_dir = controller_zenoh, log_dir
        self._lock = threading.Lock()
        self._proc: subprocess.Popen | None = None
        # one long-lived thread starts every controller: Linux's parent-death signal
        # (daq.shutdown.follow_parent) fires when the thread that started the child ends, and a
        # request's worker thread ends with the request
        self._spawner = ThreadPoolExecutor(1, thread_name_prefix="supervisor-spawn")
        self._run: dict = {}
        self._last: dict = {}
        k = keys
        handlers = {k.run_status: self._status, k.run_start: self._start, k.run_stop: self._stop,
                    k.run_list: self._list, k.run_summary: self._summary}
        slow = {k.run_start, k.run_stop, k.run_summary}  # answered from a worker thread
        self._entities: list[Declared] = [
            session.declare_queryable(key, _answering(fn, key in slow))
            for key, fn in handlers.items()]
        self._entities.append(session.liveliness().declare_token(k.alive("supervisor")))

    # -- queryables (each returns the JSON answer or raises RunRequestError) -------------------
    def _status(self, request: dict) -> dict:
        with self._lock:
            return self._state()

    def _state(self) -> dict:
        proc = self._proc
        if proc is not None and proc.poll() is not None:
            self._last = {**self._run, "returncode": proc.returncode,
                          "ended": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
            self._proc, self._run = None, {}
        state = "running" if self._proc is not None else "idle"
        return {"bench_id": self.keys.bench_id, "state": state, "run": self._run,
                "last_run": self._last}

    def _start(self, request: dict) -> dict:
        run = parse_start(request)
        with self._lock:
            if self._state()["state"] == "running":
                raise RunRequestError("a run is in progress: stop it first")
            self._spawn(run, str(request.get("by", "operator")))
        self._wait_controller()
        query(self.session, self.keys.arm, {"by": f"supervisor ({self._run.get('by')})"})
        log.info("run started", extra=self._run)
        with self._lock:
            return self._state()

    def _spawn(self, run: dict, by: str) -> None:
        args = [sys.executable, "-m", "valvebench.daq.cli", "--log-format", "json", "controller",
                "--bench-id", self.keys.bench_id, *self.controller_zenoh, "--law", run["law"],
                "--profile", run["profile"], "--seed", str(run["seed"]),
                "--fidelity", run["fidelity"]]
        if run["duration_s"] is not None:
            args += ["--duration", str(run["duration_s"])]
        self.log_dir.mkdir(parents=True, exist_ok=True)
        stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
        with (self.log_dir / f"controller-{stamp}.log").open("w") as out:
            self._proc = self._spawner.submit(subprocess.Popen, args, stdout=out,
                                              stderr=subprocess.STDOUT, env=child_env()).result()
        self._run = {**run, "by": by, "started": stamp, "pid": self._proc.pid}

    def _wait_controller(self, timeout_s: float = 30.0) -> None:
        end = time.monotonic() + timeout_s
        key = self.keys.alive("controller")
        while time.monotonic() < end:
            if self._proc is None or self._proc.poll() is not None:
                raise RunRequestError("the controller exited at start: see the supervisor logs")
            if any(r.ok is not None and str(r.ok.key_expr) == key
                   for r in self.session.liveliness().get(key, timeout=1.0)):
                return
            time.sleep(0.2)
        self._terminate()
        raise RunRequestError(f"the controller did not come up within {timeout_s:.0f} s")

    def _stop(self, request: dict) -> dict:
        with self._lock:
            running = self._state()["state"] == "running"
            if running:
                self._terminate()
        query(self.session, self.keys.arm, {"action": "disarm",
                                            "by": f"supervisor ({request.get('by', 'operator')})"})
        with self._lock:
            return self._state()

    def _terminate(self) -> None:
        if self._proc is not None:
            stop_process(self._proc)

    def _list(self, request: dict) -> dict:
        return {"runs": [{"run": name, "files": len(files), **meta}
                         for name, files, meta in self._runs()]}

    def _summary(self, request: dict) -> dict:
        from valvebench.analysis.batch import analyse_run
        from valvebench.analysis.run import json_safe

        name = request.get("run")
        runs = {n: f for n, f, _ in self._runs()}
        if name not in runs:
            raise RunRequestError(f"no archived run {name!r}: see the runs queryable")
        result = analyse_run(runs[name])
        return json_safe({"run": name, "ok": result.ok, "summary": result.row,
                          "warnings": result.warnings[:20]})

    def _runs(self) -> list[tuple[str, list[str], dict]]:
        from valvebench.analysis.archive import ArchiveError, peek_metadata
        from valvebench.analysis.batch import find_archives, group_runs

        files, _ = find_archives([self.archive])
        groups, _ = group_runs(files)
        out = []
        for files in groups:
            try:
                descriptor, _, _ = peek_metadata(files[0])
            except ArchiveError:
                descriptor = {}
            meta = {k: descriptor.get(k) for k in ("law", "profile", "seed", "started")}
            out.append((str(Path(files[0]).relative_to(self.archive)), files, meta))
        return out

    def close(self) -> None:
        with self._lock:
            self._terminate()
        self._spawner.shutdown()
        for e in reversed(self._entities):
            e.undeclare()


def _answering(handler, threaded: bool = False):
    """A queryable callback: JSON request in, JSON answer (or an error reply) out; a slow
    handler runs in a thread of its own so that zenoh's callback thread is never held."""
    def answer(q: zenoh.Query) -> None:
        try:
            raw = q.payload.to_bytes() if q.payload is not None else b""
            request = json.loads(raw) if raw.strip() else {}
            if not isinstance(request, dict):
                raise RunRequestError("payload must be a JSON object")
            q.reply(q.key_expr, json.dumps(handler(request), default=str), encoding=encoding())
        except (ValueError, OSError) as err:
            q.reply_err(json.dumps({"error": str(err)}))
        except Exception as err:  # a request never kills the supervisor  # noqa: BLE001
            log.exception("request failed")
            q.reply_err(json.dumps({"error": f"{type(err).__name__}: {err}"}))

    def callback(q: zenoh.Query) -> None:
        if threaded:
            threading.Thread(target=answer, args=(q,), name="supervisor-request",
                             daemon=True).start()
        else:
            answer(q)
    return callback


def add_subparser(subparsers) -> None:
    p = subparsers.add_parser("supervisor", help="run control over zenoh (start/stop/list runs)",
                              description=__doc__)
    add_bench_arguments(p)
    add_zenoh_arguments(p)
    p.add_argument("--archive", default="runs", help="the recorder's archive folder")
    p.add_argument("--controller-config", metavar="FILE.json5",
                   help="zenoh config of the controllers it starts (role controller)")
    p.add_argument("--logs", default="runs/logs", help="folder of the controllers' logs")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    keys = BenchKeys(args.bench_id or "bench0")
    ctl = ["--config", args.controller_config] if args.controller_config else \
        ["--connect", (args.connect or [EMBEDDED_ENDPOINT])[0]]
    stop = stop_on_signals()
    conf = zenoh_config(args, default_connect=[EMBEDDED_ENDPOINT])
    with open_session(conf, args.config) as session:
        sup = Supervisor(session, keys, Path(args.archive).resolve(), ctl, Path(args.logs))
        log.info("supervisor running", extra={"bench_id": keys.bench_id})
        try:
            while not stop.wait(1.0):
                sup._status({})  # reap a finished controller
        finally:
            sup.close()
    return 0
