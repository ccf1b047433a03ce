"""Observers of a run: CSV recorder and row buffer (the progress bar: progress.py; the oscillation
measure: limit_cycle.py; the servo's limit-cycle summary: antenna_servo.servo.summary).

The CSV has a header `time [s],<component>.<variable> [<unit>],...` (values in
each variable's FMU unit; no brackets for a variable without one) and is flushed after every row, so a run
that dies leaves a readable file with everything recorded up to then (as
`<file>.partial` if the process was killed; see outputs.py).
"""

import numpy as np

from .outputs import PartialFile, check_path


class CsvRecorder:
    """Streams rows to a CSV file as they are recorded."""

    def __init__(self, path, columns, units=None):
        self.path = check_path(path, "--csv")
        self._out = PartialFile(self.path, "--csv")
        self._f = self._out.file
        units = units or {}
        header = ["time [s]"] + [f"{c} [{units[c]}]" if units.get(c) else c for c in columns]
        self._f.write(",".join(header) + "\n")
        self._f.flush()
        self.rows = 0

    def write(self, t, row):
        self._f.write(",".join([repr(t), *map(repr, row)]) + "\n")
        self._f.flush()
        self.rows += 1

    def close(self):
        self._out.close()


class RowBuffer:
    """The recorded rows a Result keeps in memory: all of them, or the last `capacity` (a
    ring).  Storage grows a block of rows at a time, so memory follows what was recorded,
    not what the run might record."""

    BLOCK = 4096

    def __init__(self, n_columns, capacity=None):
        self.n_columns, self.capacity = n_columns, capacity
        self.blocks, self.times = [], []
        self.count = 0

    def append(self, t, row):
        i = self.count if self.capacity is None else self.count % self.capacity
        b, j = divmod(i, self.BLOCK)
        if b == len(self.blocks):
            size = self.BLOCK if self.capacity is None else min(self.BLOCK, self.capacity - b * self.BLOCK)
            self.blocks.append(np.empty((size, self.n_columns)))
            self.times.append(np.empty(size))
        self.blocks[b][j] = row
        self.times[b][j] = t
        self.count += 1

    def arrays(self):
        """(time, data) of the kept rows, oldest first."""
        if not self.blocks:
            return np.empty(0), np.empty((0, self.n_columns))
        times, data = np.concatenate(self.times), np.concatenate(self.blocks)
        n = min(self.count, len(times))
        if self.capacity is not None and self.count > self.capacity:
            order = np.arange(self.count - self.capacity, self.count) % self.capacity
            return times[order], data[order]
        return times[:n], data[:n]


