"""A third-party, non-Python host runs every FMU: FMI4j 0.38.0 (JVM) from Maven Central.

The importer is fetched by Maven (tests/fmi4j/pom.xml, into ~/.m2) and the host
(tests/fmi4j/Fmi4jHost.java) compiled with javac; it runs with an empty environment (`env -i`,
no JAVA_HOME, no LD_PRELOAD, no PYTHONPATH): the FMUs' native layer must find its Python by
itself.  All seven FMUs run in one JVM and it must exit 0.  Its outputs must equal fmpy's bit
for bit when fmpy replays the inputs the host printed (the same binaries, the same inputs).
Java, javac and mvn come with .ci/tools.sh (Debian: openjdk-17-jdk-headless, maven).
"""
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from host_reference import FMUS, H, describe, fmpy_replay, parse_lines

ROOT = Path(__file__).resolve().parents[1]
SOURCES = ROOT / "tests" / "fmi4j"
STEPS = 300


def _tool(name):
    path = shutil.which(name)
    if path is None:
        pytest.fail(f"{name} is needed for the FMI4j host (run .ci/tools.sh)")
    return path


@pytest.fixture(scope="session")
def fmi4j_host(tmp_path_factory):
    """(java executable, class path) of the compiled host."""
    work = tmp_path_factory.mktemp("fmi4j")
    for f in SOURCES.iterdir():
        shutil.copy(f, work)
    mvn, javac = _tool("mvn"), _tool("javac")
    proc = subprocess.run([mvn, "-q", "-B", "dependency:copy-dependencies", "-DoutputDirectory=lib"],
                          cwd=work, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert (work / "lib" / "fmi-import-0.38.0.jar").is_file()
    subprocess.run([javac, "-cp", "lib/*", "-d", "classes", "Fmi4jHost.java"], cwd=work,
                   check=True, timeout=300)
    java = Path(javac).resolve().parent / "java"
    return str(java), f"{work / 'classes'}:{work / 'lib'}/*"


def test_fmi4j_runs_every_fmu_with_no_environment_like_fmpy(fmi4j_host, tmp_path):
    java, classpath = fmi4j_host
    info = {b: describe(p, tmp_path / b) for b, p in FMUS.items()}
    args = [str(STEPS), repr(H)]
    for b, path in FMUS.items():
        _, _, _, ins, outs = info[b]
        args += [str(path), ",".join(f"{vr}:{a!r}" for vr, a in ins), ",".join(map(str, outs))]
    proc = subprocess.run(["env", "-i", java, "-cp", classpath, "Fmi4jHost", *args],
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "ALL 1" in proc.stdout
    got, used = parse_lines(proc.stdout, "OUT"), parse_lines(proc.stdout, "IN")
    for b in FMUS:
        ident = info[b][1]
        ours = got[ident]
        inputs = [(row[0], list(row[1:])) for row in used[ident]]
        ref = fmpy_replay(FMUS[b], *info[b][3:], inputs)
        assert ours.shape == ref.shape == (STEPS, 1 + len(info[b][4]))
        assert np.any(ref[:, 1:] != ref[0, 1:]), f"{b}: the excitation did not move the outputs"
        assert np.array_equal(ours, ref), f"{b}: FMI4j and fmpy differ"
