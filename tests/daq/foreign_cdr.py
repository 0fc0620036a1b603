"""CDR payloads that eProsima Fast CDR wrote (data/fastcdr_encode.cpp says how), one per
wire message, padded as an RTPS reader delivers them. They are of the wire versions of their
time (BenchSample, SimTruth and ControllerState before their ``stamp``): each comes with the
codec of its version byte, the current one or one of ``LEGACY``."""

from __future__ import annotations

from pathlib import Path

from valvebench.daq.wire import COMMAND, EVENT, LEGACY, SAMPLE, STATE, TRUTH, Codec

DATA = Path(__file__).with_name("data") / "fastcdr_payloads.txt"
CODECS = {c.cls.__name__: c for c in (SAMPLE, COMMAND, EVENT, TRUTH, STATE)}


def fastcdr_payloads() -> list[tuple[Codec, bytes]]:
    """(codec of the payload's wire version, payload) of each message in :data:`DATA`."""
    out = []
    for line in DATA.read_text().splitlines():
        name, hexed = line.split()
        payload = bytes.fromhex(hexed)
        current = CODECS[name]
        (codec,) = [c for c in (current, *LEGACY.get(current.schema_name, ()))
                    if c.version == payload[4]]
        out.append((codec, payload))
    return out
