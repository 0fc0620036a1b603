"""Column storage of the reader (:mod:`._reader`): the blocks that the numba kernel
(:mod:`._kernel`) and the index-driven copy (:mod:`._gather`) fill, one row per field."""

from __future__ import annotations

from typing import Any

import numpy as np

SKIP, IN_PYTHON = -1, -2  # slot_of[channel id] for channels not copied into a slot


BLOCK = {8: np.int64, 4: np.int32, 2: np.int16, 1: np.uint8}


def _unaliased(capacity: int) -> int:
    """``capacity`` rounded up so that a block's rows are not a power of two of bytes apart:
    a message's fields are written to every row at once, and rows 2^k bytes apart share
    cache sets (a 2^17 capacity made the kernel 1.5 times slower)."""
    return (capacity // 1024 + 1) * 1024 + 136


class Slots:
    """Column storage of the fixed-size channels (``n`` slots): one integer block per field
    width (rows: the fields of every slot, columns: messages; pandas' own layout), all with
    one capacity, grown by doubling; plain arrays, so that calling :func:`walk` is cheap."""

    def __init__(self, n: int):
        self.dtypes: list[np.dtype | None] = [None] * n
        self.fields: list[dict[int, list[str]]] = [{w: [] for w in BLOCK} for _ in range(n)]
        self.blocks = {w: np.empty((0, 0), t) for w, t in BLOCK.items()}
        self.spans = {w: np.zeros((n, 2), np.int64) for w in BLOCK}
        self.offsets = {w: np.empty(0, np.int64) for w in BLOCK}
        self.sizes = np.zeros(n, np.int64)
        self.versions = np.zeros(n, np.int64)
        self.rows = np.zeros(n, np.int64)
        self.bad = np.zeros((n, 2), np.int64)

    @property
    def capacity(self) -> int:
        return self.blocks[8].shape[1]

    def setup(self, slot: int, dtype: np.dtype, fields: list[str], version: int,
              capacity: int) -> None:
        """Slot ``slot`` holds ``fields`` of payloads laid out as ``dtype`` (once)."""
        if self.dtypes[slot] is not None:
            return
        layout = dtype.fields
        if layout is None:
            raise TypeError(f"slot {slot}: a structured dtype expected, got {dtype}")
        self.dtypes[slot] = dtype
        self.sizes[slot], self.versions[slot] = dtype.itemsize, version
        capacity = max(_unaliased(capacity), self.capacity)
        used = int(self.rows.max())  # copy only what was written: fresh pages stay untouched
        for w in BLOCK:
            names = [f for f in fields if dtype[f].itemsize == w]
            old = self.blocks[w]
            new = np.empty((old.shape[0] + len(names), capacity), BLOCK[w])
            new[:old.shape[0], :used] = old[:, :used]
            self.blocks[w] = new
            self.spans[w][slot] = old.shape[0], new.shape[0]
            self.offsets[w] = np.r_[self.offsets[w],
                                    [layout[f][1] for f in names]].astype(np.int64)
            self.fields[slot][w] = names

    def grow(self, capacity: int | None = None) -> None:
        n = int(self.rows.max())
        capacity = _unaliased(capacity or max(2 * self.capacity, 1 << 16))
        for w, old in self.blocks.items():
            new = np.empty((old.shape[0], capacity), old.dtype)
            new[:, :n] = old[:, :n]
            self.blocks[w] = new

    def args(self) -> tuple:
        """``sizes, versions, rows, bad, b8, s8, o8, …, b1, s1, o1`` for :func:`walk`."""
        out: list[Any] = [self.sizes, self.versions, self.rows, self.bad]
        for w in BLOCK:
            out += [self.blocks[w], self.spans[w], self.offsets[w]]
        return tuple(out)

    def arrays(self, slot: int, copy: bool = False) -> dict[str, np.ndarray]:
        """Field -> 1-D array (a view of its block row, or with ``copy`` a copy: the blocks
        are then kept for the next rows), uint64 as int64 when it fits."""
        most = int(self.rows.max())
        if not copy and self.capacity > most + most // 4 + 1024:
            self.grow(most)  # do not keep a doubled block alive
        dtype = self.dtypes[slot]
        if dtype is None or dtype.names is None:
            raise ValueError(f"slot {slot} holds no records: not set up")
        n, out = int(self.rows[slot]), {}
        for w, names in self.fields[slot].items():
            for i, name in enumerate(names, start=int(self.spans[w][slot, 0])):
                col = self.blocks[w][i, :n].view(dtype[name])
                col = col.copy() if copy else col
                if col.dtype == np.uint64 and (col.size == 0 or col.max() < 2 ** 63):
                    col = col.view(np.int64)
                out[name] = col
        return {f: out[f] for f in dtype.names if f in out}
