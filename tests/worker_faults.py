"""Faults put into the worker processes of a test's Dask cluster (a worker plugin, pickled by
reference: the workers need this folder on their PYTHONPATH).

CrashRun makes one run crash its worker process, as an FMU that segfaults would: a real
SIGSEGV (a read through a null pointer) shortly after the run's task starts executing, every
time it does, and a line in `log` per crash (the worker's pid), so a test can count them.
"""
import ctypes
import os
import threading

from distributed.diagnostics.plugin import WorkerPlugin


class CrashRun(WorkerPlugin):
    name = "crash-run"

    def __init__(self, run_key, log, after=0.1):
        self.run_key, self.log, self.after = run_key, str(log), after

    def transition(self, key, start, finish, **kwargs):
        if finish == "executing" and str(key).endswith("-" + self.run_key):
            threading.Timer(self.after, self._crash).start()

    def _crash(self):
        with open(self.log, "a") as f:
            f.write(f"{os.getpid()}\n")
        ctypes.string_at(0)           # SIGSEGV
