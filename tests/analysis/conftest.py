"""Fixtures shared by the analysis tests."""

from __future__ import annotations

from pathlib import Path

import pytest

from valvebench.daq.cli import main

from .archive_files import messages, write_archive

#: the laws of :func:`archives`
SIMULATED_LAWS = ("pid", "adaptive")


@pytest.fixture(scope="session")
def archives(tmp_path_factory) -> Path:
    """A folder of two real archives, read only: PID and adaptive on the simulated bench, 5 s,
    seed 0 (``valvebench simulate --out``)."""
    out = tmp_path_factory.mktemp("simulated") / "runs"
    assert main(["simulate", "--laws", ",".join(SIMULATED_LAWS), "--duration", "5",
                 "--workers", "1", "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def good(tmp_path_factory) -> Path:
    """An intact archive of 600 bench periods written with mcap's Writer (archive_files)."""
    return write_archive(tmp_path_factory.mktemp("a") / "run.mcap", messages(600))
