"""What a user sees of a local study: its summary only (no Dask log, no port warning, no worker
tracebacks, no leaked semaphores), also when Ctrl-C reaches the whole process group; and the
example studies reachable by name, as after only `pip install .`."""
import contextlib
import os
import re
import signal
import socket
import subprocess
import sys
import time

import pytest

from fmus_for_tests.fixtures import ROOT

SSP = ROOT / "build" / "antenna_servo.ssp"
NOISE = re.compile(r"distributed\.|8787|nanny|leaked semaphore|Traceback|UserWarning", re.I)
STUDY = """[study]
name = "{name}"
parameter_set = "az"
stop_time = {stop}

[stimulus]
position_command = "step:3counts@0"

[grid]
"motor.coulomb_friction" = [{values}]
"""


def _sweep(tmp_path, *args, **popen):
    cmd = [sys.executable, "-m", "antenna_servo", "sweep", *map(str, args)]
    return subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, **popen)


@contextlib.contextmanager
def _port_8787_taken():
    """Dask's default scheduler HTTP port held here (or already held by someone else)."""
    s = socket.socket()
    try:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind(("", 8787))
        s.listen()
    except OSError:
        pass                         # taken already: the condition holds all the same
    try:
        yield
    finally:
        s.close()


def test_a_small_local_study_prints_only_its_summary(tmp_path):
    (tmp_path / "s.toml").write_text(STUDY.format(name="quiet", stop=4.0, values="40.0, 44.57"))
    with _port_8787_taken():
        p = _sweep(tmp_path, SSP, "--study", "s.toml", "--workers", "2", "--no-plot")
        out, err = p.communicate(timeout=300)
    assert p.returncode == 0, err
    assert "2 runs: 0 already done, 2 run now (2 ok, 0 failed)" in out
    assert err.strip() == "", err


def test_ctrl_c_to_the_process_group_stops_a_study_in_one_line(tmp_path):
    (tmp_path / "s.toml").write_text(STUDY.format(name="stopped", stop=40.0,
                                                  values="40.0, 42.0, 44.57, 46.0"))
    p = _sweep(tmp_path, SSP, "--study", "s.toml", "--workers", "2", "--no-plot",
               start_new_session=True)          # its own group: Ctrl-C reaches every process
    rows = tmp_path / "results" / "studies" / "stopped" / "runs.csv"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and (not rows.exists() or     # a run done, one running
                                          len(rows.read_text().splitlines()) < 2):
        time.sleep(0.2)
    os.killpg(p.pid, signal.SIGINT)
    out, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    assert [line for line in err.splitlines() if NOISE.search(line)] == [], err
    assert err.strip().splitlines() == ["interrupted: the finished runs are stored; run the same "
                                        "command again to resume"], err


def test_example_studies_are_found_by_name(tmp_path):
    p = _sweep(tmp_path, SSP, "--example", "monte_carlo", "--check")
    out, err = p.communicate(timeout=120)
    assert p.returncode == 0, err
    assert "study 'montecarlo-tolerances' (monte-carlo): 20 runs of 40 s" in out
    p = _sweep(tmp_path, "--list-examples")
    out, _ = p.communicate(timeout=60)
    assert p.returncode == 0 and [line.split()[0] for line in out.splitlines()] == \
        ["grid", "montecarlo", "sensitivity"]


@pytest.mark.parametrize("name", ["montecarl", "../grid"])
def test_an_unknown_example_is_one_line_naming_the_examples(tmp_path, name):
    p = _sweep(tmp_path, SSP, "--example", name, "--check")
    _, err = p.communicate(timeout=120)
    assert p.returncode == 2
    assert err.strip() == (f"error: --example {name}: no such example study (examples: grid, "
                           "montecarlo, sensitivity)")
