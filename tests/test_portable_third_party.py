"""Third-party hosts run the portable FMUs where no Python exists (tests/sandbox.py).

* FMI4j (tests/fmi4j, the JVM host of test_third_party_host.py) runs every portable FMU, copied
  into a fresh folder, in one JVM in the sandbox; its outputs must equal, bit for bit, the lean
  FMU's driven by fmpy in the venv with the inputs the host printed.
* ecos's own command-line tool (the native `ecos` of the ecospy wheel, with its `proxyfmu`,
  copied out with the libtbb.so.12 it links against, since the sandbox hides the venv) runs the
  portable package's engine variant of the AZ axis with a position-command step (an ecos
  scenario file) in the sandbox; its CSV must be the same bytes as the same tool's run of the
  lean package in the venv.
"""
import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np

import sandbox
from host_reference import FMUS, H, describe, fmpy_replay, parse_lines
from test_portable_fmus import PORTABLE
from test_third_party_host import fmi4j_host  # noqa: F401  (the compiled FMI4j host fixture)

from antenna_servo.servo_package import ecos_tool
from antenna_servo.servo_package.engines import tbb_library

ROOT = Path(__file__).resolve().parents[1]
STEPS = 200
SCENARIO = """<?xml version="1.0" encoding="UTF-8"?>
<ecos:Scenario xmlns:ecos="https://github.com/Ecos-platform/ecos">
  <ecos:Action t="0.1">
    <ecos:Variable id="controller::position_command"><ecos:real value="5e-05"/></ecos:Variable>
  </ecos:Action>
</ecos:Scenario>
"""
ECOS_ARGS = ["simulate", "--path", "servo/resources/engines/az", "--stepSize", "0.001",
             "--stopTime", "1", "--parameterSet", "az", "--logLevel", "err",
             "--scenarioConfig", "step.xml"]


def in_sandbox(args, cwd=None, timeout=600):
    return subprocess.run([*sandbox.command(), *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, cwd=cwd)


def test_fmi4j_runs_every_portable_fmu_without_python(fmi4j_host, tmp_path):  # noqa: F811
    java, classpath = fmi4j_host
    args = [str(STEPS), repr(H)]
    info = {}
    for b, path in PORTABLE.items():
        fresh = tmp_path / b / path.name
        fresh.parent.mkdir()
        shutil.copy(path, fresh)
        info[b] = describe(FMUS[b])
        args += [str(fresh), ",".join(f"{vr}:{a!r}" for vr, a in info[b][3]),
                 ",".join(map(str, info[b][4]))]
    proc = in_sandbox([java, "-cp", classpath, "Fmi4jHost", *args])
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "ALL 1" in proc.stdout
    got, used = parse_lines(proc.stdout, "OUT"), parse_lines(proc.stdout, "IN")
    for b in PORTABLE:
        ident = info[b][1]
        inputs = [(row[0], list(row[1:])) for row in used[ident]]
        ref = fmpy_replay(FMUS[b], *info[b][3:], inputs)
        assert got[ident].shape == ref.shape == (STEPS, 1 + len(info[b][4])), b
        assert np.any(ref[:, 1:] != ref[0, 1:]), f"{b}: the excitation did not move the outputs"
        assert np.array_equal(got[ident], ref), f"{b}: FMI4j without Python differs from fmpy"


def package_folder(tmp_path, name, ssp):
    folder = tmp_path / name
    zipfile.ZipFile(ssp).extractall(folder / "servo")
    (folder / "step.xml").write_text(SCENARIO)
    return folder


def test_ecos_tool_runs_the_portable_package_without_python(tmp_path):
    tools = tmp_path / "ecos"
    tools.mkdir()
    for t in ecos_tool.TOOLS:
        shutil.copy2(ecos_tool.installed_tools() / t, tools / t)
    shutil.copy2(tbb_library(), tools)
    alone = package_folder(tmp_path, "sandboxed", ROOT / "build" / "portable" / "antenna_servo.ssp")
    proc = in_sandbox([f"LD_LIBRARY_PATH={tools}", tools / "ecos", *ECOS_ARGS], cwd=alone)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    venv = package_folder(tmp_path, "venv", ROOT / "build" / "antenna_servo.ssp")
    exe, argv, env = ecos_tool.command(ECOS_ARGS)
    ref = subprocess.run(argv, executable=exe, env=env, cwd=venv, capture_output=True, text=True,
                         timeout=600)
    assert ref.returncode == 0, ref.stderr[-2000:]
    ours, theirs = (alone / "az.csv").read_bytes(), (venv / "az.csv").read_bytes()
    rows = [line.split(",") for line in ours.decode().splitlines()]
    column = [c.strip() for c in rows[0]].index("motor::pressure[REAL]")
    pressure = np.array([float(r[column]) for r in rows[1:]])
    assert len(rows) == 1001 and np.ptp(pressure) > 100, "the command step did not move the axis"
    assert ours == theirs, "ecos's tool without Python differs from its run in the venv"
