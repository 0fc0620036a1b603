"""Copying the messages of decompressed chunks into the reader's column blocks by their
Message Index records, with numpy alone: no numba to load, which saves a command that
analyses a short run ~0.6–0.8 s, though per message this copy costs ~3 times the kernel's
(:mod:`._kernel`). The reader takes it for files of up to ``KERNEL_ABOVE_MESSAGES``
(:mod:`._reader`).

Each Chunk is followed by one Message Index per channel: the offset of every message of that
channel in the chunk. A batch of chunks (decompressed end to end) is copied this way where the
indexes describe it exactly, so that what is copied is what the kernel would copy:

* the indexed records are Messages of the channel their index names, none overlapping the
  next or running over its chunk's end;
* what lies between them parses as records and holds no Message: Schemas and Channels (the
  first chunk holds the file's; a channel first used mid-run is defined there), handed to
  Python in file order with the messages;
* every message of a channel with a slot has the payload size of the slot's layout (no zero
  padding), the CDR header and encapsulation options, and the slot's version byte.

Where that fails, :func:`copy_batch` returns where it stopped (nothing after that is done),
and the reader walks the rest of those chunks with the kernel, which counts and reports what
it skips. Messages of string-carrying channels (events, the run descriptor) are handed to
Python in file order, as the kernel does.
"""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

from valvebench.daq.wire.cdr import MAX_PADDING

from ._mcap import MESSAGE_HEAD, OP_MESSAGE
from ._slots import IN_PYTHON, SKIP, Slots

RECORD_HEAD = 9  # opcode, body length
PAYLOAD_AT = RECORD_HEAD + MESSAGE_HEAD  # a message's payload, from its record's start
_ENTRY = np.dtype([("log_time", "<u8"), ("offset", "<u8")])


def index_offsets(body: bytes | memoryview) -> tuple[int, np.ndarray] | None:
    """(channel id, message offsets in the chunk) of a Message Index record's body; None if
    it does not parse."""
    if len(body) < 6:
        return None
    n = int.from_bytes(body[2:6], "little")
    if n != len(body) - 6 or n % _ENTRY.itemsize:
        return None
    return (int.from_bytes(body[:2], "little"),
            np.frombuffer(body, _ENTRY, offset=6)["offset"])


def copy_batch(buf: np.ndarray, sizes: Sequence[int],
               indexes: Sequence[list[tuple[int, np.ndarray]] | None], header: int,
               slot_of: np.ndarray, slots: Slots, on_record: Callable[[int, bytes], None],
               on_message: Callable[[int, bytes], None]) -> tuple[int, int] | None:
    """Copy the messages of chunks into ``slots`` (``buf``: their decompressed records end
    to end, ``sizes[i]`` bytes of chunk i, in file order; ``indexes[i]``: its parsed Message
    Indexes), in file order with the other records of the chunks, which go to
    ``on_record(opcode, body)``; messages of IN_PYTHON channels go to ``on_message(channel
    id, payload)``. Returns None when all is done, else (chunk, byte in it) from which
    nothing was done: the kernel's to walk (see the module's docstring for when)."""
    if not sizes or any(not ix for ix in indexes):
        return 0, 0
    bases = np.concatenate(([0], np.cumsum(sizes)))
    found = [(cid, o.astype(np.int64) + bases[i])
             for i, ix in enumerate(indexes) for cid, o in ix]  # type: ignore[union-attr]
    starts = np.concatenate([o for _, o in found])
    if not starts.size:
        return 0, 0
    cids = np.repeat([cid for cid, _ in found], [o.size for _, o in found])
    order = np.argsort(starts, kind="stable")
    starts, cids = starts[order], cids[order]
    lengths = _messages(buf, starts, cids, bases)
    if lengths is None:
        return 0, 0
    runs = _runs(buf, starts, starts + RECORD_HEAD + lengths, bases)
    if runs is None:
        return 0, 0
    whole = sum(first < last for first, last, _ in runs) == 1
    for first, last, records in runs:
        for op, body in records:
            on_record(op, body)  # (a Channel record may give a channel its slot)
        if first == last:
            continue
        span = None if whole else (int(starts[first]), int(starts[last - 1]))
        if not _copy_run(buf, _by_slot(found, slot_of, span), header, slots, on_message):
            chunk = int(np.searchsorted(bases, starts[first], "right")) - 1
            return chunk, int(starts[first] - bases[chunk])
    return None


def _by_slot(found: list[tuple[int, np.ndarray]], slot_of: np.ndarray,
             span: tuple[int, int] | None) -> dict[int, np.ndarray]:
    """Slot (or IN_PYTHON) -> the sorted starts of its messages (within ``span``, first and
    last start, if given), from each index's (channel id, starts)."""
    parts: dict[int, list[np.ndarray]] = {}
    for cid, at in found:
        s = int(slot_of[cid])
        if s != SKIP:
            parts.setdefault(s, []).append(
                at if span is None else at[(at >= span[0]) & (at <= span[1])])
    out = {}
    for s, p in parts.items():
        at = np.concatenate(p) if len(p) > 1 else p[0]
        out[s] = at if at.size < 2 or bool(np.all(at[1:] > at[:-1])) else np.sort(at)
    return out


def _copy_run(buf: np.ndarray, groups: dict[int, np.ndarray], header: int, slots: Slots,
              on_message: Callable[[int, bytes], None]) -> bool:
    """Copy a run of messages (:func:`copy_batch`; ``groups``: :func:`_by_slot`); False,
    with nothing done, if a slot's payloads are not all of its layout."""
    mine = {s: at for s, at in groups.items() if s >= 0 and at.size}
    if not all(_payloads_fit(buf, at, header, slots, s) for s, at in mine.items()):
        return False
    for s, at in mine.items():
        _store(buf, at, slots, s)
    for a in groups.get(IN_PYTHON, np.empty(0, np.int64)).tolist():
        n = int.from_bytes(buf[a + 1:a + RECORD_HEAD].tobytes(), "little")
        body = buf[a + RECORD_HEAD:a + RECORD_HEAD + n].tobytes()
        on_message(int.from_bytes(body[:2], "little"), body[MESSAGE_HEAD:])
    return True


def _messages(buf: np.ndarray, starts: np.ndarray, cids: np.ndarray,
              bases: np.ndarray) -> np.ndarray | None:
    """The body lengths of the records at ``starts`` (sorted) if they are Messages of the
    channels ``cids``, none overlapping the next or running over its chunk (``bases``: the
    chunks' starts and the end)."""
    total = int(bases[-1])
    if starts[0] < 0 or starts[-1] > total - PAYLOAD_AT:
        return None
    lengths = _field(buf, starts, 1, "<u8").astype(np.int64)
    ends = starts + RECORD_HEAD + lengths
    chunk = np.searchsorted(bases, starts, "right")
    if (np.any(lengths < MESSAGE_HEAD) or np.any(ends[:-1] > starts[1:])
            or np.any(ends > bases[chunk]) or np.any(buf[starts] != OP_MESSAGE)
            or np.any(_field(buf, starts, RECORD_HEAD, "<u2") != cids)):
        return None
    return lengths


Run = tuple[int, int, list[tuple[int, bytes]]]  # other records, then messages first:last


def _runs(buf: np.ndarray, starts: np.ndarray, ends: np.ndarray,
          bases: np.ndarray) -> list[Run] | None:
    """The chunks as runs of indexed messages, each after the records between it and the
    run before (Schemas, Channels, …: a few per file); None if those do not parse as
    records or hold a Message no index names."""
    gaps = np.flatnonzero(ends[:-1] != starts[1:]) + 1  # runs start at 0 and there
    firsts = np.concatenate(([0], gaps))
    lasts = np.concatenate((gaps, [starts.size]))
    runs: list[Run] = []
    before = 0  # end of the previous run
    for first, last in zip(firsts.tolist(), lasts.tolist()):
        records = _records(buf, before, int(starts[first]), bases)
        if records is None:
            return None
        runs.append((first, last, records))
        before = int(ends[last - 1])
    records = _records(buf, before, int(bases[-1]), bases)
    if records is None:
        return None
    runs.append((starts.size, starts.size, records))
    return runs


def _records(buf: np.ndarray, begin: int, end: int,
             bases: np.ndarray) -> list[tuple[int, bytes]] | None:
    """(opcode, body) of the records from ``begin`` to ``end``, none of them a Message or
    running over a chunk's end; None if they do not."""
    out, pos = [], begin
    while pos < end:
        stop = int(bases[np.searchsorted(bases, pos, "right")])
        n = int.from_bytes(buf[pos + 1:pos + RECORD_HEAD].tobytes(), "little")
        if pos + RECORD_HEAD > stop or n > stop - pos - RECORD_HEAD or buf[pos] == OP_MESSAGE:
            return None
        out.append((int(buf[pos]), buf[pos + RECORD_HEAD:pos + RECORD_HEAD + n].tobytes()))
        pos += RECORD_HEAD + n
    return out if pos == end else None


def _payloads_fit(buf: np.ndarray, starts: np.ndarray, header: int, slots: Slots,
                  slot: int) -> bool:
    """Whether the messages at ``starts`` all have ``slot``'s payload size (unpadded), the
    CDR ``header``, encapsulation options of a padding count only, and its version byte."""
    head = _field(buf, starts, PAYLOAD_AT, "<u4")  # representation, options
    lengths = _field(buf, starts, 1, "<u8")
    return bool(np.all(lengths == MESSAGE_HEAD + slots.sizes[slot])
                and np.all(head & 0xFFFFFF == header)
                and np.all(head >> 24 <= MAX_PADDING)
                and np.all(_field(buf, starts, PAYLOAD_AT + 4, "u1") == slots.versions[slot]))


def _store(buf: np.ndarray, starts: np.ndarray, slots: Slots, slot: int) -> None:
    """Append the fields of the messages at ``starts`` to ``slot``'s block rows: the
    payloads are gathered whole (one copy per message), then each field is copied out."""
    r, n = int(slots.rows[slot]), starts.size
    if r + n > slots.capacity:
        slots.grow(max(2 * slots.capacity, r + n))
    size = int(slots.sizes[slot])
    payloads = _view(buf, PAYLOAD_AT, np.dtype((np.void, size)))[starts]
    for w, block in slots.blocks.items():
        first, last = slots.spans[w][slot]
        for row, at in zip(range(first, last), slots.offsets[w][first:last].tolist()):
            block[row, r:r + n] = np.ndarray((n,), block.dtype, buffer=payloads, offset=at,
                                             strides=(size,))
    slots.rows[slot] = r + n


def _field(buf: np.ndarray, starts: np.ndarray, at: int, dtype) -> np.ndarray:
    """The values of ``dtype`` at ``buf[starts + at]``."""
    return _view(buf, at, np.dtype(dtype))[starts]


def _view(buf: np.ndarray, at: int, dtype: np.dtype) -> np.ndarray:
    """``buf`` from byte ``at`` as values of ``dtype`` starting at every byte (a stride of
    one: indexing it gathers unaligned values, which numpy reads fine)."""
    return np.ndarray((buf.size - at - dtype.itemsize + 1,), dtype, buffer=buf, offset=at,
                      strides=(1,))
