"""The bench's CAN database (``bench.dbc``), loaded once with cantools.

cantools (0.2 s) is imported on the first call, not with this module: the bench configuration
imports :func:`cycle_bits` for its bus-load check, and the command lines import the
configuration to build their parsers (``valvebench --help``).
"""

from __future__ import annotations

from functools import cache
from importlib import resources
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from cantools.database.can import Database

SPOOL = "BenchSpool"
HYDRAULICS = "BenchHydraulics"
COMMAND = "AmplifierCommand"


@cache
def bench_database() -> Database:
    """The packaged bench DBC, parsed and strictly checked (signals inside their frames)."""
    import cantools.database
    from cantools.database.can import Database

    text = resources.files(__package__).joinpath("bench.dbc").read_text()
    db = cantools.database.load_string(text, database_format="dbc", strict=True)
    if not isinstance(db, Database):  # load_string may also return a diagnostics database
        raise TypeError(f"bench.dbc: a CAN database expected, got {type(db).__name__}")
    return db


def frame_bits(length: int, extended: bool = False) -> int:
    """Bits a classic CAN data frame of ``length`` bytes occupies on the bus, worst case: SOF to
    CRC with the most stuff bits the rule allows, CRC delimiter, ACK, EOF and intermission."""
    stuffable = (54 if extended else 34) + 8 * length  # SOF … CRC
    return stuffable + 13 + (stuffable - 1) // 4


def cycle_bits() -> int:
    """Worst-case bits of one bench cycle: every frame of the bench DBC once (the bench's
    spool and hydraulics frames, the amplifier command)."""
    return sum(frame_bits(m.length, m.is_extended_frame) for m in bench_database().messages)
