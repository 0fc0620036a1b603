"""ROS 2's ``rcl_interfaces/msg/Log`` in CDR: the form in which archives carry the bench's events
for log viewers (Foxglove's Log panel, ``ros2 bag`` tools), beside the events themselves.

The message is not a valvebench codec (it has no version field and a nested
``builtin_interfaces/Time``), so it has its own small encoder. Levels are ROS 2's, which are
Python's ``logging`` levels (10 debug … 50 fatal).
"""

from __future__ import annotations

import struct

from .cdr import CDR_LE_HEADER, TIME_TYPE, Time, definitions

SCHEMA_NAME = "rcl_interfaces/msg/Log"
#: the ros2msg text with its dependency, as rosbag2 writes it (definitions joined by a line of
#: 80 "=" and "MSG: <type>")
SCHEMA = f"""byte DEBUG=10
byte INFO=20
byte WARN=30
byte ERROR=40
byte FATAL=50
{TIME_TYPE} stamp
uint8 level
string name
string msg
string file
string function
uint32 line
{definitions([TIME_TYPE])}""".encode()

_HEAD = struct.Struct("<iIB")  # stamp.sec, stamp.nanosec, level


def encode(stamp_ns: int, level: int, name: str, msg: str, file: str = "",
           function: str = "", line: int = 0) -> bytes:
    """One Log message; ``stamp_ns`` is ns since the epoch."""
    body = bytearray(_HEAD.pack(*Time.of_ns(stamp_ns), level))
    for text in (name, msg, file, function):
        _align(body, 4)
        data = text.encode() + b"\x00"
        body += struct.pack("<I", len(data)) + data
    _align(body, 4)
    body += struct.pack("<I", line)
    return CDR_LE_HEADER + bytes(body)


def _align(body: bytearray, size: int) -> None:
    body += b"\x00" * (-len(body) % size)
