"""A study's stop request (Ctrl-C, SIGTERM, SIGHUP).

Raised as KeyboardInterrupt from the signal handler, such a request can land anywhere: in a
callback that swallows it (Dask's garbage-collection diagnosis runs in the submitting process,
beside the scheduler), or half-way through an import.  So while the study waits for its runs
(`polling`), the handler only sets a flag, which the wait looks at every POLL_S; before and
after, it raises as Python's own handler does."""
import contextlib
import threading
import time

from ..orchestrator.guard import take_signals

POLL_S = 0.05

_requested = threading.Event()
_polling = threading.Event()


def _handler(signum, frame):
    _requested.set()
    if not _polling.is_set():
        raise KeyboardInterrupt


def install():
    """Take Ctrl-C, SIGTERM and SIGHUP in this process (main thread only)."""
    _requested.clear()
    take_signals(_handler)


def check():
    """Raise KeyboardInterrupt if a stop was asked for."""
    if _requested.is_set():
        raise KeyboardInterrupt


@contextlib.contextmanager
def polling():
    """While inside, a stop request is only noted (finished() raises it)."""
    _polling.set()
    try:
        yield
    finally:
        _polling.clear()


def finished(queue):
    """The futures of a distributed.as_completed as they finish, looking for a stop request
    every POLL_S; futures added to the queue meanwhile are waited for too."""
    with polling():
        while not queue.is_empty():
            batch = queue.next_batch(block=False)
            if not batch:
                check()
                time.sleep(POLL_S)
                continue
            for fut in batch:
                check()
                yield fut
    check()
