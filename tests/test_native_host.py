"""The FMUs in a C host with no Python of its own (tests/native_host/fmu_host.c), empty environment.

The host is compiled here with gcc and run with `env -i`: the native layer must find its
Python runtime itself (python.cfg beside the library).  For every FMU (the six blocks and the
valve variant, all in one process) it initializes, steps, saves and serializes the state,
steps on (the reference), restores the deserialized state into a fresh instance that was
never initialized and steps it from another thread: bit-identical to the reference; restores
the original: bit-identical again; checks that calls out of the FMI state machine and
corrupted state bytes give fmi2Error; leaves one instance allocated at exit.  Its outputs are
compared with the same FMU driven by fmpy in this process (the same inputs): equal bit for bit.
The same run under valgrind must report 0 errors (see valgrind.supp for the one suppression;
Python's allocator runs with its debug hooks, PYTHONMALLOC=malloc_debug, so fresh Python
memory is filled and misuse of the allocator, e.g. without the GIL, aborts).
"""
import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description

from host_reference import FMUS, H, describe, fmpy_replay, parse_lines, sine_inputs

ROOT = Path(__file__).resolve().parents[1]
HOST_SRC = ROOT / "tests" / "native_host" / "fmu_host.c"
SUPP = ROOT / "tests" / "native_host" / "valgrind.supp"


@pytest.fixture(scope="module")
def host(tmp_path_factory):
    if shutil.which("gcc") is None:
        pytest.fail("gcc is needed to compile the test host")
    exe = tmp_path_factory.mktemp("host") / "fmu_host"
    subprocess.run(["gcc", "-O1", "-g", "-Wall", "-Wextra", "-Werror", "-Wno-unused-parameter",
                    f"-I{ROOT / 'antenna_servo' / 'fmus' / 'native' / 'fmi2'}", str(HOST_SRC), "-o", str(exe),
                    "-ldl", "-lpthread", "-lm"], check=True)
    return exe


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    """block -> (folder, model identifier, guid, inputs [(vr, amplitude)], Real output vrs)."""
    return {b: describe(p, tmp_path_factory.mktemp(b)) for b, p in FMUS.items()}


def host_args(fmus, blocks, steps):
    args = [str(steps), repr(H)]
    for b in blocks:
        folder, ident, guid, ins, outs = fmus[b]
        args += [str(folder), ident, guid, ",".join(f"{vr}:{a!r}" for vr, a in ins),
                 ",".join(map(str, outs))]
    return args


def test_every_fmu_replays_bit_identically_in_a_host_without_python(host, fmus):
    steps = 300
    proc = subprocess.run(["env", "-i", str(host), *host_args(fmus, FMUS, steps)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    for b in FMUS:
        assert f"REPLAY-BIT-IDENTICAL {fmus[b][1]} 1" in proc.stdout, (b, proc.stderr[-2000:])
    assert "ALL 1" in proc.stdout
    # the calls out of order were refused with a message naming the state
    assert "fmi2DoStep is not allowed in state 'instantiated'" in proc.stderr
    assert "corrupted serialized state (check failed)" in proc.stderr
    rows = parse_lines(proc.stdout, "OUT")
    for b in FMUS:
        ours = rows[fmus[b][1]]
        ref = fmpy_replay(FMUS[b], *fmus[b][3:], sine_inputs(fmus[b][3], steps))
        assert ours.shape == ref.shape
        assert np.any(ref[:, 1:] != ref[0, 1:]), f"{b}: the excitation did not move the outputs"
        assert np.array_equal(ours, ref), f"{b}: C host and fmpy differ"


def test_threads_instantiating_at_once_start_one_interpreter(host, fmus):
    """Three threads of a host without Python instantiate at the same moment: two FMUs (two
    libraries) and a second instance of one of them.  Python must be started once."""
    args = []
    for b in ("valve", "dac", "valve"):
        folder, ident, guid, _, _ = fmus[b]
        args += [str(folder), ident, guid]
    for _ in range(3):
        proc = subprocess.run(["env", "-i", str(host), "--race", *args], capture_output=True,
                              text=True, timeout=120)
        assert proc.returncode == 0 and "RACE 3 1" in proc.stdout, proc.stderr[-2000:]


def test_under_valgrind_no_memory_error(host, fmus):
    if shutil.which("valgrind") is None:
        pytest.fail("valgrind is needed (Debian package valgrind)")
    proc = subprocess.run(["env", "-i", "PYTHONMALLOC=malloc_debug", "valgrind", "-q",
                           f"--suppressions={SUPP}", "--error-exitcode=99", "--num-callers=30",
                           str(host), *host_args(fmus, FMUS, 20)],
                          capture_output=True, text=True, timeout=900)
    report = "\n".join(line for line in proc.stderr.splitlines() if line.startswith("=="))
    assert proc.returncode == 0, report[-4000:] or proc.stderr[-3000:]
    assert "ALL 1" in proc.stdout


@pytest.mark.parametrize("block,name,value", [("motor", "inertia", -1.0),
                                              ("controller", "mode", 7),
                                              ("structure", "gear_stiffness", math.nan),
                                              ("dac", "bits", 0)])
def test_bad_parameter_is_an_error_and_the_instance_can_be_freed(host, fmus, block, name, value):
    folder, ident, guid, _, _ = fmus[block]
    vr = next(v.valueReference for v in read_model_description(str(FMUS[block])).modelVariables
              if v.name == name)
    proc = subprocess.run(["env", "-i", str(host), "--bad", str(folder), ident, guid, str(vr),
                           repr(value)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "BAD-PARAMETER-REFUSED 1" in proc.stdout
    assert f"'{name}'" in proc.stderr


def test_no_runtime_is_one_line_saying_what_was_looked_for(host, fmus, tmp_path):
    missing = tmp_path / "nowhere.cfg"
    proc = subprocess.run(["env", "-i", f"FMU_PYTHON_CONFIG={missing}", str(host),
                           *host_args(fmus, ["dac"], 5)], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 1
    log = [line for line in proc.stderr.splitlines() if line.startswith("LOG ")]
    assert len(log) == 1, proc.stderr
    assert "no Python runtime" in log[0] and "Py_IsInitialized not found" in log[0]
    assert str(missing) in log[0] and "FMU_PYTHON_CONFIG" in log[0]
    assert "fmi2Instantiate(a) returned NULL" in proc.stderr


def test_runtime_file_override_points_elsewhere(host, fmus, tmp_path):
    """FMU_PYTHON_CONFIG names another runtime file: a broken library there is reported,
    a copy of the recorded one works."""
    folder = fmus["dac"][0]
    recorded = (folder / "binaries" / "linux64" / "python.cfg").read_text()
    broken = tmp_path / "broken.cfg"
    broken.write_text(recorded.replace("library=", "library=/nonexistent/"))
    proc = subprocess.run(["env", "-i", f"FMU_PYTHON_CONFIG={broken}", str(host),
                           *host_args(fmus, ["dac"], 5)], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 1 and "/nonexistent/" in proc.stderr
    good = tmp_path / "good.cfg"
    good.write_text(recorded)
    proc = subprocess.run(["env", "-i", f"FMU_PYTHON_CONFIG={good}", str(host),
                           *host_args(fmus, ["dac"], 5)], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0 and "ALL 1" in proc.stdout, proc.stderr
