"""Studies on a real local Dask cluster of worker processes, with the real FMUs.

* the figures of every run done on the cluster equal those of the same runs
  done one by one in this process with the orchestrator;
* a failed run (a parameter the FMU refuses) is one row with its message and
  does not stop the study;
* a study killed mid-way keeps its finished rows, and resuming runs only the
  missing ones (counted by the scheduler's own task transitions);
* a run whose worker process dies is recorded as failed.
"""
import csv
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from antenna_servo import orchestrator
from antenna_servo.servo import system as servo_system
from antenna_servo.studies import load_study, run_study
from antenna_servo.studies.figures import extract

distributed = pytest.importorskip("distributed")
from distributed import Client, LocalCluster  # noqa: E402
from distributed.diagnostics.plugin import SchedulerPlugin  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SSP = ROOT / "build" / "antenna_servo.ssp"


@pytest.fixture(scope="module", autouse=True)
def package():
    if not SSP.is_file():
        pytest.fail(f"{SSP} not built; run `make ssp`")


def study_file(tmp_path, body, stop_time=3.0, name="t"):
    p = tmp_path / f"{name}.toml"
    p.write_text(f"""
[study]
name = "{name}"
parameter_set = "az"
stop_time = {stop_time}
[stimulus]
position_command = "step:3counts@0"
{body}
[figures]
pressure_p2p = {{ metric = "peak_to_peak", signal = "pressure" }}
counts_p2p   = {{ metric = "peak_to_peak", signal = "structure.encoder_counts" }}
rate_p2p     = {{ metric = "peak_to_peak", signal = "axis_rate" }}
valve_peak   = {{ metric = "max_abs", signal = "valve_current" }}
period       = {{ metric = "period", signal = "pressure" }}
""")
    return p


def csv_rows(folder):
    with open(Path(folder) / "runs.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def same(a, b):
    return (math.isnan(a) and math.isnan(b)) or a == b


class StartedTasks(SchedulerPlugin):
    """Records every task key the scheduler sends to a worker."""
    name = "started-tasks"

    def __init__(self):
        self.keys = []

    def transition(self, key, start, finish, *args, **kwargs):
        if finish == "processing":
            self.keys.append(key)


@pytest.fixture
def cluster():
    root = str(ROOT)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                      env={"PYTHONPATH": root}) as c:
        plugin = StartedTasks()
        c.scheduler.add_plugin(plugin)
        c.started = plugin
        yield c


def test_cluster_runs_equal_sequential_runs_and_a_failed_run_is_recorded(tmp_path):
    path = study_file(tmp_path, """
[grid]
"motor.coulomb_friction" = [30.0, 44.57, 60.0]   # 60 > static friction 53.48: refused by the FMU
"dac.bits" = [10, 14]
""")
    study = load_study(path)
    out = tmp_path / "out"
    report = run_study(study, SSP, out=out, workers=2, progress=False)
    assert report.workers == 2 and report.total == 6 and len(report.executed) == 6
    assert (report.ok, report.failed) == (4, 2)
    rows = {r["run_key"]: r for r in csv_rows(out)}
    assert len(rows) == 6
    assert len({r["worker"] for r in rows.values()}) == 2          # both worker processes ran
    assert all(r["worker"].split(":")[1] != str(os.getpid()) for r in rows.values())

    for run in study.runs():
        row = rows[run.key]
        assert float(row["motor.coulomb_friction"]) == run.values["motor.coulomb_friction"]
        assert int(row["dac.bits"]) == run.values["dac.bits"]
        if run.values["motor.coulomb_friction"] == 60.0:
            assert row["status"] == "failed"
            assert "motor" in row["message"] and "returned error" in row["message"]
            assert all(math.isnan(float(row[f.name])) for f in study.figures)
            continue
        assert row["status"] == "ok" and row["message"] == ""
        assert float(row["wall_time"]) > 0
        # the same run, here, one by one, through the orchestrator's Python API
        system = servo_system.load(SSP, parameter_set="az", parameters=run.values)
        result = system.run(stop_time=3.0, inputs={"position_command": "step:3counts@0"})
        expected = extract(result, study.figures)
        for name, value in expected.items():
            assert same(float(row[name]), value), (run.values, name, row[name], value)
        # and, independently of studies.figures, the peak-to-peak over the second half
        half = result.time >= 1.5
        assert float(row["pressure_p2p"]) == float(np.ptp(result["pressure"][half]))
        assert float(row["counts_p2p"]) == float(np.ptp(result["structure.encoder_counts"][half]))

    # the Parquet file holds the same rows, typed
    import pyarrow.parquet as pq
    table = pq.read_table(out / "runs.parquet").to_pylist()
    assert len(table) == 6
    for t in table:
        r = rows[t["run_key"]]
        assert t["status"] == r["status"] and t["dac.bits"] == int(r["dac.bits"])
        assert same(t["pressure_p2p"], float(r["pressure_p2p"]))
    assert (out / "summary.png").stat().st_size > 0

    # resuming: nothing is left to run, but the stored failures are reported, not exit 0
    p = subprocess.run([sys.executable, "-m", "antenna_servo.studies", str(SSP), "--study", str(path), "--out",
                        str(out), "--no-plot"], cwd=ROOT, capture_output=True, text=True)
    assert p.returncode == 1, p.stderr
    assert "6 runs: 6 already done, 0 run now" in p.stdout
    assert p.stderr.startswith("error: 2 of the runs already done had failed (first: FmuError: motor "
                             "(motor.fmu): fmi2ExitInitializationMode returned error")
    assert "--retry-failed" in p.stderr and p.stderr.count("\n") == 1


def test_check_refuses_a_stimulus_in_a_wrong_unit(tmp_path):
    path = study_file(tmp_path, '[grid]\n"valve.hysteresis" = [0.0]\n', name="unit")
    path.write_text(path.read_text().replace("step:3counts@0", "step:3psi@0"))
    p = subprocess.run([sys.executable, "-m", "antenna_servo.studies", str(SSP), "--study", str(path), "--check"],
                       cwd=ROOT, capture_output=True, text=True)
    assert p.returncode == 2
    assert p.stderr == (f"error: {path}: stimulus.position_command = 'step:3psi@0': unit 'psi' "
                        "cannot be converted to 'rad'\n")


def test_killed_study_resumes_without_rerunning_finished_runs(tmp_path, cluster):
    path = study_file(tmp_path, """
[grid]
"valve.hysteresis" = [0.0, 0.01, 0.02, 0.03, 0.04, 0.05]
""", stop_time=5.0, name="resume")
    study = load_study(path)
    out = tmp_path / "out"
    address = cluster.scheduler_address
    proc = subprocess.Popen([sys.executable, "-m", "antenna_servo.studies", str(SSP), "--study", str(path),
                             "--scheduler", address, "--out", str(out)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            if (out / "runs.csv").exists() and len(csv_rows(out)) >= 2:
                break
            if proc.poll() is not None:
                pytest.fail(f"the study ended before it was killed: {proc.stderr.read().decode()}")
            time.sleep(0.02)
        proc.send_signal(signal.SIGKILL)            # no chance to clean up
    finally:
        proc.wait(timeout=30)
    before_text = (out / "runs.csv").read_text()
    before = csv_rows(out)
    assert 2 <= len(before) < 6, len(before)
    # a half-written row, as a kill in the middle of a write would leave
    with open(out / "runs.csv", "a") as fh:
        fh.write("deadbeefdeadbeef,3,,0.03,12")

    # wait until the scheduler has forgotten the killed client's tasks
    with Client(address) as probe:
        deadline = time.monotonic() + 60
        while probe.run_on_scheduler(lambda dask_scheduler: len(dask_scheduler.tasks)) and \
                time.monotonic() < deadline:
            time.sleep(0.1)
    cluster.started.keys.clear()

    done = {r["run_key"] for r in before}
    report = run_study(study, SSP, out=out, scheduler=address, progress=False)
    missing = [r.key for r in study.runs() if r.key not in done]
    assert report.skipped == len(before)
    assert sorted(report.executed) == sorted(missing)
    # what the scheduler handed to workers during the resume: the missing runs, and no
    # finished one (a key may be handed out twice when a worker steals a queued task)
    started = {k.rsplit("-", 1)[1] for k in cluster.started.keys
               if isinstance(k, str) and k.startswith("study-")}            # the runs' tasks
    assert started == set(missing)
    assert not started & done

    after_text = (out / "runs.csv").read_text()
    assert after_text.startswith(before_text)       # the finished rows are untouched
    after = csv_rows(out)
    assert len(after) == 6 and {r["run_key"] for r in after} == {r.key for r in study.runs()}
    assert all(r["status"] == "ok" for r in after)

    # a third time: nothing left to do, nothing submitted
    cluster.started.keys.clear()
    report = run_study(study, SSP, out=out, scheduler=address, progress=False)
    assert report.skipped == 6 and report.executed == []
    assert not [k for k in cluster.started.keys if isinstance(k, str) and k.startswith("study-")]


def test_a_run_whose_worker_dies_is_recorded_failed(tmp_path):
    path = study_file(tmp_path, """
[grid]
"valve.hysteresis" = [0.0, 0.05]
""", stop_time=30.0, name="dies")
    study = load_study(path)
    out = tmp_path / "out"
    import dask
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                          dashboard_address=None, env={"PYTHONPATH": str(ROOT)}) as c:
            plugin = StartedTasks()
            c.scheduler.add_plugin(plugin)
            with Client(c) as client:
                pids = client.run(os.getpid)
                box = {}
                t = threading.Thread(target=lambda: box.setdefault(
                    "report", run_study(study, SSP, out=out, client=client, progress=False)))
                t.start()
                victim = None
                deadline = time.monotonic() + 60
                run_keys = {r.key for r in study.runs()}
                while victim is None and time.monotonic() < deadline:
                    # a run's task, not the study's worker-environment check before the runs
                    for key in [k for k in plugin.keys if str(k).rsplit("-", 1)[-1] in run_keys]:
                        ts = c.scheduler.tasks.get(key)
                        if ts is not None and ts.processing_on is not None:
                            victim = (key, ts.processing_on.address)
                            break
                    time.sleep(0.05)
                assert victim is not None
                time.sleep(0.5)                      # inside the run
                os.kill(pids[victim[1]], signal.SIGKILL)
                t.join(timeout=120)
                assert not t.is_alive()
    report = box["report"]
    rows = {r["run_key"]: r for r in csv_rows(out)}
    assert len(rows) == 2
    dead = rows[victim[0].rsplit("-", 1)[1]]
    assert dead["status"] == "failed" and "worker process died" in dead["message"]
    assert report.failed == 1 and report.ok == 1


def test_the_monte_carlo_example_runs_long_enough_for_its_figures():
    """Sample 10 of studies/examples/montecarlo.toml has the longest limit-cycle period of its
    20 samples (5.06 s, measured): at the example's stop time its default figures all exist;
    the same run's first 20 s (the example's former length) give no period."""
    from antenna_servo.studies import worker
    from antenna_servo.studies.figures import metric
    study = load_study(ROOT / "antenna_servo" / "studies" / "examples" / "montecarlo.toml")
    run = next(r for r in study.runs() if r.sample == 10)
    out = worker.simulate(SSP.read_bytes(), study.experiment(), run.values, study.figures)
    assert out["status"] == "ok", out["message"]
    fig = out["figures"]
    assert all(math.isfinite(v) for v in fig.values()), fig
    assert 4.5 < fig["period"] < 5.5 and fig["sustained"] == 1.0
    assert fig["pressure_p2p"] > 2 * 420           # swings past static friction both ways (Hill)
    # the 20 s run: an independent check through the same rule on the recorded signal
    system = servo_system.load(SSP, parameter_set="az", parameters={**study.fixed, **run.values})
    result = system.run(stop_time=20.0, inputs=dict(study.stimulus))
    assert math.isnan(metric("period", result.time, result["pressure"], 0.0, 20.0))
