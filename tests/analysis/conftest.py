"""Fixtures shared by the analysis tests."""

from __future__ import annotations

from pathlib import Path

import pytest

from valvebench.analysis import _reader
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


@pytest.fixture(params=["by index", "kernel"])
def copy_path(request, monkeypatch) -> str:
    """The test on each of the reader's two ways of copying messages: by the chunks' Message
    Indexes (analysis/_gather.py, files of up to KERNEL_ABOVE_MESSAGES) and the numba kernel
    (larger files, and whatever the indexes do not describe)."""
    monkeypatch.setattr(_reader, "KERNEL_ABOVE_MESSAGES",
                        1 << 62 if request.param == "by index" else -1)
    return request.param
