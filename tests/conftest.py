"""Fixtures shared by the whole suite: loopback zenoh sessions and leak checks."""

from __future__ import annotations

import json
import socket
import threading
import uuid

import pytest
import zenoh


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def loopback_config(listen: str | None = None, connect: str | None = None) -> zenoh.Config:
    """A peer on 127.0.0.1 only, multicast scouting off (as the embedded default)."""
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("listen/endpoints", json.dumps([listen or "tcp/127.0.0.1:0"]))
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps([connect]))
    return conf


@pytest.fixture
def zenoh_pair():
    """(service session listening on a free loopback port, client session connected to it)."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    service = zenoh.open(loopback_config(listen=endpoint))
    client = zenoh.open(loopback_config(connect=endpoint))
    try:
        yield service, client
    finally:
        client.close()
        service.close()


@pytest.fixture
def channel() -> str:
    """A virtual CAN channel name no other test uses."""
    return f"test-{uuid.uuid4().hex[:8]}"


@pytest.fixture(autouse=True)
def no_leaked_threads():
    """Fail a test that leaves one of our service threads running."""
    yield
    ours = ("daq-", "sim-bench", "controller-", "recorder-")
    leaked = [t.name for t in threading.enumerate() if t.name.startswith(ours) and t.is_alive()]
    assert not leaked, f"threads left running: {leaked}"
