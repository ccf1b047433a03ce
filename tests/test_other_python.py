"""The FMUs built on this Python (3.11) in hosts that run Python 3.13 (bench/other_python.py
VERSION; 3.11 for a build on 3.13): fmpy 0.3.32 and
libcosimpy 0.0.6 on 3.13.

The host's interpreter is of another version, so each instance runs its Python side in a child
process (fmus/native/child_core.c): the lean FMUs' with the build's libpython, the portable
ones' with the runtime they carry.  Each lean and portable FMU, driven by fmpy on 3.13
(tests/other_python_host.py), must give, bit for bit, the outputs of the lean FMU driven by
fmpy in this process, and replay its saved state bit for bit, set back into the same instance
and deserialized into another.  A stopped child must give an error within the call timeout, a
killed one at once, each with one logged line; the block's messages must reach the host's
logger; and the child must not outlive its host.  libcosim (libcosimpy on 3.13) runs the lean
and the portable package's AZ engine variant, all six FMUs in one execution, and writes the
same CSV bytes as on 3.11.

The 3.13 interpreter and its venv with fmpy: antenna_servo.bench.other_python.
"""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description

from antenna_servo.bench.other_python import VERSION, NoOtherPython, venv_python
from host_reference import FMUS, H, describe, fmpy_replay, sine_inputs
from test_portable_fmus import PORTABLE

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
STEPS, SAVE_AT = 60, 40


@pytest.fixture(scope="module")
def other_python():
    """The python of a 3.13 venv with fmpy (made once in the cache folder)."""
    try:
        return venv_python()
    except NoOtherPython as exc:
        pytest.fail(str(exc))


def run_other(exe, job, env=None, timeout=300):
    proc = subprocess.run([str(exe), str(HERE / "other_python_host.py")], input=json.dumps(job),
                          capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, **(env or {})})
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout)


@pytest.fixture(scope="module")
def specs(tmp_path_factory):
    """block -> (folder, model id, guid, inputs, outputs) of the lean FMUs."""
    return {b: describe(p) for b, p in FMUS.items()}


@pytest.fixture(scope="module")
def reference(specs):
    """block -> rows of the lean FMU through fmpy in this process (3.11, in process)."""
    return {b: fmpy_replay(FMUS[b], *specs[b][3:], sine_inputs(specs[b][3], STEPS))
            for b in FMUS}


@pytest.mark.parametrize("kind", ["lean", "portable"])
def test_a_python_313_host_runs_the_311_fmus_bit_for_bit(other_python, specs, reference, kind):
    paths = FMUS if kind == "lean" else PORTABLE
    job = {"steps": STEPS, "h": H, "save_at": SAVE_AT,
           "fmus": [{"path": str(paths[b]), "ins": specs[b][3], "outs": specs[b][4]} for b in FMUS]}
    out = run_other(other_python, job)
    assert out["python"].startswith(VERSION + "."), out["python"]
    for b, result in zip(FMUS, out["fmus"]):
        rows, ref = np.array(result["rows"]), reference[b]
        assert np.any(ref[:, 1:] != ref[0, 1:]), f"{b}: the excitation did not move the outputs"
        assert np.array_equal(rows, ref), f"{b} ({kind}) on Python 3.13 differs from 3.11"
        assert np.array_equal(np.array(result["again"]), ref[SAVE_AT:]), f"{b}: restored state"
        assert np.array_equal(np.array(result["fresh"]), ref[SAVE_AT:]), f"{b}: deserialized state"


def test_a_stopped_or_killed_child_is_one_line_and_an_error_not_a_hang(other_python, specs):
    ins, outs = specs["motor"][3], specs["motor"][4]
    md = read_model_description(str(FMUS["motor"]))
    inertia = next(v.valueReference for v in md.modelVariables if v.name == "inertia")
    job = {"faults": {"path": str(FMUS["motor"]), "ins": ins, "outs": outs, "bad": [inertia, -1.0]}}
    out = run_other(other_python, job, env={"FMU_PYTHON_CHILD_TIMEOUT": "2"})
    hung, killed, bad = out["hung"], out["killed"], out["bad"]
    assert hung["error"] and "status 4 (fatal)" in hung["error"], hung
    assert 1.5 < hung["seconds"] < 30, hung
    assert [line for line in hung["log"] if "did not answer within 2 s and was killed" in line] \
        and len(hung["log"]) == 1, hung["log"]
    assert killed["error"] and "status 4 (fatal)" in killed["error"] and killed["seconds"] < 5, killed
    assert len(killed["log"]) == 1 and "was killed by signal 9" in killed["log"][0], killed["log"]
    for case in (hung, killed):
        assert case["free"]["error"] is None and case["free"]["seconds"] < 10, case["free"]
    # the block's own message, logged in the child, reaches the host's logger
    assert bad["error"] and "status 3 (error)" in bad["error"], bad
    assert any("'inertia'" in line for line in bad["log"]), bad["log"]


def alive(pid):
    """Whether the process runs (a zombie waits only to be reaped: it runs no more)."""
    try:
        return not Path(f"/proc/{pid}/stat").read_text().rsplit(") ", 1)[1].startswith("Z")
    except OSError:
        return False


def test_the_child_dies_with_its_host(other_python):
    proc = subprocess.Popen([str(other_python), str(HERE / "other_python_host.py")],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    proc.stdin.write(json.dumps({"linger": str(PORTABLE["dac"])}))
    proc.stdin.close()
    child = int(proc.stdout.readline())
    assert alive(child)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    deadline = time.monotonic() + 10
    while alive(child) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not alive(child), f"the child {child} outlived its host"


def libcosim_csv(python, ssp, out):
    """Run the package's AZ engine variant in libcosim (servo_package.engines) on `python`; the CSV."""
    proc = subprocess.run([str(python), "-m", "antenna_servo.servo_package.engines", "libcosim", str(ssp),
                           "--set", "az", "--stop-time", "1", "--input",
                           "controller.position_command=1.797596e-05", "--csv", str(out)],
                          capture_output=True, text=True, timeout=300, cwd=ROOT,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out.read_bytes()


def test_libcosim_on_python_313_runs_the_packages_as_on_311(other_python, tmp_path):
    ssps = {"lean": ROOT / "build" / "antenna_servo.ssp",
            "portable": ROOT / "build" / "portable" / "antenna_servo.ssp"}
    ref = libcosim_csv(sys.executable, ssps["lean"], tmp_path / "ref.csv")
    rows = [line.split(",") for line in ref.decode().splitlines()]
    column = rows[0].index("motor.pressure")
    pressure = np.array([float(r[column]) for r in rows[1:]])
    assert len(rows) == 1001 and np.ptp(pressure) > 100, "the command step did not move the axis"
    for kind, ssp in ssps.items():
        assert libcosim_csv(other_python, ssp, tmp_path / f"{kind}.csv") == ref, kind


SIMULATE = r'''
import json, sys
import numpy as np
from fmpy import read_model_description, simulate_fmu
path = sys.argv[1]
md = read_model_description(path)
ins = [v.name for v in md.modelVariables if v.causality == "input" and v.type == "Float64"]
t = np.linspace(0.0, 0.5, 51)
signal = np.zeros(len(t), dtype=[("time", np.float64)] + [(n, np.float64) for n in ins])
signal["time"] = t
for i, n in enumerate(ins):
    signal[n] = np.sin(7.0 * t + i)
r = simulate_fmu(path, stop_time=0.5, step_size=1e-3, output_interval=1e-3, input=signal)
print(json.dumps({"python": sys.version.split()[0], "inputs": ins,
                  "rows": [[float(x) for x in row] for row in r]}))
'''


def test_a_python_313_host_runs_the_fmi3_edition_bit_for_bit(other_python):
    """The FMI 3.0 edition takes the same child path (fmu_calls.c over the core's operations):
    fmpy's simulate_fmu on 3.13 gives each FMI 3.0 FMU's rows as on 3.11, in process."""
    for fmu in sorted((ROOT / "build" / "fmus3").glob("*.fmu")):
        runs = []
        for python in (sys.executable, other_python):
            proc = subprocess.run([str(python), "-c", SIMULATE, str(fmu)], capture_output=True,
                                  text=True, timeout=300, cwd=ROOT)
            assert proc.returncode == 0, (fmu.name, proc.stderr[-2000:])
            runs.append(json.loads(proc.stdout.strip().splitlines()[-1]))
        here = "%d.%d." % sys.version_info[:2]
        assert runs[0]["python"].startswith(here) and runs[1]["python"].startswith(VERSION + ".")
        assert here != VERSION + "."
        rows = [np.array(r["rows"]) for r in runs]
        assert runs[0]["inputs"] and np.any(rows[0][:, 1:] != rows[0][0, 1:]), fmu.name
        assert np.array_equal(rows[0], rows[1]), f"{fmu.name}: FMI 3.0 on 3.13 differs from 3.11"
