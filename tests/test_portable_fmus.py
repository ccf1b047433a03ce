"""The portable FMUs (build/portable/fmus, `make ssp`) where no Python exists.

In a bubblewrap sandbox (tests/sandbox.py: every Python prefix, the venv and site-packages under
empty tmpfs, every libpython and python executable an empty file) the project's C host
(tests/native_host/fmu_host.c) runs every portable FMU extracted into a fresh folder: each alone
in its own process (it starts the Python runtime it carries), then all seven in one process
(the first starts its runtime, the others join it).  Every run must replay its saved state bit
for bit, and its outputs must equal, bit for bit, the lean FMU driven by fmpy in the venv.
A broken runtime must make fmi2Instantiate return NULL after one line naming what is needed and
what was found.
"""
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest

import sandbox
from host_reference import FMUS, describe, fmpy_replay, parse_lines, sine_inputs
from test_native_host import host, host_args  # noqa: F401  (the compiled C host fixture)

ROOT = Path(__file__).resolve().parents[1]
PORTABLE = {b: ROOT / "build" / "portable" / "fmus" / p.relative_to(ROOT / "build" / "fmus")
            for b, p in FMUS.items()}
STEPS = 200


@pytest.fixture(scope="module")
def portable(tmp_path_factory):
    """block -> (fresh folder, model identifier, guid, inputs, outputs) of the portable FMUs."""
    missing = [str(p) for p in PORTABLE.values() if not p.is_file()]
    if missing:
        pytest.fail(f"portable FMUs not built (make ssp): {', '.join(missing)}")
    return {b: describe(p, tmp_path_factory.mktemp(f"portable_{b}")) for b, p in PORTABLE.items()}


@pytest.fixture(scope="module")
def reference(portable):
    """block -> the lean FMU's outputs through fmpy in this process (the in-venv run)."""
    return {b: fmpy_replay(FMUS[b], *portable[b][3:], sine_inputs(portable[b][3], STEPS))
            for b in FMUS}


def in_sandbox(args, timeout=300):
    return subprocess.run([*sandbox.command(), *map(str, args)], capture_output=True, text=True,
                          timeout=timeout)


def test_the_sandbox_has_no_python():
    probe = ("for p in python3 python python3.11 python3.13; do command -v $p; done; "
             "cat /usr/lib/x86_64-linux-gnu/libpython3* 2>/dev/null | wc -c; "
             "ls -A /root/.pyenv 2>/dev/null | wc -l")
    proc = in_sandbox(["/bin/sh", "-c", probe])
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["0", "0"], proc.stdout
    for folder in (ROOT / ".venv", Path(np.__file__).parents[1]):
        proc = in_sandbox(["/bin/ls", "-A", folder])
        assert proc.stdout.strip() == "", f"{folder} is visible in the sandbox"


def check_run(proc, blocks, portable, reference):
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "ALL 1" in proc.stdout
    rows = parse_lines(proc.stdout, "OUT")
    for b in blocks:
        ident = portable[b][1]
        assert f"REPLAY-BIT-IDENTICAL {ident} 1" in proc.stdout, (b, proc.stderr[-2000:])
        ours, ref = rows[ident], reference[b]
        assert ours.shape == ref.shape, b
        assert np.any(ref[:, 1:] != ref[0, 1:]), f"{b}: the excitation did not move the outputs"
        assert np.array_equal(ours, ref), f"{b}: the portable FMU without Python differs from fmpy"


@pytest.mark.parametrize("block", list(FMUS))
def test_each_portable_fmu_runs_alone_without_python(host, portable, reference, block):
    proc = in_sandbox([host, *host_args(portable, [block], STEPS)])
    check_run(proc, [block], portable, reference)


def test_all_portable_fmus_share_one_runtime_in_one_process(host, portable, reference):
    proc = in_sandbox([host, *host_args(portable, list(FMUS), STEPS)])
    check_run(proc, list(FMUS), portable, reference)


def broken_copy(portable, tmp_path, block, edit):
    """A fresh copy of a portable FMU's folder, changed by edit(binaries/linux64 folder)."""
    folder = tmp_path / block
    zipfile.ZipFile(PORTABLE[block]).extractall(folder)
    edit(folder / "binaries" / "linux64")
    return {block: (folder, *portable[block][1:])}


def one_line_failure(host, fmus, block):
    proc = in_sandbox([host, *host_args(fmus, [block], 5)])
    assert proc.returncode == 1
    log = [line for line in proc.stderr.splitlines() if line.startswith("LOG ")]
    assert len(log) == 1, proc.stderr
    assert "fmi2Instantiate(a) returned NULL" in proc.stderr
    return log[0]


def test_an_unreadable_runtime_part_is_named(host, portable, tmp_path):
    fmus = broken_copy(portable, tmp_path, "structure",
                       lambda d: (d / "python" / "lib" / "python311.zip").unlink())
    line = one_line_failure(host, fmus, "structure")
    assert "python311.zip" in line and "cannot be read" in line and "python.cfg" in line


def test_a_glibc_older_than_the_runtime_needs_is_named(host, portable, tmp_path):
    def edit(d):
        cfg = d / "python.cfg"
        cfg.write_text("\n".join("glibc=9.99" if line.startswith("glibc=") else line
                                 for line in cfg.read_text().splitlines()) + "\n")
    line = one_line_failure(host, broken_copy(portable, tmp_path, "dac", edit), "dac")
    assert "needs glibc 9.99 or newer" in line and "this machine has glibc 2." in line


def test_the_runtime_file_states_the_floor():
    for b, path in PORTABLE.items():
        cfg = zipfile.ZipFile(path).read("binaries/linux64/python.cfg").decode()
        keys = dict(line.split("=", 1) for line in cfg.splitlines() if "=" in line)
        assert not keys["library"].startswith("/"), f"{b}: the runtime is not the carried one"
        assert keys["glibc"].startswith("2."), b
        carries_numpy = any(n.startswith("binaries/linux64/python/site-packages/numpy/")
                            for n in zipfile.ZipFile(path).namelist())
        assert ("cpu" in keys) == carries_numpy, b
        assert keys.get("cpu", "x86-64").startswith("x86-64"), b


@pytest.mark.parametrize("block", ["structure", "controller"])
def test_a_portable_fmu_in_a_host_running_the_same_python_uses_it(portable, reference, block):
    """fmpy in the venv (Python 3.11, numpy imported): the FMU joins this interpreter; its
    results are the lean FMU's, bit for bit."""
    ours = fmpy_replay(PORTABLE[block], *portable[block][3:], sine_inputs(portable[block][3], STEPS))
    assert np.array_equal(ours, reference[block])


def test_no_fmu_carries_scipy_and_each_is_within_20_mb():
    """The blocks' matrix exponential is the project's own (fmus/common/lti.py), so the carried
    runtime is numpy's at most: every portable FMU within the issue's 20 MB, zipped."""
    import zipfile
    fmus = list(PORTABLE.values())
    assert len(fmus) == 7 and all(f.is_file() for f in fmus)
    for fmu in fmus:
        assert fmu.stat().st_size <= 20e6, (fmu.name, fmu.stat().st_size)
        with zipfile.ZipFile(fmu) as z:
            assert not any("/site-packages/scipy" in n for n in z.namelist()), fmu.name
