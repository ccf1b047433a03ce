"""A local study prints only what the user needs: no Dask log lines, no worker tracebacks.

Dask logs at WARNING level what is routine for a study on a loaded machine (an event loop busy
in an FMU call, a worker closed while it runs, data dropped at shutdown), and Ctrl-C
reaches every worker process of the terminal's process group, each of which prints its own
KeyboardInterrupt traceback.  So the submitting process and every worker keep Dask's log to
errors, the workers leave Ctrl-C to the submitting process (which cancels the runs and closes
the cluster), and shutting the cluster down logs nothing.
"""
import contextlib
import logging
import signal

LOGGER = "distributed"
#: the worker-process hook (Dask's preload mechanism calls `dask_setup` in each worker)
WORKER_PRELOAD = __name__


@contextlib.contextmanager
def workers_spawned_deaf_to_ctrl_c():
    """Around starting a local cluster: the worker processes start with SIGINT ignored (an
    ignored signal stays ignored in a child, and Python keeps it so), so a Ctrl-C while they
    import finds them deaf too.  The submitting process takes Ctrl-C again once they run."""
    try:
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    except ValueError:               # not the main thread: nothing to change
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def dask_setup(worker):
    """Preload hook: runs in each local worker process as it starts (also one restarted after
    a worker died, which was spawned with the submitting process's Ctrl-C handler)."""
    with contextlib.suppress(ValueError):       # not the main thread: keep the default
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    logging.getLogger(LOGGER).setLevel(logging.ERROR)


#: what the scheduler logs as an error when a study goes as it should: a run that crashed its
#: workers (the study records it, with its reason, studies/losses.py)
ROUTINE = ("marked as failed because",)


def _routine(record):
    """False for the errors a study makes routinely (ROUTINE)."""
    message = record.getMessage()
    return not any(text in message for text in ROUTINE)


def errors_only():
    """Dask's log in this process: errors only, and not the routine ones."""
    logging.getLogger(LOGGER).setLevel(logging.ERROR)
    scheduler = logging.getLogger(LOGGER + ".scheduler")
    if _routine not in scheduler.filters:
        scheduler.addFilter(_routine)


def silence():
    """Nothing more from Dask's log in this process: after the scheduler was lost, the client's
    attempts to reconnect end in logged tracebacks whenever the client is closed.  Dask's
    configuration gives some of its loggers their own level ('distributed.client'), which a
    record of theirs meets before it reaches the handler above: each is silenced."""
    names = [n for n in logging.root.manager.loggerDict if n.split(".")[0] == LOGGER]
    for name in [LOGGER, *names]:
        logging.getLogger(name).setLevel(logging.CRITICAL + 1)


@contextlib.contextmanager
def silent():
    """Nothing from Dask's log while closing a cluster (lost data, closing workers)."""
    log = logging.getLogger(LOGGER)
    level = log.level
    log.setLevel(logging.CRITICAL + 1)
    try:
        yield
    finally:
        log.setLevel(level)
