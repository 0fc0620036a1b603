"""``valvebench router``: the bench's zenoh router (deploy/zenoh/router.json5).

In the production topology every service and remote tool is a client of this router, with
multicast scouting and gossip off: TLS with mutual authentication, user/password
authentication and the deny-by-default access-control list are all enforced here
(deploy/README.md). The process only holds the router session open until SIGTERM/SIGINT.
"""

from __future__ import annotations

import argparse
import logging

import zenoh

from .errors import ConfigError
from .shutdown import stop_on_signals
from .zconf import add_zenoh_arguments, open_session, zenoh_config

log = logging.getLogger("router")


def add_subparser(subparsers) -> None:
    p = subparsers.add_parser("router", help="the bench's zenoh router (TLS, auth, ACL)",
                              description=__doc__)
    add_zenoh_arguments(p)
    p.add_argument("--insecure", action="store_true",
                   help="allow running without --config (plain TCP, no auth, no ACL; tests)")
    p.set_defaults(func=run)


def router_config(args: argparse.Namespace) -> zenoh.Config:
    """The router's configuration: ``--config`` is required unless ``--insecure``."""
    if not args.config and not args.insecure:
        raise ConfigError("valvebench router needs --config deploy/zenoh/router.json5 "
                          "(rendered by deploy/make-certs.sh), or --insecure")
    args.mode = args.mode or "router"
    conf = zenoh_config(args, default_listen=["tcp/127.0.0.1:7447"])
    if not args.config:
        conf.insert_json5("scouting/gossip/enabled", "false")
    return conf


def run(args: argparse.Namespace) -> int:
    conf = router_config(args)
    stop = stop_on_signals()
    with open_session(conf, args.config) as session:
        log.info("router running", extra={"zid": str(session.info.zid()),
                                          "config": args.config or "insecure"})
        while not stop.wait(5.0):
            log.debug("router links", extra={"clients": len(list(session.info.peers_zid()))})
    log.info("router stopped")
    return 0
