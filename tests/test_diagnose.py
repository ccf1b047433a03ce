"""Diagnosis from a field trace (studies/diagnose.py, diagnose_fit.py, signature.py): the trace's
limit-cycle signature, reading a measured CSV, and end-to-end fits on the Dask engine of traces
made by the co-simulation with known faults (static friction +20 %, a 150 psi bias torque, a
0.05 mA valve deadband), with measurement noise, another start phase, another sampling and
another length than the fit's runs.  Each fit estimates the faulty parameter and one plausible
confounder; the six-parameter default runs in `make bench` (bench/diagnosis.py).

Tolerances stated in docs/studies.md: static friction within 5 %, bias within 10 psi
(1.27 ft.lbf), deadband within 0.01 mA of the injected value, and every injected value within
3 sigma of its estimate (the uncertainties are not too small)."""
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from antenna_servo.studies import diagnose as dg
from antenna_servo.studies import signature as sg

ROOT = Path(__file__).resolve().parents[1]
SSP = ROOT / "build" / "antenna_servo.ssp"
STC, V12 = 53.48, 1.528 / 12.0
NOISE = {"pressure": 5.0, "axis_rate": 2e-5, "valve_current": 2e-3, "encoder_counts": 0.0}
FAULTS = {"nominal": {}, "static": {"motor.static_friction": 1.2 * STC},
          "bias": {"motor.bias_torque": 150 * V12}, "deadband": {"valve.deadband": 0.05}}
TRACE = (30.0, 7.3, 0.002)          # stop, kept from, sampling [s]; the fit's runs: 5 s .. , 5 ms


def noisy(trace, seed=0, scale=1.0, signals=("pressure",)):
    rng = np.random.default_rng(seed)
    return {k: (t, y + rng.normal(0.0, scale * NOISE[k], len(y)) if NOISE[k] else y)
            for k, (t, y) in trace.items() if k in signals}


@pytest.fixture(scope="module")
def client(fmu_paths):
    from antenna_servo.studies.execute import start_client
    c, cluster = start_client(workers=2)
    yield c
    c.close()
    cluster.close()


@pytest.fixture(scope="module")
def friction_fit(client):
    """Static friction and its plausible confounder, the bias (both move the pressure peaks)."""
    d = dg.Diagnoser(SSP, ["motor.static_friction", "motor.bias_torque"], client=client,
                     samples=2, iterations=1, stop_time=26.0)
    yield d
    d.close()


@pytest.fixture(scope="module")
def traces(friction_fit):
    """The four traces, made in parallel on the cluster."""
    out = friction_fit.traces([(v, *TRACE) for v in FAULTS.values()])
    return dict(zip(FAULTS, out))


def test_signature_does_not_depend_on_start_phase_length_or_noise(traces):
    full = sg.signature(traces["nominal"])
    later = {k: (tt[tt >= 12.0], y[tt >= 12.0]) for k, (tt, y) in traces["nominal"].items()}
    for other in (sg.signature(later), sg.signature(noisy(traces["nominal"]))):
        assert other["period"] == pytest.approx(full["period"], rel=0.02)
        for k in sg.PRESSURE_FEATURES[1:5]:
            assert other[k] == pytest.approx(full[k], abs=10.0), k
    # the faults are visible where the physics puts them: static friction +20 % (84 psi) raises
    # the break-away peaks, not the plateaus; the bias shifts peaks and plateaus alike (the
    # asymmetry); the deadband lengthens the cycle (the valve must travel through it)
    f, b, d = (sg.signature(traces[k]) for k in ("static", "bias", "deadband"))
    assert f["pressure_peak_hi"] - full["pressure_peak_hi"] > 50
    assert full["pressure_peak_lo"] - f["pressure_peak_lo"] > 50
    assert abs(f["pressure_level_hi"] - full["pressure_level_hi"]) < 40
    for k in sg.PRESSURE_FEATURES[1:5]:
        assert b[k] - full[k] == pytest.approx(150, abs=40), k
    assert d["period"] > full["period"] + 0.4


def test_too_short_and_too_noisy_traces_say_so(traces):
    short = {k: (t[t < 20.0], y[t < 20.0]) for k, (t, y) in traces["nominal"].items()}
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
        f"{a:.3f},{b:.3f}\n" for a, b in zip(t[t < 20.0], p[t < 20.0])))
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


def _honest(d, truth):
    """Every injected value within 3 sigma of its estimate, and sigma > 0."""
    for n, v in truth.items():
        assert 0 < d.sigma[n], n
        assert abs(d.estimate[n] - v) <= 3 * d.sigma[n], (n, d.estimate[n], v, d.sigma[n])


@pytest.mark.parametrize("name", ["static", "bias", "nominal"])
def test_diagnosis_of_friction_and_bias(traces, friction_fit, name):
    truth = {"motor.static_friction": STC, "motor.bias_torque": 0.0, **FAULTS[name]}
    d = friction_fit.diagnose(noisy(traces[name], seed=3))
    est = d.estimate
    assert est["motor.static_friction"] == pytest.approx(truth["motor.static_friction"], rel=0.05)
    assert est["motor.bias_torque"] == pytest.approx(truth["motor.bias_torque"], abs=10 * V12)
    _honest(d, truth)
    fault = next(iter(FAULTS[name]), None)
    for n in d.names:
        assert d.verdicts[n].startswith("out of tolerance" if n == fault else "in tolerance"), \
            (n, d.verdicts[n])
    assert not d.pairs                      # peaks and asymmetry separate the two
    assert {r["stage"] for r in d.runs} >= ({"jacobian"} if name != "nominal" else set())


def test_diagnosis_of_the_valve_deadband(traces, client):
    """The deadband against its physical kin, the spool's hysteresis (both lost motion between
    current and flow): the deadband lengthens the cycle, a hysteresis of the same width hardly
    does (docs/studies.md), so the deadband is found and the hysteresis is not mistaken for it."""
    d = dg.Diagnoser(SSP, ["valve.deadband", "valve.hysteresis"], client=client, samples=2,
                     iterations=1)
    try:
        dd = d.diagnose(noisy(traces["deadband"], seed=5))
    finally:
        d.close()
    assert dd.estimate["valve.deadband"] == pytest.approx(0.05, abs=0.01)
    _honest(dd, {"valve.deadband": 0.05, "valve.hysteresis": 0.0})
    assert dd.verdicts["valve.deadband"].startswith("out of tolerance by +0.0")
    assert {r["stage"] for r in dd.runs} >= {"global", "jacobian", "refine"}
