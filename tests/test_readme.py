"""README.md as a new user types it: every ```sh and ```python block, in order, in one empty
folder, with the checkout's venv first on PATH (what `. .venv/bin/activate` does), as the README
says to run them.  Nothing is prepared there: the README's own first block builds the FMUs and
the package into that folder's build/, and every later block uses what the earlier ones made.

A block preceded by `<!-- readme-test: in the checkout -->` runs in the checkout instead (the
make targets; `..., but not make test (...)` leaves out its `make test` line, the suite this
test is part of); one preceded by `<!-- readme-test: needs TOOL -->` is skipped, naming the block
and the tool, only when TOOL is not on PATH.  Each block must exit 0, print what EXPECT says it
prints, and leave nothing on stderr that a user should not see (tracebacks, engine debug logs,
Dask's own log).  A block without an entry in EXPECT, or an entry no block matches, fails: the
README and this test change together.  The blocks depend on each other in order, so run the
whole file, not one block alone.
"""
import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from fmus_for_tests.fixtures import ROOT

README = ROOT / "README.md"
VENV_BIN = Path(sys.executable).parent
FENCE = re.compile(r"(?:<!-- readme-test: (?P<mark>[^>]*?) -->\n)?^```(?P<lang>sh|python)\n"
                   r"(?P<body>.*?)^```", re.S | re.M)
# never on a user's screen: a traceback, libcosim/ecos debug lines, Dask's own log
NOISE = re.compile(r"Traceback|\[debug\]|leaked semaphore|8787|distributed\.|nanny", re.I)


def _number(pattern, text):
    m = re.search(pattern, text)
    assert m, f"no match for {pattern!r} in:\n{text}"
    return float(m.group(1))


def _make_run(out, folder):
    assert "limit cycle over the last half" in out
    assert 600 < _number(r"pressure\s+peak-to-peak ([\d.]+) psi", out) < 1200
    assert (ROOT / "results" / "limit_cycle_az.png").stat().st_size > 10_000


def _installed_tool(out, folder):
    assert (folder / "build" / "fmus" / "structure.fmu").is_file()
    with zipfile.ZipFile(folder / "build" / "fmus3" / "structure.fmu") as z:    # --fmi 3
        assert b'fmiVersion="3.0"' in z.read("modelDescription.xml")
    assert "built build/antenna_servo.ssp" in out
    # the paper's AZ friction limit cycle: ~870 psi peak-to-peak, period ~4.6 s
    assert 600 < _number(r"pressure\s+peak-to-peak ([\d.]+) psi", out) < 1200
    assert 4.0 < _number(r"period \(mean crossings of pressure\): ([\d.]+) s", out) < 5.5
    assert (folder / "bode.png").stat().st_size > 10_000 and "gain margin" in out
    assert "base 2.5 ms" in out and "Gauss-Seidel order" in out
    assert all(name in out for name in ("grid", "montecarlo", "sensitivity"))
    assert re.search(r"^antenna-servo \d+\.\d+", out, re.M)


def _snippet(out, folder):
    for engine in ("libcosim", "ecos"):
        value = _number(rf"{engine}: pressure \[?(-?[\d.e+-]+)", out)
        assert abs(value) > 10, f"{engine}: pressure {value} psi: the step did not act"
    assert len(out.splitlines()) == 2, out     # the two results, no engine log


def _engines_cli(out, folder):
    assert "libcosim: 10000 steps" in out and "ecos: 10000 steps" in out
    swings = re.findall(r"pressure\s+\S+\s+psi\s+\(peak-to-peak ([\d.]+)\)", out)
    assert len(swings) == 2 and all(float(s) > 100 for s in swings), out
    assert (folder / "libcosim_az.csv").is_file() and (folder / "ecos_el.csv").is_file()


def _ecos_tool(out, folder):
    rows = (folder / "az.csv").read_text().splitlines()
    assert "motor::pressure" in rows[0] and len(rows) == 1001      # 1 s at 1 ms and a header


def _orchestrator(out, folder):
    assert (folder / "out.png").stat().st_size > 10_000 and (folder / "out.csv").is_file()
    assert re.search(r"^motor\.inertia\s+1\s+ft\.lbf\.s2\s+\[paper\]", out, re.M)
    gain = next(line for line in out.splitlines() if line.startswith("amplifier.comp_gain"))
    assert "[derived]" in gain and "7.683" in gain


def _compare(out, folder):
    shown = re.findall(r"^  (\S+)\s+swapped \(", out, re.M)
    assert shown[0] == "motor.pressure" and "motor.stuck" not in shown, out
    assert (folder / "compare.png").stat().st_size > 10_000


def _variant(out, folder):
    assert "built build/fmus/variants/valve_lab.fmu: fits valve's interface" in out
    assert 300 < _number(r"pressure\s+peak-to-peak ([\d.]+) psi", out) < 1500


def _study(out, folder):
    assert "study 'montecarlo-tolerances' (monte-carlo): 20 runs" in out
    assert "2 runs: 0 already done, 2 run now (2 ok, 0 failed)" in out
    assert (folder / "results" / "studies" / "friction" / "runs.csv").is_file()


# (a text only that block holds, the check of its output and folder)
EXPECT = [
    ("make run", _make_run),
    ("antenna-servo build-fmus", _installed_tool),
    ("zipfile.ZipFile(\"build/antenna_servo.ssp\").extractall(\"servo\")", _snippet),
    ("servo_package.engines libcosim", _engines_cli),
    ("antenna-servo ecos-tool", _ecos_tool),
    ("--parameter-set el --component amplifier", _orchestrator),
    ("antenna-servo compare", _compare),
    ("fmus.variant table", _variant),
    ("--example montecarlo", _study),
]


def _blocks():
    found = []
    for m in FENCE.finditer(README.read_text(encoding="utf-8")):
        body = m.group("body")
        checks = [check for key, check in EXPECT if key in body]
        found.append((m.group("lang"), (m.group("mark") or "").strip(), body, checks))
    return found


BLOCKS = _blocks()


def test_every_block_has_one_check_and_every_check_a_block():
    assert [len(checks) for *_, checks in BLOCKS] == [1] * len(BLOCKS), \
        [body.splitlines()[0] for *_, body, checks in BLOCKS if len(checks) != 1]
    used = [c for *_, checks in BLOCKS for c in checks]
    assert sorted(c.__name__ for c in used) == sorted(c.__name__ for _, c in EXPECT)


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    return tmp_path_factory.mktemp("readme")


def _env():
    env = dict(os.environ, VIRTUAL_ENV=str(VENV_BIN.parent), PYTHONDONTWRITEBYTECODE="1")
    env["PATH"] = os.pathsep.join([str(VENV_BIN), env.get("PATH", "")])
    env.pop("PYTHONPATH", None)              # nothing from the checkout but the venv
    return env


@pytest.mark.parametrize("lang,mark,body,checks", BLOCKS,
                         ids=[f"{i:02d}-{b[2].split()[0]}" for i, b in enumerate(BLOCKS)])
def test_readme_block_runs_as_typed(lang, mark, body, checks, folder):
    if mark.startswith("needs "):
        tool = mark.split(None, 1)[1]
        if shutil.which(tool) is None:
            pytest.skip(f"README block '{body.splitlines()[0]}' needs {tool}, not installed")
    cwd = ROOT if mark.startswith("in the checkout") else folder
    if "but not make test" in mark:
        body = "\n".join(line for line in body.splitlines() if not line.startswith("make test"))
    if lang == "python":
        script = folder / "readme_snippet.py"
        script.write_text(body, encoding="utf-8")
        cmd = [str(VENV_BIN / "python"), str(script)]
    else:
        cmd = ["bash", "-e", "-o", "pipefail", "-c", body]
    p = subprocess.run(cmd, cwd=cwd, env=_env(), capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, f"exit {p.returncode}\n{body}\n--- stdout\n{p.stdout}\n--- stderr\n{p.stderr}"
    noise = [line for line in p.stderr.splitlines() if NOISE.search(line)]
    assert not noise, "\n".join(noise)
    checks[0](p.stdout + p.stderr, folder)
