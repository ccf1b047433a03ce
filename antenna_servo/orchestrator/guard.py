"""Stopping a run on request: Ctrl-C, SIGTERM, SIGHUP and a wall-clock limit.

A signal does not raise inside whatever code is running (that would be an FMU's Python code
for pythonfmu blocks, which would then report an error of its own and be blamed for it): the
handler only records the request, and the engine looks at it between chunks of ticks
(`RunGuard.check`), then stops cleanly, keeping everything recorded.  A second Ctrl-C raises
KeyboardInterrupt at once.  If the run is still inside one FMU call `HANG_GRACE_S` after its
wall-clock limit (an FMU that never returns), `on_hang` is called from the timer thread; the
command line uses it to report the timeout and end the process.
"""
import re
import signal
import sys
import threading
import time

from .errors import InterruptedRun, RunTimeoutError

HANG_GRACE_S = 10.0
#: the signals that stop a run as Ctrl-C does (a closed terminal sends SIGHUP)
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def take_signals(handler, signals=STOP_SIGNALS):
    """Install `handler` for `signals` (from the main thread only; elsewhere nothing) and
    return {signal: previous handler} for give_back_signals."""
    old = {}
    if threading.current_thread() is threading.main_thread():
        for sig in signals:
            try:
                old[sig] = signal.signal(sig, handler)
            except (ValueError, OSError):
                pass
    return old


def give_back_signals(old):
    for sig, handler in old.items():
        signal.signal(sig, handler)
    old.clear()


_CALLS = {"DS": "fmi2DoStep", "GR": "fmi2GetReal", "SR": "fmi2SetReal"}
_CALL_IN_LINE = re.compile(r"\b(DS|GR|SR)(\d+)\(")


def call_in_line(line, names):
    """'valve in fmi2DoStep' for a line of the Engine's generated schedule that makes an FMU
    call (names: the Engine's component names, by index), else None."""
    m = _CALL_IN_LINE.search(line)
    return f"{names[int(m.group(2))]} in {_CALLS[m.group(1)]}" if m else None


def hung_call(thread_id):
    """'valve in fmi2DoStep': the FMU call thread `thread_id` is inside, read from its stack (the
    Engine's generated schedule, or an fmi.instance.Instance method), else None."""
    frame = sys._current_frames().get(thread_id)
    while frame is not None:
        owner = frame.f_locals.get("self")
        native = getattr(owner, "fmu_call", None)       # the C loop (native_loop.py)
        if callable(native) and native():
            return native()
        sources = frame.f_globals.get("SOURCES")
        lines = sources.get(frame.f_code.co_filename) if isinstance(sources, dict) else None
        if lines and 0 < frame.f_lineno <= len(lines):
            where = call_in_line(lines[frame.f_lineno - 1], frame.f_globals["NAMES"])
            if where:
                return where
        owner = frame.f_locals.get("self") if frame.f_code.co_filename.endswith("instance.py") else None
        if owner is not None and hasattr(owner, "info") and hasattr(owner, "name"):
            what = frame.f_locals.get("what")
            return f"{owner.name}" + (f" in {what}" if isinstance(what, str) else
                                      f" in {frame.f_code.co_name}")
        frame = frame.f_back
    return None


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
        self.thread_id = threading.get_ident()    # the thread that makes the FMU calls

    def hung_call(self):
        """The stuck FMU call of the run ('valve in fmi2DoStep'), where it can be told."""
        return hung_call(self.thread_id)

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
        self._old = take_signals(self._signal)
        if self.timeout is not None:
            self._timer = threading.Thread(target=self._watch, name="run-timeout", daemon=True)
            self._timer.start()
        return self

    def __exit__(self, *exc):
        self.done.set()
        give_back_signals(self._old)
        return False

    def check(self, t):
        """Raise InterruptedRun or RunTimeoutError if a stop was requested (t: sim time, s)."""
        if self.reason is None:
            return
        if self.reason == "timeout":
            raise RunTimeoutError(f"wall-clock limit of {self.timeout:g} s reached at "
                                  f"t={t:.6g} s (--timeout)")
        raise InterruptedRun(f"interrupted at t={t:.6g} s")
