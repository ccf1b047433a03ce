"""The rows of a supervised run, from the FMUs' child process to the supervisor, through a
ring of doubles in an anonymous shared mapping made before the fork.

The child (RingWriter, a row sink) writes each recorded row (k, t, values) into the next
slot and then the count of rows written; the supervisor (RingReader) reads the rows between
its own count and that one, in blocks, when it wakes (every POLL_S, or at a message), and
then writes its count.  No syscall and no pickle per row, and the supervisor does not wake
per row.  The child never overwrites a row not yet read: at half full it rings the
supervisor (`bell`), when full it waits.  The mapping outlives the child, so after a crash
the supervisor still reads every row written before it (x86-64 keeps the stores in order:
the count is written after the row).
"""
import struct
import time

import numpy as np

from .errors import LimitError
from .observers import Observer

#: bytes of the ring: the two counts, then the rows
RING_BYTES = 4 << 20
_HEAD = 16                               # written count (child), read count (parent): int64
_FULL_WAIT_S = 0.0005


def new_ring():
    import mmap
    return mmap.mmap(-1, RING_BYTES)      # MAP_SHARED | MAP_ANONYMOUS


def _slots(width):
    slots = (RING_BYTES - _HEAD) // (8 * width)
    if slots < 1:
        raise LimitError(f"a row of {width - 2} columns does not fit the supervised run's "
                         f"ring of {RING_BYTES >> 20} MiB")
    return slots


class RingWriter(Observer):
    """The child's row sink.  bell(): asks the supervisor to read now."""

    def __init__(self, ring, bell):
        self.ring, self.bell = ring, bell
        self.counts = memoryview(ring)[:_HEAD].cast("q")
        self.n, self.rung = 0, False

    def begin(self, n_columns):
        width = n_columns + 2
        self.slots = _slots(width)
        self.pack = struct.Struct(f"={width}d").pack_into
        self.size = 8 * width

    def native_ring(self):
        """(address of the first slot, address of the counts, slots): where the C loop
        writes the rows itself (native_loop.py), in this layout."""
        import ctypes
        if not hasattr(self, "_address"):
            self._address = ctypes.addressof(ctypes.c_char.from_buffer(self.ring))
        return self._address + _HEAD, self._address, self.slots

    def native_written(self):
        """After the C loop wrote rows: take its count, ring at half full, wait while full."""
        n, counts = self.counts[0], self.counts
        self.n = n
        if n - counts[1] >= self.slots // 2 + 1:
            if not self.rung:
                self.rung = True
                self.bell()
            while n - counts[1] >= self.slots // 2 + 1:
                time.sleep(_FULL_WAIT_S)
        self.rung = False

    def row(self, k, t, values):
        n, counts = self.n, self.counts
        if n - counts[1] >= self.slots // 2 + 1:
            if not self.rung:
                self.rung = True
                self.bell()
            while n - counts[1] >= self.slots:
                time.sleep(_FULL_WAIT_S)
        else:
            self.rung = False
        self.pack(self.ring, _HEAD + (n % self.slots) * self.size, k, t, *values)
        self.n = counts[0] = n + 1


class RingReader:
    """The supervisor's side: read() -> (k, t, values) arrays of the rows not yet read."""

    def __init__(self, ring):
        self.counts = memoryview(ring)[:_HEAD].cast("q")
        self.ring = ring
        self.data = None

    def begin(self, n_columns):
        width = n_columns + 2
        self.slots = _slots(width)
        self.data = np.frombuffer(self.ring, np.float64, self.slots * width,
                                  _HEAD).reshape(self.slots, width)

    def read(self):
        """(k int array, t array, values 2-D array) copied out of the ring; None if none."""
        if self.data is None:
            return None
        done, written = self.counts[1], self.counts[0]
        if written == done:
            return None
        i, j = done % self.slots, written % self.slots
        if i < j:
            block = self.data[i:j].copy()
        else:
            block = np.concatenate((self.data[i:], self.data[:j]))
        self.counts[1] = written
        return block[:, 0].astype(np.int64), block[:, 1], block[:, 2:]

    def close(self):
        self.data = None
        self.counts.release()
