"""Running a study on Dask: a local cluster of worker processes, or an existing cluster.

Each run is one task executed in a worker process (studies.worker.run_task);
the .ssp package travels with the tasks (its bytes are the result of one task,
which Dask computes again when the workers holding it die), so a worker needs
the Python environment (orchestrator, studies and their dependencies) but no
file of the submitting machine.  Rows are stored as runs finish; runs whose key
is already in the store are skipped (resume); what a lost worker or scheduler
does to the runs is studies.losses'.
"""
import hashlib
import math
import os
import time
import uuid
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from antenna_servo.orchestrator.progress import ProgressBar

from . import interrupt, losses, quiet
from .spec import StudyError
from .worker import one_line, run_task


@dataclass
class Report:
    """What a study did in this session (times in s)."""
    out: Path
    total: int
    skipped: int                    # already in the store (resumed)
    executed: list = field(default_factory=list)   # run keys run in this session
    ok: int = 0
    failed: int = 0
    elapsed: float = 0.0            # wall time of the session from the first submit
    busy: float = 0.0               # sum of the runs' wall times in the workers
    workers: int = 0
    interrupted: bool = False
    plot: Path = None
    stored_failed: list = field(default_factory=list)  # messages of skipped runs stored as failed

    @property
    def runs_per_minute(self):
        return 60.0 * len(self.executed) / self.elapsed if self.elapsed > 0 else math.nan

    @property
    def overhead_per_run(self):
        """Worker-slot time per run not spent inside the run (s): scheduling, transfer, idle."""
        n = len(self.executed)
        return (self.elapsed * self.workers - self.busy) / n if n else math.nan


class Progress:
    """Runs done and failed, drawn on the master's progress bar (on a terminal unless forced)."""

    def __init__(self, total, done, enabled=None, stream=None):
        self.total, self.done, self.failed, self.first = total, done, 0, done
        self.bar = ProgressBar(0, total or 1, self._text, stream, enabled)
        self.bar.update(done if total else 1, force=True)

    def _text(self, done, wall):
        rate = (done - self.first) / wall * 60 if wall > 0 else 0.0
        return f"{done}/{self.total} runs  {self.failed} failed  {rate:.1f} runs/min"

    def step(self, failed=False):
        self.done += 1
        self.failed += bool(failed)
        self.bar.update(self.done, force=True)

    def close(self):
        self.bar.close()


def _check_worker_environment():
    """Run on each worker: can it import what the tasks need?"""
    import importlib
    missing = []
    for name in ("antenna_servo.orchestrator", "antenna_servo.servo.system", "antenna_servo.studies",
                 "fmpy", "numpy"):
        try:
            importlib.import_module(name)
        except Exception as exc:
            missing.append(f"{name} ({one_line(exc)})")
    return missing


def start_client(scheduler=None, workers=None, allowed_failures=1):
    """A dask.distributed Client (and the LocalCluster it owns, or None).

    scheduler: address of an existing scheduler (tcp://host:port); None starts a
    local cluster of `workers` worker processes (default: this machine's cores),
    one thread each.  allowed_failures: how many times a run may kill its worker
    before it is recorded as failed (local cluster only; a remote scheduler uses
    its own distributed.scheduler.allowed-failures).
    """
    import dask
    from distributed import Client, LocalCluster
    quiet.errors_only()
    if scheduler:
        try:
            client = Client(scheduler, timeout="10s")
        except OSError as exc:
            raise StudyError(f"--scheduler {scheduler}: cannot connect ({one_line(exc)})") from None
        return client, None
    n = workers or os.cpu_count() or 1
    root = str(Path(__file__).resolve().parents[2])
    path = os.environ.get("PYTHONPATH", "")
    env = {"PYTHONPATH": root + (os.pathsep + path if path else "")}
    # Dask's scratch space (worker folders and their locks) goes beside the archive cache,
    # not into the temporary directory: Dask purges stale worker folders there itself.
    from antenna_servo.fmi.archive import cache_root
    scratch = cache_root().parent / "dask-scratch"
    with dask.config.set({"distributed.scheduler.allowed-failures": allowed_failures,
                          "distributed.worker.daemon": False,
                          "distributed.worker.preload": [quiet.WORKER_PRELOAD],
                          "temporary-directory": str(scratch)}):
        # the scheduler's HTTP server (with or without a dashboard) on a free port: its default,
        # 8787, is taken by any other cluster on the machine, and Dask then warns
        with quiet.workers_spawned_deaf_to_ctrl_c():
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                   dashboard_address=":0", env=env, local_directory=str(scratch))
        client = Client(cluster)
    return client, cluster


def _connected(client):
    return client.status == "running"


def close_client(client, cluster):
    """Close a client and the local cluster it owns (None for a remote one), silently."""
    if client is not None and not _connected(client):
        quiet.silence()
    with quiet.silent():
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()


def _row(study, run, outcome):
    row = {"run_key": run.key, "run_index": run.index, "sample": run.sample}
    row.update(run.values)
    figures = outcome.get("figures") or {}
    for f in study.figures:
        row[f.name] = figures.get(f.name, math.nan)
    row.update(status=outcome["status"], message=outcome.get("message", ""),
               wall_time=outcome.get("wall_time", math.nan), worker=outcome.get("worker", ""))
    return row


def _package_bytes(data):
    return data


def share_package(client, data, digest):
    """The package's bytes on the cluster, as the future the runs' tasks take: the result of a
    task that Dask computes again if every worker holding it dies (scattered data would be
    lost with them, and every task waiting for it cancelled)."""
    return client.submit(_package_bytes, data, key=f"package-{digest[:16]}-{uuid.uuid4().hex[:8]}",
                         pure=False)


def execute(study, package, store, pending, client, progress, report, task_prefix):
    """Submit `pending` runs to `client`, store each row as it finishes (studies.losses: what
    is stored, what is submitted again, when the study stops)."""
    from distributed import as_completed
    from distributed.scheduler import KilledWorker
    data = Path(package).read_bytes()
    digest = hashlib.sha256(data).hexdigest()
    try:
        client.wait_for_workers(1, timeout=60)
    except Exception:
        raise StudyError(f"the Dask scheduler {client.scheduler.address} has no workers "
                         "(waited 60 s)") from None
    try:
        missing = [m for ms in client.run(_check_worker_environment).values() for m in ms]
    except Exception as exc:      # the check itself could not be unpickled: no `studies` there
        raise StudyError(f"the Dask workers cannot run the study's tasks ({one_line(exc)}): start "
                         "them in the project's environment (see docs/studies.md)") from None
    try:     # the scheduler unpickles task graphs too: it needs the same modules
        client.submit(_check_worker_environment, pure=False).result(timeout=60)
    except Exception as exc:
        raise StudyError(f"the Dask scheduler cannot accept the study's tasks ({one_line(exc)}): "
                         "start it in the project's environment, with the repository on "
                         "PYTHONPATH (see docs/studies.md)") from None
    if missing:
        raise StudyError(f"the Dask workers cannot import {missing[0]}: start them in the "
                         "project's environment (see docs/studies.md)")
    report.workers = sum(client.nthreads().values())   # one run at a time per thread
    address = client.scheduler.address
    events = losses.RunEvents(client)
    shared = share_package(client, data, digest)
    experiment = dict(study.experiment(), timeout=study.timeout)   # the limit is not in run keys
    submits = Counter()

    def submit(run):
        n = submits[run.key]
        submits[run.key] += 1
        key = f"{task_prefix}-{run.key}" if n == 0 else f"{task_prefix}-{n}-{run.key}"
        fut = client.submit(run_task, shared, experiment, run.values, study.figures, digest,
                            key=key, pure=False, retries=0)
        by_future[fut] = run
        return fut

    t0 = time.perf_counter()
    by_future = {}
    lost = {}                       # run key -> why it is not stored (ClusterLost at the end)
    try:
        queue = as_completed([submit(run) for run in pending])
        for fut in interrupt.finished(queue):
            run = by_future.pop(fut)
            outcome = None
            try:
                outcome = fut.result()
            except KilledWorker as exc:
                outcome = losses.killed_outcome(run.key, exc, events, study.timeout)
                why = "assigned to workers that another run crashed"
            except Exception as exc:
                if _connected(client) and not losses.not_the_runs(exc):   # the run's own
                    outcome = {"status": "failed", "message": one_line(exc),
                               "wall_time": math.nan}
                why = losses.reason(exc)
            fut.release()
            if outcome is None:                        # the cluster's loss, not the run's
                if not _connected(client):
                    raise losses.ClusterLost(
                        f"lost the connection to the Dask scheduler {address}: "
                        f"{len(store.rows)} of {report.total} runs are "
                        "stored; run the same command again to resume")
                if submits[run.key] < losses.MAX_SUBMITS:
                    queue.add(submit(run))
                else:
                    lost[run.key] = why
                continue
            row = _row(study, run, outcome)
            store.add(row)
            report.executed.append(run.key)
            report.ok += row["status"] == "ok"
            report.failed += row["status"] != "ok"
            if not math.isnan(row["wall_time"]):
                report.busy += row["wall_time"]
            progress.step(failed=row["status"] != "ok")
        if lost:
            raise losses.ClusterLost(
                f"{len(lost)} run(s) were submitted {losses.MAX_SUBMITS} times and never ran to "
                f"an end (the last time: {next(iter(lost.values()))}); the others are stored; "
                "run the same command again to resume")
    finally:
        report.elapsed = time.perf_counter() - t0
        if _connected(client):
            for fut in by_future:
                fut.cancel()
            shared.release()
            events.close()
