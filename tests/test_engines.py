"""Third-party engines run the package: libcosim (libcosimpy 0.0.6) and ecos (ecospy 0.7.2).

Each engine runs the AZ system for 10 s with a 3-count position step, in its own
subprocess (a native crash must fail the test, not kill pytest), and its result
is compared with tests/jacobi_reference.py: the same FMUs loaded with fmpy in a
plain Jacobi loop at the same base step (1 ms), the controller at its 50 ms
step hint, with the engine's exchange rule and clock.

Tolerance: 1e-12 of each signal's largest magnitude.  Same FMUs, same parameter
values and the same call sequence give the same floating-point operations, so
the measured difference is zero; the margin only admits ulp-level noise.  It
is far below what a real master difference gives (see test_tolerance_separates):
a different exchange rule or an ignored step hint changes the signals by 5-65 %.
"""
import math
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

import jacobi_reference as jr
from antenna_servo.servo_package import build

ROOT = Path(__file__).resolve().parents[1]
STEP = 3 * 2 * math.pi / 2 ** 20          # 3 encoder counts [rad]
H = 0.001
N = 10_000                                # 10 s at 1 ms
TOL = 1e-12
COMPARED = ("motor.pressure", "structure.encoder_angle", "amplifier.valve_current",
            "controller.rate_command", "motor.bullgear_rate", "structure.encoder_rate",
            "structure.encoder_counts")
EL_CHECKS = {"motor.inertia": 0.664, "structure.bullgear_inertia": 8.7989e7,
             "amplifier.comp_pole_2": 84.01, "structure.mode_stiffness[1]": 22.61e9}
# engine -> the reference scheme it uses (measured: see module docstring)
SCHEME = {"libcosim": ("own-step", "ns"), "ecos": ("every-step", "float")}


def _cli(engine, package, csv, *extra):
    return [sys.executable, "-X", "faulthandler", "-m", "antenna_servo.servo_package.engines", engine, str(package), "--csv", str(csv), *extra]


def _probe_default_ssd(engine, root):
    """Load the default SystemStructure.ssd itself (expected to be refused)."""
    code = (f"from antenna_servo.servo_package import engines; engines.run_{engine}({str(root)!r}, 1, {{}}, "
            "('motor.pressure',))")
    return [sys.executable, "-X", "faulthandler", "-c", code]


def _make_probe(root, dest):
    """Engine variant with a LinearTransformation (x2) and a unit change (V -> mV) on
    dac.voltage -> amplifier.rate_command_voltage, to measure what each engine applies."""
    shutil.copytree(root, dest)
    ssd = dest / "resources/engines/az/SystemStructure.ssd"
    text = ssd.read_text()
    conn = ('startElement="dac" startConnector="voltage" endElement="amplifier" '
            'endConnector="rate_command_voltage" />')
    assert conn in text
    text = text.replace(conn, conn[:-3] + '><ssc:LinearTransformation factor="2.0" offset="0.0" />'
                        '</ssd:Connection>')
    amp_in = '<ssd:Connector name="rate_command_voltage" kind="input">\n            <ssc:Real unit="V" />'
    assert amp_in in text
    text = text.replace(amp_in, amp_in.replace('unit="V"', 'unit="mV"'))
    text = text.replace("<ssd:Units>", '<ssd:Units>\n    <ssc:Unit name="mV"><ssc:BaseUnit kg="1" '
                        'm="2" s="-3" A="-1" factor="0.001" /></ssc:Unit>')
    ssd.write_text(text)
    return dest


def _read_csv(path):
    data = np.genfromtxt(path, delimiter=",", names=True, deletechars="", dtype=float)
    return {name: np.atleast_1d(data[name]) for name in data.dtype.names}


@pytest.fixture(scope="module")
def runs(fmu_paths, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("engines")
    package = tmp / "antenna_servo.ssp"
    assert build.main(["--fmus", str(Path(fmu_paths["controller"]).parent), "--out", str(package)]) == 0
    root = tmp / "extracted"
    with zipfile.ZipFile(package) as z:
        z.extractall(root)
    probe = _make_probe(root, tmp / "probe")
    step_input = ["--input", f"controller.position_command={STEP!r}"]
    el_record = [a for n in EL_CHECKS for a in ("--record", n)]
    probe_record = ["--record", "dac.voltage", "--record", "amplifier.rate_command_voltage"]
    jobs = {}
    for engine in SCHEME:
        jobs[engine, "az"] = _cli(engine, package, tmp / f"{engine}_az.csv", "--stop-time", "10",
                                  *step_input)
        jobs[engine, "el"] = _cli(engine, package, tmp / f"{engine}_el.csv", "--set", "el",
                                  "--stop-time", "0.001", *el_record)
        jobs[engine, "probe"] = _cli(engine, probe, tmp / f"{engine}_probe.csv", "--stop-time",
                                     "0.005", *step_input, *probe_record)
        jobs[engine, "default"] = _probe_default_ssd(engine, root)
    procs = {k: subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                 text=True) for k, cmd in jobs.items()}
    # the fmpy references run while the engines do
    reference = {}
    for engine, (exchange, clock) in SCHEME.items():
        reference[engine] = jr.run(package, "az", N, H, {"controller.position_command": STEP},
                                   {"controller": 50}, exchange, clock, COMPARED)
    reference["no-hint"] = jr.run(package, "az", N, H, {"controller.position_command": STEP},
                                  {}, "own-step", "ns", COMPARED)
    results = {}
    for key, p in procs.items():
        out, err = p.communicate(timeout=300)
        results[key] = (p.returncode, out, err)
    return {"tmp": tmp, "results": results, "reference": reference}


def _ok(runs, engine, kind):
    rc, out, err = runs["results"][engine, kind]
    if rc != 0:
        tail = " | ".join(err.strip().splitlines()[-12:]) or "(no output)"
        pytest.fail(f"{engine} could not run the package ({kind}): exit {rc}: {tail}")
    return _read_csv(runs["tmp"] / f"{engine}_{kind}.csv")


@pytest.mark.parametrize("engine", SCHEME)
def test_engine_runs_the_az_step_like_the_fmpy_jacobi_loop(runs, engine):
    got = _ok(runs, engine, "az")
    times, ref = runs["reference"][engine]
    assert len(got["time"]) == N
    assert np.max(np.abs(got["time"] - np.array(times))) < 1e-9
    for name in COMPARED:
        r = np.array(ref[name])
        scale = np.max(np.abs(r))
        diff = np.max(np.abs(got[name] - r))
        assert diff <= TOL * scale, f"{engine} {name}: max |diff| {diff:.3e} vs scale {scale:.3e}"


@pytest.mark.parametrize("engine", SCHEME)
def test_the_step_response_is_a_real_response(runs, engine):
    got = _ok(runs, engine, "az")
    assert np.max(np.abs(got["motor.pressure"])) > 100.0          # psi: friction is overcome
    assert 2.0 <= np.max(got["structure.encoder_counts"]) <= 4.0  # moves to the 3-count step


@pytest.mark.parametrize("engine", SCHEME)
def test_tolerance_separates_a_different_master(runs, engine):
    """Against the reference that ignores the controller's 50 ms step hint (all blocks
    at 1 ms) the engine differs by far more than TOL: the hint was applied, and the
    comparison can fail."""
    got = _ok(runs, engine, "az")
    _, plain = runs["reference"]["no-hint"]
    for name in ("motor.pressure", "structure.encoder_angle"):
        r = np.array(plain[name])
        assert np.max(np.abs(got[name] - r)) > 1e-3 * np.max(np.abs(r)), name


@pytest.mark.parametrize("engine", SCHEME)
def test_engine_applies_the_el_set_of_its_variant(runs, engine):
    got = _ok(runs, engine, "el")
    for name, expected in EL_CHECKS.items():
        assert got[name][-1] == pytest.approx(expected, rel=1e-15), name


@pytest.mark.parametrize("engine", SCHEME)
def test_engine_applies_linear_transformations_but_not_units(runs, engine):
    got = _ok(runs, engine, "probe")
    volts, seen = got["dac.voltage"][-1], got["amplifier.rate_command_voltage"][-1]
    assert volts != 0.0
    # x2 from the LinearTransformation; a unit conversion V -> mV would add x1000
    assert seen == pytest.approx(2.0 * volts, rel=1e-15), f"{engine}: {seen} for {volts} V"


@pytest.mark.parametrize("engine, message", [("libcosim", r"startElement"),
                                             ("ecos", r"No element named")])
def test_engine_refuses_system_level_connections(runs, engine, message):
    """Why the package carries engine variants: measured on the default SSD."""
    rc, out, err = runs["results"][engine, "default"]
    assert rc != 0 and re.search(message, err), err[-500:]
