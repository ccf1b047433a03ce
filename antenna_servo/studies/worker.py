"""The per-run task: simulate one run of a study in the worker process that executes it.

A task receives the system package itself (the .ssp file's bytes, the result of one
task of the study that Dask computes again if every worker holding it dies) rather than a
path, so it runs on any machine of a cluster.
Each worker unpacks the package once into the archive cache (fmi/archive.py),
in a folder named by the bytes' SHA-256 that all processes of the machine share, so a
killed worker leaves nothing behind in the temporary directory.  Each worker instantiates
the FMUs once (POOL, orchestrator.supervisor.InstancePool); every run is supervised and its
child process initializes a copy-on-write copy of them with the run's parameters, so runs
start from the same pristine instances and give the same bits as with fresh ones.
`ANTENNA_SERVO_STUDY_REUSE=0` in a worker's environment makes it load the package and
instantiate the FMUs for every run instead, and `ANTENNA_SERVO_LOOP=python` runs the ticks in
the generated Python (the benchmark's "before"; the results are the same).
"""
import hashlib
import math
import os
import socket
import time
import traceback
from pathlib import Path

_PACKAGES = {}          # sha256 -> unpacked package folder in this process
_SYSTEMS = {}           # (sha256, parameter set, fixed values) -> the loaded System
POOL = None             # this worker's instances (InstancePool), made at its first run


def package_path(data, digest=None):
    """Folder holding the unpacked package `data` (the archive cache's, shared by processes)."""
    from antenna_servo.fmi.archive import extract_bytes
    digest = digest or hashlib.sha256(data).hexdigest()
    path = _PACKAGES.get(digest)
    if path is not None and path.is_dir():
        return path
    path = extract_bytes(data, digest)
    _PACKAGES[digest] = path
    return path


def _leave_hung_worker(guard):
    """A run stuck in one FMU call past its timeout: end this worker process, which Dask
    reports as a KilledWorker and the study records as a failed run."""
    os._exit(70)


def _in_task():
    """(worker, task key) of the Dask task this thread runs, or None outside one."""
    try:
        from distributed import get_worker
        from distributed.worker import thread_state
        return get_worker(), str(thread_state.key)
    except (ImportError, AttributeError, ValueError):
        return None


def _tell(task, event, **fields):
    """Send one of the run's events (studies.losses.RUN_EVENTS) to the scheduler."""
    from .losses import RUN_EVENTS
    worker, key = task
    worker.log_event(RUN_EVENTS, dict(fields, key=key, event=event))


def run_task(package, experiment, values, figures, digest=None):
    """A study's task: say that the run starts executing (so the study tells a run that
    crashes its worker from one only queued there), simulate it, and if it hangs, say so
    before ending the worker process."""
    task = _in_task()
    if task is None:
        return simulate(package, experiment, values, figures, digest)
    _tell(task, "started", process=f"{socket.gethostname()}:{os.getpid()}")

    def leave(guard):
        _tell(task, "hung", call=guard.hung_call() or "", timeout=guard.timeout)
        time.sleep(0.5)          # the worker's batched stream sends every few ms
        _leave_hung_worker(guard)
    return simulate(package, experiment, values, figures, digest, on_hang=leave)


def one_line(exc):
    """A one-line description of an exception: its type and first message line."""
    text = str(exc).strip().splitlines()
    text = text[0] if text else ""
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _reuse():
    return os.environ.get("ANTENNA_SERVO_STUDY_REUSE", "1") != "0"


def pool():
    """This process's instance pool for supervised runs (None: ANTENNA_SERVO_STUDY_REUSE=0)."""
    global POOL
    if not _reuse():
        return None
    if POOL is None:
        from antenna_servo.orchestrator.supervisor import InstancePool
        POOL = InstancePool()
    return POOL


def run_system(package, experiment, values, digest=None):
    """The System of one run: `values` over the experiment's fixed parameters, on the package
    and parameter set loaded once per process (System.with_parameters)."""
    from antenna_servo.servo import system as servo_system
    digest = digest or hashlib.sha256(package).hexdigest()
    fixed = dict(experiment.get("fixed") or {})
    key = (digest, experiment.get("parameter_set"), repr(sorted(fixed.items())))
    base = _SYSTEMS.get(key) if _reuse() else None
    if base is None:
        base = _SYSTEMS[key] = servo_system.load(package_path(package, digest),
                                                 parameter_set=experiment.get("parameter_set"),
                                                 parameters=fixed)
    return base.with_parameters(dict(fixed, **values))


def simulate(package, experiment, values, figures, digest=None, on_hang=_leave_hung_worker):
    """Run one simulation; returns a dict with status, message, figures, wall_time.

    package: the .ssp bytes; experiment: Study.experiment(); values: the run's
    varied parameters {"comp.var": value}; figures: list of spec.Figure.
    wall_time is the run's wall-clock time in s in the worker (load, simulate,
    extract).  A run that fails (an FMU error at initialization, a non-finite
    output, anything raised) is returned with status "failed" and the message,
    never raised, so one bad run does not stop a study.
    """
    from antenna_servo import orchestrator
    from . import figures as figs
    t0 = time.perf_counter()
    out = {"status": "ok", "message": "", "figures": {}, "wall_time": math.nan,
           "worker": f"{socket.gethostname()}:{os.getpid()}"}
    try:
        system = run_system(package, experiment, values, digest)
        result = system.run(stop_time=experiment["stop_time"],
                            start_time=experiment.get("start_time"),
                            inputs=dict(experiment.get("stimulus") or {}),
                            step=experiment.get("step"), algorithm=experiment["algorithm"],
                            output_interval=experiment["output_interval"],
                            timeout=experiment.get("timeout"), on_hang=on_hang,
                            # a study's runs share one schedule: the step's error estimate
                            # is a single run's job (antenna-servo run), not 5 % of each
                            error_estimate=False,
                            isolate=True,   # a crashing FMU fails its run, not the worker
                            pool=pool(), loop=os.environ.get("ANTENNA_SERVO_LOOP", "auto"))
        out["figures"] = figs.extract(result, figures)
    except orchestrator.OrchestratorError as exc:
        out.update(status="failed", message=one_line(exc))
    except Exception as exc:     # a bug or an unexpected library error: still one row
        tb = traceback.extract_tb(exc.__traceback__)
        where = f" ({Path(tb[-1].filename).name}:{tb[-1].lineno})" if tb else ""
        out.update(status="failed", message=one_line(exc) + where)
    out["wall_time"] = time.perf_counter() - t0
    return out
