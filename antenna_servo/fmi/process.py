"""Leaving a process at once, when a thread is stuck in an FMU call that never returns.

A normal exit would wait for that thread; os._exit ends the process with `code` after flushing
stdout/stderr (files written with `with` blocks are already closed).  Programs that finish
normally leave with sys.exit: the FMUs' native layer makes interpreter exit safe.
"""
import os
import sys


def exit_now(code):
    """Flush stdout/stderr and end the process with `code` immediately."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except Exception:
            pass
    os._exit(int(code or 0))
