"""The bench's CAN database (``bench.dbc``), loaded once with cantools."""

from __future__ import annotations

from functools import cache
from importlib import resources

import cantools.database
from cantools.database.can import Database

SPOOL = "BenchSpool"
HYDRAULICS = "BenchHydraulics"
COMMAND = "AmplifierCommand"


@cache
def bench_database() -> Database:
    """The packaged bench DBC, parsed and strictly checked (signals inside their frames)."""
    text = resources.files(__package__).joinpath("bench.dbc").read_text()
    return cantools.database.load_string(text, database_format="dbc", strict=True)
