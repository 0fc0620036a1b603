"""Zenoh session options shared by every service, in the style of zenoh-python's examples.

``--config FILE.json5`` loads a full zenoh configuration; ``--mode``, ``--connect`` and
``--listen`` override it. Without ``--config`` a service gets the embedded default: a peer with
multicast scouting off, linked over 127.0.0.1 only. The daq listens on :data:`EMBEDDED_ENDPOINT`
and the other services connect to it; gossip over those links lets the other peers find each
other without any multicast (see docs/zenoh.md).
"""

from __future__ import annotations

import argparse
import json
import socket
from typing import Sequence

import zenoh

from .errors import ConfigError

EMBEDDED_ENDPOINT = "tcp/127.0.0.1:7447"
LOOPBACK_ANY_PORT = "tcp/127.0.0.1:0"


def add_zenoh_arguments(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("zenoh")
    group.add_argument("--config", metavar="FILE.json5", help="zenoh configuration file")
    group.add_argument("--mode", choices=["peer", "client", "router"],
                       help="zenoh session mode (default: peer)")
    group.add_argument("-e", "--connect", action="append", default=[], metavar="ENDPOINT",
                       help="endpoint to connect to, e.g. tcp/127.0.0.1:7447 (repeatable)")
    group.add_argument("-l", "--listen", action="append", default=[], metavar="ENDPOINT",
                       help="endpoint to listen on (repeatable)")


def zenoh_config(args: argparse.Namespace, default_listen: Sequence[str] = (),
                 default_connect: Sequence[str] = ()) -> zenoh.Config:
    """The session configuration from the options, or the embedded loopback default."""
    if args.config:
        try:
            conf = zenoh.Config.from_file(args.config)
        except Exception as err:  # zenoh raises ZError with the parser's message
            raise ConfigError(f"zenoh config {args.config}: {err}") from err
        listen, connect = args.listen, args.connect
    else:
        conf = zenoh.Config()
        _insert(conf, "scouting/multicast/enabled", False)
        listen = args.listen or list(default_listen) or [LOOPBACK_ANY_PORT]
        connect = args.connect or list(default_connect)
    _insert(conf, "mode", args.mode or ("peer" if not args.config else None))
    if listen:
        _insert(conf, "listen/endpoints", listen)
    if connect:
        _insert(conf, "connect/endpoints", connect)
    return conf


def free_loopback_port() -> int:
    """A TCP port on 127.0.0.1 that is free now (for a listener started right after)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def loopback_peer(listen: str | None = None, connect: str | None = None) -> zenoh.Config:
    """A peer on 127.0.0.1 only, multicast scouting off (as the embedded default), listening on
    ``listen`` (default: any free port) and connecting to ``connect``."""
    conf = zenoh.Config()
    _insert(conf, "mode", "peer")
    _insert(conf, "scouting/multicast/enabled", False)
    _insert(conf, "listen/endpoints", [listen or LOOPBACK_ANY_PORT])
    if connect:
        _insert(conf, "connect/endpoints", [connect])
    return conf


def _insert(conf: zenoh.Config, key: str, value: object) -> None:
    if value is None:
        return
    try:
        conf.insert_json5(key, json.dumps(value))
    except Exception as err:
        raise ConfigError(f"zenoh option {key}={value!r}: {err}") from err
