"""Stopping a run on request: Ctrl-C, SIGTERM and a wall-clock limit.

A signal does not raise inside whatever code is running (that would be an FMU's Python code
for pythonfmu blocks, which would then report an error of its own and be blamed for it): the
handler only records the request, and the engine looks at it between chunks of ticks
(`RunGuard.check`), then stops cleanly, keeping everything recorded.  A second Ctrl-C raises
KeyboardInterrupt at once.  If the run is still inside one FMU call `HANG_GRACE_S` after its
wall-clock limit (an FMU that never returns), `on_hang` is called from the timer thread; the
command line uses it to report the timeout and end the process.
"""
import signal
import threading
import time

from .errors import InterruptedRun, RunTimeoutError

HANG_GRACE_S = 10.0


class RunGuard:
    """Context manager around one run; `check(t)` raises when a stop was requested."""

    def __init__(self, timeout=None, on_hang=None):
        self.timeout = timeout
        self.on_hang = on_hang
        self.reason = None
        self.done = threading.Event()
        self._old = {}
        self._timer = None
        self.started = time.monotonic()

    def _signal(self, signum, frame):
        if self.reason == "interrupted" and signum == signal.SIGINT:
            raise KeyboardInterrupt
        self.reason = "interrupted"

    def _watch(self):
        if self.done.wait(self.timeout):
            return
        self.reason = self.reason or "timeout"
        if self.on_hang is not None and not self.done.wait(HANG_GRACE_S):
            self.on_hang(self)

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                try:
                    self._old[sig] = signal.signal(sig, self._signal)
                except (ValueError, OSError):
                    pass
        if self.timeout is not None:
            self._timer = threading.Thread(target=self._watch, name="run-timeout", daemon=True)
            self._timer.start()
        return self

    def __exit__(self, *exc):
        self.done.set()
        for sig, old in self._old.items():
            signal.signal(sig, old)
        self._old.clear()
        return False

    def check(self, t):
        """Raise InterruptedRun or RunTimeoutError if a stop was requested (t: sim time, s)."""
        if self.reason is None:
            return
        if self.reason == "timeout":
            raise RunTimeoutError(f"wall-clock limit of {self.timeout:g} s reached at "
                                  f"t={t:.6g} s (--timeout)")
        raise InterruptedRun(f"interrupted at t={t:.6g} s")
