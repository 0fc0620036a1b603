"""``valvebench bench status|arm|disarm``: the operator's queries to a running daq."""

from __future__ import annotations

import argparse
import json
from typing import Any

import zenoh

from .wire import BenchKeys
from .wire.messages import RELEASED
from .zconf import (EMBEDDED_ENDPOINT, TOOL_CONNECT_S, add_zenoh_arguments, open_session,
                    zenoh_config)


class NoReply(ConnectionError):
    """No answer (the service is not running, not reachable, or access was denied)."""


def lost_run(status: dict) -> str | None:
    """Why a run on the bench whose daq status is ``status`` (the status query's answer) was
    lost (its trip or disarm reason, in a sentence), or None: armed, or released by the
    controller at the run's end."""
    if status["armed"] or status["trip_reason"] == RELEASED:
        return None
    return f"the daq disarmed during the run ({status['trip_reason']}); the run is incomplete"


def query(session: zenoh.Session, key: str, payload: dict | None = None,
          timeout_s: float = 3.0) -> dict:
    """The JSON answer of the daq's queryable ``key``; :class:`NoReply` or ValueError if none."""
    kwargs: dict[str, Any] = {"timeout": timeout_s}
    if payload is not None:
        kwargs["payload"] = json.dumps(payload)
    for reply in session.get(key, **kwargs):
        if reply.ok is None:
            raise ValueError(f"{key}: {reply.err.payload.to_bytes().decode(errors='replace')}")
        return json.loads(reply.ok.payload.to_bytes())
    raise NoReply(f"no answer on {key} within {timeout_s} s: is the service running and "
                  "reachable, and does your role allow this query (access denied)?")


def add_subparser(subparsers) -> None:
    p = subparsers.add_parser("bench", help="query or arm a running daq", description=__doc__)
    p.add_argument("action", choices=["status", "arm", "disarm"])
    p.add_argument("--bench-id", default="bench0",
                   help="bench id: keys are valvebench/<bench-id>/…")
    p.add_argument("--by", default="operator", help="who arms (recorded in the event)")
    add_zenoh_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    keys = BenchKeys(args.bench_id)
    conf = zenoh_config(args, default_connect=[EMBEDDED_ENDPOINT])
    with open_session(conf, args.config, connect_within_s=TOOL_CONNECT_S) as session:
        if args.action == "status":
            answer = query(session, keys.status)
        else:
            answer = query(session, keys.arm, {"action": args.action, "by": args.by})
    print(json.dumps(answer, indent=1))
    return 0
