"""The `antenna-servo` command: installed from a wheel into a fresh venv and run from another
folder, its dispatch to the modules, and --log-level showing the FMUs' own messages.

The installed-tool test builds a wheel of the checkout, installs it (no dependencies) into a new
venv that reuses the project venv's pinned packages, and runs the console script from an empty
folder: nothing may come from the checkout.  FMUs and package built there must be byte-identical
to the checkout's build (both builders are deterministic) except for the runtime file each FMU's
native layer carries (binaries/linux64/python.cfg), which names the Python that built it: there,
the fresh venv.  The run must give the same CSV as the checkout's `python -m antenna_servo.orchestrator run`.
"""
import os
import shutil
import subprocess
import sys
import sysconfig
import io
import tomllib
import zipfile
from pathlib import Path

import pytest

from antenna_servo.fmus.blocks import NAMES
from fmus_for_tests.fixtures import FMU_DIR, ROOT, nan_source_fmu, source_package  # noqa: F401

BLOCKS = NAMES
RUN = ["--parameter-set", "az", "--stop-time", "2", "--input", "position_command=step:3counts@0"]
IGNORED = shutil.ignore_patterns(".venv", "build", ".setuptools-build", "dist", "results", ".git", "__pycache__", "*.egg-info",
                                 ".pytest_cache", "dask-worker-space")


def _version():
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]


@pytest.fixture(scope="module")
def installed(tmp_path_factory, fmu_paths):
    """(console script, python, empty working folder) of a wheel installed into a fresh venv."""
    tmp = tmp_path_factory.mktemp("installed")
    src = tmp / "src"
    shutil.copytree(ROOT, src, ignore=IGNORED)      # a clean tree: the wheel build writes .setuptools-build/
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
                    "-q", "-w", str(tmp / "dist"), str(src)], check=True, capture_output=True)
    wheel, = (tmp / "dist").glob("antenna_servo-*.whl")
    # setuptools builds in its own folder: build/ is the FMUs' and the package's (setup.cfg)
    assert not (src / "build").exists() and (src / ".setuptools-build" / "lib").is_dir()
    venv = tmp / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    py = venv / "bin" / "python"
    purelib = subprocess.run([py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                             check=True, capture_output=True, text=True).stdout.strip()
    # the pinned dependencies come from the project venv: a plain path entry, so its .pth files
    # (the editable install of the checkout among them) are not processed
    Path(purelib, "_project_deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps",
                    "-q", str(wheel)], check=True, capture_output=True)
    work = tmp / "work"
    work.mkdir()
    return venv / "bin" / "antenna-servo", py, work


def test_an_editable_install_is_a_path_entry_and_prints_no_banner(tmp_path):
    """pip install -e: setuptools' own editable wheel, every warning shown (pip shows them)."""
    src = tmp_path / "src"
    shutil.copytree(ROOT, src, ignore=IGNORED)
    code = "import sys, setuptools.build_meta as b; print(b.build_editable(sys.argv[1]))"
    p = subprocess.run([sys.executable, "-W", "always", "-c", code, str(tmp_path / "dist")],
                       cwd=src, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    said = p.stdout + p.stderr
    assert "Please be careful with folders" not in said and "meta path finder" not in said
    with zipfile.ZipFile(tmp_path / "dist" / p.stdout.split()[-1]) as z:
        pth, = [n for n in z.namelist() if n.endswith(".pth")]
        assert z.read(pth).decode().strip() == str(src)


RUNTIME_FILE = "binaries/linux64/python.cfg"


def _members(data):
    with zipfile.ZipFile(io.BytesIO(data)) as z:
        return {i.filename: z.read(i) for i in z.infolist()}


def _same_build(ours, theirs, python):
    """Archives (an FMU, or a package of FMUs) equal member by member, but for the FMUs'
    runtime files, which must name `python` (ours) and differ only there."""
    a, b = _members(ours), _members(theirs)
    assert sorted(a) == sorted(b)
    for name in a:
        if name.endswith(".fmu"):
            _same_build(a[name], b[name], python)
        elif name == RUNTIME_FILE:
            assert f"executable={python}" in a[name].decode(), a[name].decode()
        else:
            assert a[name] == b[name], name


def _run(cmd, cwd, *args):
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "ANTENNA_SERVO_BUILD")}
    p = subprocess.run([str(cmd), *map(str, args)], cwd=cwd, capture_output=True, text=True,
                       env=env, timeout=600)
    return p.returncode, p.stdout, p.stderr


def test_installed_tool_builds_and_runs_from_another_folder(installed, tmp_path):
    tool, py, work = installed
    code, out, err = _run(py, work, "-c", "from antenna_servo import orchestrator, fmus, ssp, validation; "
                          "print(orchestrator.__file__, fmus.__file__, ssp.__file__)")
    assert code == 0, err
    assert str(ROOT) not in out and out.count(str(py.parents[1])) == 3
    code, out, err = _run(tool, work, "--version")
    assert (code, out.strip()) == (0, f"antenna-servo {_version()}"), err

    code, out, err = _run(tool, work, "build-fmus")
    assert code == 0, err
    for block in BLOCKS:
        _same_build((work / "build/fmus" / f"{block}.fmu").read_bytes(),
                    (FMU_DIR / f"{block}.fmu").read_bytes(), py)
    code, out, err = _run(tool, work, "build-ssp")
    assert code == 0, err
    built = work / "build/antenna_servo.ssp"
    _same_build(built.read_bytes(), (ROOT / "build/antenna_servo.ssp").read_bytes(), py)
    # the example studies come with the wheel and are found by name
    code, out, err = _run(tool, work, "sweep", built, "--example", "monte_carlo", "--check")
    assert code == 0 and "study 'montecarlo-tolerances' (monte-carlo): 20 runs" in out, err

    code, out, err = _run(tool, work, "run", built, *RUN, "--csv", "out.csv", "--summary")
    assert code == 0, err
    assert "step chosen: base 2.5 ms" in out and "peak-to-peak" in out
    ref = tmp_path / "ref.csv"
    p = subprocess.run([sys.executable, "-m", "antenna_servo.orchestrator", "run", built, *RUN, "--csv", ref,
                        "--quiet"], cwd=ROOT, capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    rows = (work / "out.csv").read_text().splitlines()
    assert len(rows) == 202 and rows == ref.read_text().splitlines()


def test_installed_tool_dispatches_help_and_usage_errors(installed):
    tool, _, work = installed
    code, out, _ = _run(tool, work, "--help")
    assert code == 0
    for command in ("build-fmus", "build-ssp", "plan", "check", "run", "sweep", "validate", "bench",
                    "linearize"):
        assert f"\n  {command} " in out
    code, out, _ = _run(tool, work, "run", "--help")
    assert code == 0 and "usage: antenna-servo run" in out and "--log-level" in out
    code, out, _ = _run(tool, work, "sweep", "--help")
    assert code == 0 and "usage: antenna-servo sweep" in out and "--study" in out
    for command, option in (("validate", "--out"), ("bench", "--only"), ("build-ssp", "--fmus"),
                            ("linearize", "--step")):
        code, out, _ = _run(tool, work, command, "--help")
        assert code == 0 and f"usage: antenna-servo {command}" in out and option in out
    code, _, err = _run(tool, work, "simulate")
    assert code == 2 and "invalid choice: 'simulate'" in err
    code, _, err = _run(tool, work, "plan", "missing.ssp")
    assert code == 3 and err.strip() == "error: missing.ssp: file not found"


@pytest.mark.parametrize("level,warning,info", [("error", False, False), ("warning", True, False),
                                                ("info", True, True)])
def test_log_level_shows_the_fmus_own_messages(tmp_path, nan_source_fmu, level, warning, info):
    pkg = source_package(tmp_path / "p", nan_source_fmu, mode=2)
    p = subprocess.run([sys.executable, "-m", "antenna_servo", "--log-level", level, "run", pkg,
                        "--stop-time", "1"], cwd=ROOT, capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert ("warning: source: nan_source: passed t=0.5" in p.stderr) == warning
    assert ("info: source: nan_source: level 0.1 mA, mode 2.0" in p.stderr) == info


# ------------------------------------------------------------------ small usability points
def _cli(*args, module="antenna_servo.orchestrator"):
    p = subprocess.run([sys.executable, "-m", module, *map(str, args)], cwd=ROOT,
                       capture_output=True, text=True, timeout=300)
    return p.returncode, p.stdout, p.stderr


def test_bench_help_prints_help_without_benchmarking():
    code, out, err = _cli("--help", module="antenna_servo.bench")
    assert code == 0, err
    assert out.startswith("usage: python -m antenna_servo.bench") and "--only" in out and "==" not in out


def test_a_bare_run_prints_its_summary():
    ssp = ROOT / "build/antenna_servo.ssp"
    code, out, err = _cli("run", ssp, "--stop-time", "1", "--input", "position_command=step:3counts@0")
    assert code == 0, err
    assert "1 s simulated" in out and "step chosen: base 2.5 ms" in out and "peak-to-peak" in out


@pytest.mark.parametrize("option,value", [("--parameter", "motor.inertia"), ("--swap", "valve"),
                                          ("--input", "position_command")])
def test_a_missing_equals_sign_is_a_usage_error(option, value):
    code, _, err = _cli("run", ROOT / "build/antenna_servo.ssp", "--stop-time", "0.1", option, value)
    assert code == 2
    assert err.strip() == f"error: {option} '{value}': expected NAME=VALUE"


def test_messages_name_the_package_member_not_its_temporary_copy(tmp_path):
    import zipfile
    src = ROOT / "build/antenna_servo.ssp"
    bad = tmp_path / "bad.ssp"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(bad, "w") as zout:
        for info in zin.infolist():
            data = zin.read(info)
            if info.filename == "resources/valve.fmu":
                data = b"not a zip archive"
            zout.writestr(info.filename, data)
    code, _, err = _cli("check", bad)
    assert code == 4
    assert err.startswith(f"error: resources/valve.fmu in {bad}: not a valid zip archive")
    from antenna_servo.fmi.archive import cache_root
    assert str(cache_root()) not in err and "/tmp/" not in err.replace(str(tmp_path), "")
    assert err.count("\n") == 1
