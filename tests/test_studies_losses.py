"""A study never loses a healthy run to its cluster, on real Dask clusters on loopback.

* a run that crashes its worker process (a real SIGSEGV, twice) fails alone, with its reason:
  every other run, also those queued on the workers that died holding the package, is stored
  ok exactly once;
* a scheduler killed mid-study stops the study with one line and its exit code, no run stored
  as failed; a resume on a new scheduler runs exactly the runs that had not finished;
* a run that hangs inside an FMU call fails with the run timeout's message, alone.
"""
import csv
import os
import signal
import socket
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest

from antenna_servo.studies import load_study

distributed = pytest.importorskip("distributed")
from distributed import Client, LocalCluster  # noqa: E402

from fmus_for_tests.fixtures import nan_source_fmu, source_package  # noqa: E402, F401
from fmus_for_tests.ssp_text import zip_package  # noqa: E402
from worker_faults import CrashRun  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SSP = ROOT / "build" / "antenna_servo.ssp"
#: the workers import the project, and this folder for the faults put into them
WORKER_PATH = os.pathsep.join([str(ROOT), str(ROOT / "tests")])


@pytest.fixture(scope="module", autouse=True)
def package():
    if not SSP.is_file():
        pytest.fail(f"{SSP} not built; run `make ssp`")


def study_file(tmp_path, stop_time, n=8):
    p = tmp_path / "losses.toml"
    values = ", ".join(f"{0.005 * i:g}" for i in range(n))
    p.write_text(f"""
[study]
name = "losses"
parameter_set = "az"
stop_time = {stop_time}
[stimulus]
position_command = "step:3counts@0"
[grid]
"valve.hysteresis" = [{values}]
[figures]
pressure_p2p = {{ metric = "peak_to_peak", signal = "pressure" }}
""")
    return p


def csv_rows(folder):
    with open(Path(folder) / "runs.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def sweep(path, out, scheduler, **kw):
    return subprocess.run([sys.executable, "-m", "antenna_servo.studies", str(SSP), "--study", str(path),
                           "--out", str(out), "--scheduler", scheduler, "--no-plot"],
                          cwd=ROOT, capture_output=True, text=True, **kw)


def test_a_run_that_crashes_its_worker_fails_alone(tmp_path):
    path = study_file(tmp_path, stop_time=4.0)
    runs = load_study(path).runs()
    killer = runs[0].key
    crashes = tmp_path / "crashes"
    out = tmp_path / "out"
    import dask
    # no queue on the scheduler (as for a study of fewer runs than twice the threads): every
    # run is assigned to a worker at once, and Dask counts each as a suspect of its death
    with dask.config.set({"distributed.scheduler.allowed-failures": 1,
                          "distributed.scheduler.worker-saturation": "inf"}):
        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                          env={"PYTHONPATH": WORKER_PATH}) as cluster, Client(cluster) as client:
            client.register_plugin(CrashRun(killer, crashes))
            p = sweep(path, out, cluster.scheduler_address, timeout=180)
    assert p.returncode == 1, p.stderr            # the study finished, one run failed
    rows = csv_rows(out)
    assert Counter(r["run_key"] for r in rows) == Counter(r.key for r in runs)   # each once
    by_key = {r["run_key"]: r for r in rows}
    dead = by_key.pop(killer)
    assert [r["status"] for r in by_key.values()] == ["ok"] * (len(runs) - 1), \
        [r["message"] for r in by_key.values()]
    assert dead["status"] == "failed"
    assert "its worker process died 2 times while running it" in dead["message"], dead["message"]
    assert len(crashes.read_text().split()) == 2      # allowed-failures 1: two crashes, no more
    assert "8 runs: 0 already done, 8 run now (7 ok, 1 failed)" in p.stdout


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class DaskProcesses:
    """`dask scheduler` and `dask worker` (2 processes of one thread) on loopback, each in its
    own process group, ended by their ids."""

    def __init__(self, tmp_path, name):
        self.address = f"tcp://127.0.0.1:{free_port()}"
        env = dict(os.environ, PYTHONPATH=WORKER_PATH)
        dask = str(Path(sys.executable).parent / "dask")
        log = open(tmp_path / f"{name}.log", "w")
        start = dict(cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
        self.scheduler = subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port",
                                           self.address.rsplit(":", 1)[1], "--no-dashboard"], **start)
        self.workers = subprocess.Popen([dask, "worker", self.address, "--nthreads", "1",
                                         "--nworkers", "2", "--no-dashboard"], **start)

    def kill_scheduler(self):
        os.killpg(self.scheduler.pid, signal.SIGKILL)
        self.scheduler.wait(timeout=30)

    def close(self):
        for p in (self.workers, self.scheduler):
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
            p.wait(timeout=30)


def test_a_killed_scheduler_stops_the_study_and_a_resume_runs_the_rest(tmp_path):
    path = study_file(tmp_path, stop_time=2.0)
    runs = load_study(path).runs()
    out = tmp_path / "out"
    first = DaskProcesses(tmp_path, "first")
    try:
        study = subprocess.Popen([sys.executable, "-m", "antenna_servo.studies", str(SSP), "--study",
                                  str(path), "--out", str(out), "--scheduler", first.address,
                                  "--no-plot"], cwd=ROOT, stdout=subprocess.PIPE,
                                 stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 120
        while not ((out / "runs.csv").exists() and len(csv_rows(out)) >= 2):
            assert study.poll() is None, study.communicate()
            assert time.monotonic() < deadline
            time.sleep(0.02)
        first.kill_scheduler()            # mid-study: runs executing, runs waiting
        killed = time.monotonic()
        stdout, stderr = study.communicate(timeout=60)
        noticed = time.monotonic() - killed
    finally:
        first.close()
    print(f"the study stopped {noticed:.2f} s after its scheduler was killed")
    assert noticed < 5          # at once: not after the client's 10 s of reconnecting
    assert study.returncode == 75, stderr
    before = csv_rows(out)
    assert stderr == (f"error: lost the connection to the Dask scheduler {first.address}: "
                      f"{len(before)} of 8 runs are stored; run the "
                      "same command again to resume\n")
    assert 2 <= len(before) < 8
    assert [r["status"] for r in before] == ["ok"] * len(before), [r["message"] for r in before]
    assert len({r["run_key"] for r in before}) == len(before)
    before_text = (out / "runs.csv").read_text()

    second = DaskProcesses(tmp_path, "second")    # a new scheduler; no --retry-failed
    try:
        p = sweep(path, out, second.address, timeout=120)
    finally:
        second.close()
    assert p.returncode == 0, p.stderr
    n = len(before)
    assert f"8 runs: {n} already done, {8 - n} run now ({8 - n} ok, 0 failed)" in p.stdout
    text = (out / "runs.csv").read_text()
    assert text.startswith(before_text)                 # the stored rows untouched
    after = csv_rows(out)
    resumed = {r["run_key"] for r in after[n:]}
    # the resume ran exactly the runs that had not finished, each once
    assert resumed == {r.key for r in runs} - {r["run_key"] for r in before}
    assert len(after) == 8 and [r["status"] for r in after] == ["ok"] * 8


def test_a_run_that_hangs_fails_with_the_timeouts_message(tmp_path, nan_source_fmu):
    """A source FMU that never returns from fmi2DoStep past t = 0.5 s in mode 3 (a sleep of an
    hour), driving the valve; the run's wall-clock limit is 1 s."""
    pkg = source_package(tmp_path / "p", nan_source_fmu, mode=2)
    ssp = zip_package(pkg, tmp_path / "hang.ssp")
    path = tmp_path / "hang.toml"
    path.write_text("""
[study]
name = "hang"
stop_time = 1.0
timeout = 1.0
[grid.case]
"source.mode" = [2.0, 3.0, 2.0]
"source.level" = [0.1, 0.2, 0.3]
[figures]
flow = { metric = "max", signal = "valve.flow" }
""")
    out = tmp_path / "out"
    t0 = time.monotonic()
    p = subprocess.run([sys.executable, "-m", "antenna_servo.studies", str(ssp), "--study", str(path),
                        "--out", str(out), "--workers", "2", "--allowed-failures", "0", "--no-plot"],
                       cwd=ROOT, capture_output=True, text=True, timeout=120)
    print(f"the hung run's study took {time.monotonic() - t0:.1f} s")
    assert p.returncode == 1, p.stderr
    assert p.stderr == ""                          # the study's summary only (stdout)
    rows = {float(r["source.level"]): r for r in csv_rows(out)}
    assert sorted(rows) == [0.1, 0.2, 0.3]
    hung = rows.pop(0.2)
    # study runs are supervised: the run's own process is stopped, its worker carries on
    assert hung["status"] == "failed"
    assert "wall-clock limit of 1 s reached" in hung["message"]
    assert "source (nan_source.fmu) in fmi2DoStep had not returned" in hung["message"]
    assert hung["worker"].split(":")[0] == socket.gethostname()      # host:pid, as for any run
    assert [r["status"] for r in rows.values()] == ["ok", "ok"]
