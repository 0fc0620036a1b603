"""Run control of a remote bench through its supervisor (analysis/supervisor.py).

``valvebench remote status|start|stop|runs|summary`` sends one request; ``valvebench run
--connect …`` (or ``--config operator.json5``) runs the job on a remote bench instead of
spawning the services here: for each law it starts a run, waits for its end and prints the
run's summary metrics. Both need the ``operator`` role to start or stop (the router's ACL).
"""

from __future__ import annotations

import argparse
import json
import time

import zenoh

from valvebench.controller.choices import DEFAULT_PROFILE
from valvebench.controller.cli import check_count, check_duration, parse_laws
from valvebench.daq.bench_cli import lost_run, query
from valvebench.daq.wire import BenchKeys
from valvebench.daq.zconf import (EMBEDDED_ENDPOINT, TOOL_CONNECT_S, add_zenoh_arguments,
                                  open_session, zenoh_config)

ACTIONS = ("status", "start", "stop", "runs", "summary")
QUERY_S = 30.0  # a query answered at once by a live service, on a busy machine
#: requests that do work first: start (the supervisor brings the controller up), summary
#: (it analyses the archive), stop (it waits for the controller to end)
WORK_S = {"start": 600.0, "summary": 600.0, "stop": 60.0}


def request(session: zenoh.Session, keys: BenchKeys, action: str, payload: dict | None = None,
            timeout_s: float | None = None) -> dict:
    """The supervisor's answer to ``action`` (timeout: :data:`WORK_S` or :data:`QUERY_S`)."""
    key = {"status": keys.run_status, "start": keys.run_start, "stop": keys.run_stop,
           "runs": keys.run_list, "summary": keys.run_summary}[action]
    return query(session, key, payload or {}, timeout_s or WORK_S.get(action, QUERY_S))


def remote_run(session: zenoh.Session, keys: BenchKeys, run: dict, poll_s: float = 1.0) -> dict:
    """Start ``run`` on the remote bench, wait for its end; the supervisor's ``last_run``, the
    daq's watchdog state at the end, and ``lost``: why the daq disarmed during the run, if it did
    (a trip). A tripped run is stopped at once: its controller would wait for an operator's
    re-arm, and a lock-step bench with it, forever."""
    request(session, keys, "start", run)
    lost = None
    while (status := request(session, keys, "status"))["state"] == "running":
        lost = lost_run(daq := query(session, keys.status, timeout_s=QUERY_S))
        if lost is not None:
            status = request(session, keys, "stop", {"by": "valvebench run (the daq disarmed)"})
            break
        time.sleep(poll_s)
    daq = query(session, keys.status, timeout_s=QUERY_S)
    return {**status["last_run"], "lost": lost,
            "daq": {k: daq.get(k) for k in ("armed", "trip_reason", "watchdog_trips")}}


def add_subparser(subparsers) -> None:
    p = subparsers.add_parser("remote", help="run control of a remote bench (supervisor)",
                              description=__doc__)
    p.add_argument("action", choices=ACTIONS)
    p.add_argument("--bench-id", default="bench0",
                   help="bench id: keys are valvebench/<bench-id>/…")
    p.add_argument("--law", default="adaptive", help="start: control law")
    p.add_argument("--profile", default=DEFAULT_PROFILE,
                   help="start: test profile (a packaged name)")
    p.add_argument("--seed", type=int, default=0, help="start: seed of a random-phase profile")
    p.add_argument("--duration", type=float, help="start: run length (s)")
    p.add_argument("--run", help="summary: the archived run (a name that runs lists)")
    p.add_argument("--by", default="operator", help="who asks (recorded)")
    p.add_argument("--timeout", type=float, metavar="S",
                   help="how long to wait for the answer (default: 600 s for start and summary, "
                        "60 s for stop, 30 s otherwise)")
    add_zenoh_arguments(p)
    p.set_defaults(func=run_remote)


def run_remote(args: argparse.Namespace) -> int:
    check_duration(args.duration)
    check_duration(args.timeout, "--timeout")
    check_count(args.seed, "--seed", lo=0)
    keys = BenchKeys(args.bench_id)
    payload = {"start": {"law": args.law, "profile": args.profile, "seed": args.seed,
                         "duration_s": args.duration, "by": args.by},
               "stop": {"by": args.by}, "summary": {"run": args.run}}.get(args.action)
    conf = zenoh_config(args, default_connect=[EMBEDDED_ENDPOINT])
    with open_session(conf, args.config, connect_within_s=TOOL_CONNECT_S) as session:
        answer = request(session, keys, args.action, payload, args.timeout)
    print(json.dumps(answer, indent=1))
    return 0


def add_run_subparser(subparsers) -> None:
    """``valvebench run`` (analysis.pipeline) plus ``--connect/--config``: drive a remote
    bench through its supervisor instead of spawning the services on this machine."""
    from valvebench.analysis import pipeline

    pipeline.add_subparser(subparsers)
    p = subparsers.choices["run"]
    g = p.add_argument_group("remote bench (through its supervisor)")
    g.add_argument("--config", metavar="FILE.json5", help="zenoh config (role operator)")
    g.add_argument("-e", "--connect", action="append", default=[], metavar="ENDPOINT",
                   help="the bench router's endpoint, e.g. tls/<host>:7447 (repeatable)")
    p.set_defaults(func=lambda a: _run_job(a, pipeline.run))


def _run_job(args: argparse.Namespace, local) -> int:
    if not (args.config or args.connect):
        return local(args)
    laws = parse_laws(args.laws)
    check_duration(args.duration)
    check_count(args.seed, "--seed", lo=0)
    keys = BenchKeys(args.bench_id)
    zargs = argparse.Namespace(config=args.config, connect=args.connect, listen=[], mode=None)
    conf = zenoh_config(zargs)
    failed = []
    with open_session(conf, args.config, connect_within_s=TOOL_CONNECT_S) as session:
        for law in laws:  # as the local job: a lost run is reported, the other laws still run
            last = remote_run(session, keys, {"law": law, "profile": args.profile,
                                              "seed": args.seed, "duration_s": args.duration})
            print(json.dumps({"law": law, "run": last}, indent=1), flush=True)
            if last["lost"] is not None:
                failed.append(f"{law}: {last['lost']}")
            elif last.get("returncode") != 0:
                failed.append(f"{law}: the controller exited with {last.get('returncode')}")
        print(json.dumps(request(session, keys, "runs"), indent=1))
    for line in failed:
        print(f"failed: {line}")
    return 1 if failed else 0
