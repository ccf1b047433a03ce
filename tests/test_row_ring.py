"""The supervised run's row ring (orchestrator/row_ring.py) between two real processes: every
row arrives once and in order when the writer outruns the reader (it waits, never overwrites),
and the rows written before the writer dies stay readable."""
import os
import signal
import time

import numpy as np

from antenna_servo.orchestrator.observers import RowBuffer
from antenna_servo.orchestrator.row_ring import RingReader, RingWriter, new_ring

WIDE = 100_000              # columns: the 4 MiB ring holds 5 such rows


def _write(ring, n_rows, n_columns, bell_w, die=False):
    pid = os.fork()
    if pid == 0:
        try:
            w = RingWriter(ring, lambda: os.write(bell_w, b"W"))
            w.begin(n_columns)
            for k in range(n_rows):
                w.row(k, k * 0.01, [float(k)] * n_columns)
            if die:
                os.kill(os.getpid(), signal.SIGKILL)
        finally:
            os._exit(0)
    return pid


def _read_all(reader, pid, buffer):
    ended = False
    while True:
        block = reader.read()
        if block is not None:
            buffer.row_block(*block)
        elif ended:
            return
        if not ended and os.waitpid(pid, os.WNOHANG)[0]:
            ended = True
        time.sleep(0.002)


def test_a_writer_faster_than_its_reader_waits_and_loses_no_row():
    ring = new_ring()
    bell_r, bell_w = os.pipe()
    reader = RingReader(ring)
    reader.begin(WIDE)
    assert reader.slots == 5
    pid = _write(ring, 23, WIDE, bell_w)
    time.sleep(0.3)                             # the writer fills the ring and waits
    assert reader.counts[0] == 5
    assert os.read(bell_r, 10) == b"W"          # it rang at half full
    buffer = RowBuffer(WIDE)
    _read_all(reader, pid, buffer)
    t, data = buffer.arrays()
    assert np.array_equal(t, np.arange(23) * 0.01)
    assert np.array_equal(data[:, 0], np.arange(23.0)) and np.all(data == data[:, :1])
    reader.close()
    ring.close()


def test_rows_written_before_the_writer_dies_are_read_after_it():
    ring = new_ring()
    bell_r, bell_w = os.pipe()
    reader = RingReader(ring)
    reader.begin(3)
    pid = _write(ring, 1000, 3, bell_w, die=True)
    status = os.waitpid(pid, 0)[1]               # killed before anything was read
    assert os.WIFSIGNALED(status) and os.WTERMSIG(status) == signal.SIGKILL
    k, t, values = reader.read()
    assert np.array_equal(k, np.arange(1000)) and values.shape == (1000, 3)
    assert reader.read() is None
    reader.close()
    ring.close()
