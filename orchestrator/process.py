"""Leaving a process that has run pythonfmu FMUs.

pythonfmu's binaries keep interpreter state in static C++ objects whose destructors run after
Python has finalized; at normal interpreter exit that occasionally corrupts the heap ("corrupted
double-linked list") after all the work is done and reported, turning a good run into a crash
and a non-zero exit code.  Programs that loaded FMUs therefore flush their output and leave with
os._exit, which skips those destructors (files written with `with` blocks are already closed).
"""
import os
import sys


def exit_now(code):
    """Flush stdout/stderr and end the process with `code`, skipping native destructors."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except Exception:
            pass
    os._exit(int(code or 0))
