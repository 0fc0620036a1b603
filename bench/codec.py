"""Benchmark: wire codec cost, encode + decode of one message, in µs (median of repeats).

The baseline printed beside it is ``struct`` packing the same fields with no header or
version check, run in the same process: the codec's overhead over the floor of pure Python.

    python bench/codec.py
"""

from __future__ import annotations

import os
import platform
import statistics
import struct
import timeit

from valvebench.daq.wire import COMMAND, EVENT, SAMPLE, TRUTH, Time

WALL = Time.of_ns(1_797_000_123_456_000_000)  # the stamp: origin + stamp_ns
EXAMPLES = {
    SAMPLE: SAMPLE.cls(123456, 123_456_000_000, WALL, 1_797_000_000_000_000_000, 1.234e-3, 2.5e6,
                       2.4e6, 0.31, 64, 1),
    COMMAND: COMMAND.cls(99, 123456, 1_797_000_000_000_000_000, 0.31, True),
    TRUTH: TRUTH.cls(123_456_000_000, WALL, *([1.0] * 14)),
    EVENT: EVENT.cls(1_797_000_000_000_000_000, 123456, 3, 0.0, 7, 4, "STALE: command 12"),
}


def per_call_us(fn, number: int = 100_000, repeat: int = 7) -> float:
    return statistics.median(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e6


def main() -> None:
    print(f"machine: {platform.node()} {platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}")
    floor_struct = struct.Struct("<QQiIQddddBB")
    s = SAMPLE.flat(EXAMPLES[SAMPLE])
    floor = per_call_us(lambda: floor_struct.unpack(floor_struct.pack(*s)))
    print(f"baseline struct pack+unpack of BenchSample's fields: {floor:.2f} µs")
    for codec, msg in EXAMPLES.items():
        cost = per_call_us(lambda: codec.decode(codec.encode(msg)))
        print(f"{codec.schema_name:<40} encode+decode {cost:5.2f} µs "
              f"({cost / floor:.1f}x baseline, {len(codec.encode(msg))} bytes)"
              + ("   target <= 2 µs" if codec is SAMPLE else ""))


if __name__ == "__main__":
    main()
