"""analysis._gather: the reader copies the messages of indexed chunks by their Message
Indexes, without the numba kernel, and gets what the kernel gets. (Every test of
test_archive.py and test_archive_damage.py also runs both ways: conftest's ``copy_path``.)"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from valvebench.analysis import _mcap, _reader
from valvebench.analysis.archive import read_run

from .archive_files import assert_same


def _read_both(path: Path, monkeypatch) -> tuple:
    """``path`` read by index with the kernel forbidden, then by the kernel alone."""
    def no_kernel(self, buf, offset, pos=0):
        raise AssertionError(f"the kernel walked chunk {offset} from byte {pos}")

    with monkeypatch.context() as patch:
        patch.setattr(_reader, "KERNEL_ABOVE_MESSAGES", 1 << 62)
        patch.setattr(_reader.Reader, "_walk", no_kernel)
        by_index = read_run(path)
    with monkeypatch.context() as patch:
        patch.setattr(_reader, "KERNEL_ABOVE_MESSAGES", -1)
        by_kernel = read_run(path)
    return by_index, by_kernel


def test_files_of_mcaps_writer_and_the_recorder_need_no_kernel(good, archives, monkeypatch):
    """Schemas and Channels inside the first chunk, the events (strings) and the run
    descriptor are taken in file order beside the copied messages."""
    files = [good, *sorted(archives.rglob("*.mcap"))]
    assert len(files) >= 3
    for path in files:
        by_index, by_kernel = _read_both(path, monkeypatch)
        assert by_index.tables.keys() == by_kernel.tables.keys()
        for name, table in by_kernel.tables.items():
            assert len(table) > 0 or name == "event", (path, name)
            assert_same(by_index.tables[name], table)
        assert (by_index.descriptor, by_index.warnings, by_index.damage) == \
               (by_kernel.descriptor, by_kernel.warnings, by_kernel.damage)


def test_analysing_a_run_from_the_shell_loads_no_numba(archives):
    """What a command analysing a short run imports: numba's start-up (~0.8 s) is left out."""
    path = next(iter(sorted(archives.rglob("*.mcap"))))
    code = ("import sys; from valvebench.analysis.batch import analyse; "
            f"r = analyse([{str(path)!r}]); "
            "assert not r.results[0].row.get('error'), r.results[0].row; "
            "print(r.results[0].metrics['error_rms_m'] > 0, 'numba' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split() == ["True", "False"]


@pytest.mark.parametrize("above, kernel", [(10**7, False), (1000, True)])
def test_the_kernel_takes_files_of_many_messages(good, monkeypatch, above, kernel):
    """The summary's message count (``good``: 2 400 messages) decides."""
    monkeypatch.setattr(_reader, "KERNEL_ABOVE_MESSAGES", above)
    walked = []
    real = _reader.Reader._walk
    monkeypatch.setattr(_reader.Reader, "_walk",
                        lambda self, *a: walked.append(a[1]) or real(self, *a))
    assert sum(_reader.summary_of(str(good)).counts.values()) > 1000
    assert len(read_run(good).tables["sample"]) == 600
    assert bool(walked) is kernel


def test_message_indexes_in_another_order_are_sorted_by_offset(good, tmp_path, monkeypatch):
    """The spec orders a Message Index by log time, not by offset: entries reversed (another
    writer's, or messages logged out of order) give the same tables, still without the
    kernel."""
    data = bytearray(good.read_bytes())
    with open(good, "rb") as f:
        f.seek(8)
        for op, offset, body in _mcap.records(f, len(data), (_mcap.OP_MESSAGE_INDEX,)):
            if op == _mcap.OP_MESSAGE_INDEX:
                at = offset + 9 + 6
                entries = np.frombuffer(body, np.uint8, offset=6).reshape(-1, 16)
                data[at:at + entries.size] = entries[::-1].tobytes()
    reordered = tmp_path / "reordered.mcap"
    reordered.write_bytes(bytes(data))
    by_index, by_kernel = _read_both(reordered, monkeypatch)
    for name, table in read_run(good).tables.items():
        assert_same(by_index.tables[name], table)
        assert_same(by_kernel.tables[name], table)
