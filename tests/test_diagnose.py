"""Diagnosis from a field trace (studies/diagnose.py): the trace's limit-cycle signature, reading
a measured CSV, and an end-to-end fit on the Dask engine of a trace made by the co-simulation
with a known fault, measurement noise, another start phase and another length than the fit's."""
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from antenna_servo.studies import diagnose as dg
from antenna_servo.studies import signature as sg

ROOT = Path(__file__).resolve().parents[1]
SSP = ROOT / "build" / "antenna_servo.ssp"
STC = 53.48
NOISE = {"pressure": 5.0, "axis_rate": 2e-5, "valve_current": 2e-3, "encoder_counts": 0.0}


def noisy(trace, seed=0, scale=1.0):
    rng = np.random.default_rng(seed)
    return {k: (t, y + rng.normal(0.0, scale * NOISE[k], len(y)) if NOISE[k] else y)
            for k, (t, y) in trace.items()}


@pytest.fixture(scope="module")
def traces(fmu_paths):
    """A nominal and a static-friction +20 % trace: 40 s, kept from 13.7 s (the fit runs 26 s
    from 6 s); noise is added by the tests."""
    nominal = dg.simulate_trace(SSP, "az", {}, 40.0, start=13.7)
    faulty = dg.simulate_trace(SSP, "az", {"motor.static_friction": 1.2 * STC}, 40.0, start=13.7)
    return {"nominal": nominal, "faulty": faulty}


def test_signature_does_not_depend_on_start_phase_length_or_noise(traces):
    full = sg.signature(traces["nominal"])
    t, _ = traces["nominal"]["pressure"]
    later = {k: (tt[tt >= 16.0], y[tt >= 16.0]) for k, (tt, y) in traces["nominal"].items()}
    for other in (sg.signature(later), sg.signature(noisy(traces["nominal"]))):
        assert other["period"] == pytest.approx(full["period"], rel=0.02)
        for name in ("pressure", "axis_rate", "valve_current"):
            p2p = full[f"{name}_max"] - full[f"{name}_min"]
            assert other[f"{name}_max"] == pytest.approx(full[f"{name}_max"], abs=0.05 * p2p)
            assert other[f"{name}_min"] == pytest.approx(full[f"{name}_min"], abs=0.05 * p2p)
    # the fault is visible: static friction +20 % (84 psi) lifts the mean cycle's peak pressure
    faulty = sg.signature(traces["faulty"])
    assert faulty["pressure_max"] - full["pressure_max"] > 40


def test_too_short_and_too_noisy_traces_say_so(traces):
    short = {k: (t[t < 22.0], y[t < 22.0]) for k, (t, y) in traces["nominal"].items()}
    with pytest.raises(sg.SignatureError, match="too short to decide"):
        sg.signature(short)
    with pytest.raises(sg.SignatureError, match="too noisy to decide"):
        sg.signature(noisy(traces["nominal"], scale=30.0))


def test_trace_csv_with_units_and_the_command_line_errors(traces, tmp_path):
    t, p = traces["nominal"]["pressure"]
    _, w = traces["nominal"]["axis_rate"]
    path = tmp_path / "trace.csv"
    path.write_text("time [ms],pressure [psi],axis_rate [mdeg/s]\n" + "".join(
        f"{a * 1e3:.3f},{b:.6f},{c * 1e3:.9f}\n" for a, b, c in zip(t, p, w)))
    tr = dg.read_trace(path)
    np.testing.assert_allclose(tr["pressure"][0], t, atol=1e-6)
    np.testing.assert_allclose(tr["axis_rate"][1], w, rtol=1e-6, atol=1e-12)
    bad = tmp_path / "bad.csv"
    bad.write_text("time [s],pressure [V]\n0,1\n1,2\n2,3\n")
    short = tmp_path / "short.csv"
    short.write_text("time [s],pressure [psi]\n" + "".join(
        f"{a:.3f},{b:.3f}\n" for a, b in zip(t[t < 22.0], p[t < 22.0])))
    cases = [([str(SSP), str(bad)], 4, "bad.csv: column 'pressure': unit 'V'"),
             ([str(SSP), str(tmp_path / "none.csv")], 3, "none.csv: no such file"),
             ([str(SSP), str(short)], 20, "too short to decide"),
             ([str(SSP), str(path), "--parameters", "motor.viscosity"], 2, "unknown motor.viscosity")]
    for args, code, text in cases:
        r = subprocess.run([sys.executable, "-m", "antenna_servo", "diagnose", *args],
                           capture_output=True, text=True, cwd=ROOT)
        assert r.returncode == code, (args, r.stderr)
        assert text in r.stderr and "Traceback" not in r.stderr
        assert len(r.stderr.strip().splitlines()) == 1


@pytest.fixture(scope="module")
def diagnoser(fmu_paths):
    d = dg.Diagnoser(SSP, ["motor.static_friction"], workers=2, samples=6, iterations=1,
                     stop_time=26.0, start=6.0, output_interval=0.002)
    yield d
    d.close()


@pytest.mark.parametrize("name, truth, verdict", [("faulty", 1.2 * STC, "out of tolerance"),
                                                  ("nominal", STC, "in tolerance")])
def test_diagnosis_finds_the_static_friction(traces, diagnoser, name, truth, verdict):
    """Stated tolerance (docs/studies.md): the estimate within 5 % of the true static friction."""
    d = diagnoser.diagnose(noisy(traces[name], seed=3))
    est = d.estimate["motor.static_friction"]
    assert est == pytest.approx(truth, rel=0.05)
    assert d.verdicts["motor.static_friction"].startswith(verdict)
    assert 0 < d.sigma["motor.static_friction"] < 0.05 * truth
    assert {r["stage"] for r in d.runs} >= {"jacobian"}     # the local refinement ran
    assert sum(r["status"] == "ok" for r in d.runs) >= 2
