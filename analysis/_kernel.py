"""The numba kernel of :mod:`valvebench.analysis.archive`: it walks the records of a decompressed chunk
(:mod:`._mcap`) and copies the fields of every fixed-size payload into column blocks
(:class:`._slots.Slots`), stopping for what Python handles. Kept apart so that what does not
need it loads no numba: the records layer (``peek_metadata``, ``valvebench recover``), and
the reader of chunks whose message indexes describe them (:mod:`._gather`); the kernel reads
the rest (chunks without indexes, damaged ones, un-chunked messages).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from valvebench.daq.wire.cdr import padded_length, padding_options

STOP_END, STOP_RECORD, STOP_FULL = 0, 1, 2


@njit(cache=True, nogil=True)
def le(buf, p, width):
    """The little-endian integer of ``width`` bytes at ``buf[p]``, as int64 (bits kept)."""
    v = np.int64(0)
    for k in range(width - 1, -1, -1):
        v = (v << 8) | np.int64(buf[p + k])
    return v


padded_length_nb = njit(cache=True, nogil=True)(padded_length)
padding_options_nb = njit(cache=True, nogil=True)(padding_options)


@njit(cache=True, nogil=True)
def payload_fits(buf, s, n, size):
    """Whether the ``n``-byte payload at ``buf[s]`` is one of ``size`` bytes, as it is or
    zero-padded to a multiple of 4 (:meth:`valvebench.daq.wire.cdr.Codec.decode`'s rule)."""
    if n == size:
        return True
    if not padded_length_nb(n, size):
        return False
    for k in range(size, n):
        if buf[s + k] != 0:
            return False
    return True


@njit(cache=True, nogil=True)
def walk(buf, pos, header, slot_of, sizes, versions, rows, bad,
         b8, s8, o8, b4, s4, o4, b2, s2, o2, b1, s1, o1):
    """Walk the records of ``buf`` from ``pos``, copying every message of a channel with a
    slot (``slot_of[channel id]`` ≥ 0) into the blocks: for width N, block rows
    ``sN[slot, 0]``…``sN[slot, 1]`` get the N-byte fields at payload offsets ``oN[row]``, in
    column ``rows[slot]``. A payload whose CDR representation (``header``: its two bytes),
    encapsulation options (a padding count only) or version byte differs counts in
    ``bad[slot, 1]`` (checked first: another version has another size too), one of the right
    version but the wrong size (zero padding to a multiple of 4 bytes allowed) in
    ``bad[slot, 0]``. Message indexes are skipped.

    Returns (stop, pos, slot): STOP_END at the end of the records (``pos`` < size if the
    tail does not parse), STOP_RECORD at a record for Python (not a message, or a message
    of an IN_PYTHON channel), STOP_FULL when ``slot`` has no room left.
    """
    n = buf.size
    capacity = b8.shape[1]
    while pos + 9 <= n:
        length = le(buf, pos + 1, 8)
        if length < 0 or length > n - pos - 9:
            return 0, pos, -1
        op = buf[pos]
        if op == 5:
            if length < 22:
                return 1, pos, -1
            slot = slot_of[np.int64(buf[pos + 9]) | (np.int64(buf[pos + 10]) << 8)]
            if slot == -2:
                return 1, pos, -1
            if slot >= 0:
                s = pos + 31
                size = length - 22
                if size >= 5 and (le(buf, s, 2) != header
                                  or not padding_options_nb(buf[s + 2], buf[s + 3])
                                  or buf[s + 4] != versions[slot]):
                    bad[slot, 1] += 1
                elif not payload_fits(buf, s, size, sizes[slot]):
                    bad[slot, 0] += 1
                else:
                    r = rows[slot]
                    if r >= capacity:
                        return 2, pos, slot
                    for k in range(s8[slot, 0], s8[slot, 1]):
                        b8[k, r] = le(buf, s + o8[k], 8)
                    for k in range(s4[slot, 0], s4[slot, 1]):
                        b4[k, r] = le(buf, s + o4[k], 4)
                    for k in range(s2[slot, 0], s2[slot, 1]):
                        b2[k, r] = le(buf, s + o2[k], 2)
                    for k in range(s1[slot, 0], s1[slot, 1]):
                        b1[k, r] = buf[s + o1[k]]
                    rows[slot] = r + 1
        elif op != 7:
            return 1, pos, -1
        pos += 9 + length
    return 0, pos, -1
