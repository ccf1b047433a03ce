"""What the cluster's losses do to a study's runs: a run is stored only when it ran.

A run's task ends in one of four ways:

* it returned (worker.simulate's outcome: ok, or failed with the run's own one-line reason), or
  raised inside the run: that is stored;
* Dask gave up on it (KilledWorker: workers died while it was assigned to them, once more than
  the scheduler's allowed-failures).  Dask counts every task assigned to a dying worker, also
  one only queued there, so each run's task says when it starts executing (an event on
  RUN_EVENTS, tallied here): a run that was executing on as many dying workers as Dask
  allows is the cause, and is stored failed, "its worker process died N times while running
  it"; any other run is submitted again, as are runs cancelled while the scheduler is up (the
  data they needed was lost);
* cancelled, or its result lost with a connection, while the scheduler is gone (the client
  lost its connection): the study stops
  with ClusterLost, resumable (exit 75), storing nothing for the runs that did not finish;
* submitted MAX_SUBMITS times without an outcome: left unstored, and the study ends with
  ClusterLost.
"""
import math
from collections import Counter

from antenna_servo.orchestrator.guard import HANG_GRACE_S

#: the Dask event topic on which each run's task reports that it started, or hung
RUN_EVENTS = "antenna-servo-study-run"
#: exit code of a study stopped by the loss of its cluster (sysexits' EX_TEMPFAIL: try again)
EXIT_CLUSTER_LOST = 75
#: submissions of one run that ended neither in an outcome nor as the run's own crash
MAX_SUBMITS = 4


class ClusterLost(Exception):
    """The scheduler was lost, or runs could not be run on the cluster: nothing of theirs is
    stored, and the same command resumes."""

    exit_code = EXIT_CLUSTER_LOST


def not_the_runs(exc):
    """True if `exc`, raised by a run's future, is the cluster's: a cancellation or a
    connection that closed.  (worker.simulate returns every error of a run as its outcome, so
    what a future raises otherwise is a run's own only when it escapes that: SystemExit.)"""
    import asyncio
    import concurrent.futures
    return isinstance(exc, (asyncio.CancelledError, concurrent.futures.CancelledError, OSError))


def reason(exc):
    """Why the cluster lost a run, as Dask tells it ('already forgotten', ...)."""
    return getattr(exc, "reason", None) or type(exc).__name__


class RunEvents:
    """The start and hang events of the runs' tasks, tallied per run key as they arrive (the
    scheduler sends a task's events before it reports the task erred)."""

    def __init__(self, client):
        self.client = client
        self.starts = Counter()
        self.worker = {}             # run key -> host:pid of the worker it last started on
        self.hung = {}
        client.subscribe_topic(RUN_EVENTS, self._on)

    def _on(self, event):
        _, msg = event
        run = str(msg.get("key", "")).rsplit("-", 1)[-1]
        if msg.get("event") == "started":
            self.starts[run] += 1
            self.worker[run] = msg.get("process", "")     # (Dask sets "worker" itself)
        elif msg.get("event") == "hung":
            self.hung[run] = msg

    def close(self):
        try:
            self.client.unsubscribe_topic(RUN_EVENTS)
        except Exception:            # the scheduler is gone: nothing to unsubscribe from
            pass


def killed_outcome(run_key, exc, events, timeout):
    """The stored outcome of a run Dask reported as KilledWorker, or None when the run was not
    the cause (it did not execute on as many of the dead workers as Dask allows)."""
    deaths = events.starts[run_key]
    if deaths <= exc.allowed_failures:
        return None
    worker = events.worker.get(run_key) or getattr(exc.last_worker, "address", "") or ""
    times = f"{deaths} time{'s' if deaths != 1 else ''}"
    hung = events.hung.get(run_key)
    if hung is not None:
        call = f" in {hung['call']}" if hung.get("call") else ""
        message = (f"the run hung{call} {HANG_GRACE_S:g} s past its wall-clock limit of "
                   f"{hung.get('timeout', timeout):g} s (study.timeout); its worker process was "
                   f"ended {times}")
    else:
        message = (f"its worker process died {times} while running it (an FMU crash, out of "
                   f"memory, or an FMU call stuck {HANG_GRACE_S:g} s past the run's wall-clock "
                   f"limit of {timeout:g} s)")
    return {"status": "failed", "message": message, "wall_time": math.nan, "worker": worker}
