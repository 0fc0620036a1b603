"""The wire contract: key expressions, messages and their codecs, the bench DBC.

This package depends on nothing else of valvebench; every service imports it.
"""

from typing import Any

from .cdr import MESSAGE_ENCODING, SCHEMA_ENCODING, ZENOH_JSON, Codec, CodecError, Time
from .keys import DEFAULT_BENCH_ID, BenchKeys
from .messages import (
    COMMAND,
    EVENT,
    LEGACY,
    STATE,
    SAMPLE,
    TRUTH,
    AmplifierCommand,
    BadFrame,
    ControlLaw,
    ControllerState,
    BenchEvent,
    BenchSample,
    BenchStatus,
    EventKind,
    RejectReason,
    SimTruth,
    decode_known,
)

__all__ = [
    "MESSAGE_ENCODING", "SCHEMA_ENCODING", "ZENOH_JSON", "Codec", "CodecError", "DEFAULT_BENCH_ID",
    "BenchKeys", "COMMAND", "EVENT", "LEGACY", "SAMPLE", "STATE", "TRUTH", "AmplifierCommand",
    "BadFrame", "ControlLaw", "ControllerState",
    "BenchEvent", "BenchSample", "BenchStatus", "EventKind", "RejectReason", "SimTruth", "Time",
    "codec_for_key", "decode_known",
]


def codec_for_key(keys: BenchKeys, key: str) -> Codec | None:
    """The codec of the messages published on ``key``, or None for keys without one."""
    codecs: dict[str, Codec[Any]] = {keys.sample: SAMPLE, keys.command: COMMAND,
                                     keys.event: EVENT, keys.truth: TRUTH, keys.state: STATE}
    return codecs.get(key)
