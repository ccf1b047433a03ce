"""Diagnosis from a field trace (studies/diagnose.py, diagnose_fit.py, signature.py): the trace's
limit-cycle signature, reading a measured CSV, and end-to-end fits on the Dask engine of traces
made by the co-simulation with known faults (static friction +20 % with a 150 psi bias torque,
a 0.05 mA valve deadband), with measurement noise, another start phase, another sampling and
another length than the fit's runs.  Each fit estimates the faulty parameters and the valve
hysteresis, the confounder a pressure-only trace sees worst (its true value 0); the
six-parameter default runs in `make bench` (bench/diagnosis.py).

Tolerances stated in docs/studies.md: static friction within 5 %, bias within 10 psi
(1.27 ft.lbf), deadband within 0.01 mA of the injected value; every true value within 3 sigma
of its estimate (the uncertainties are not too small); no parameter at its nominal value
declared out of tolerance; the faults declared out of tolerance."""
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
FAULTS = {"nominal": {},
          "static_bias": {"motor.static_friction": 1.2 * STC, "motor.bias_torque": 150 * V12},
          "deadband": {"valve.deadband": 0.05}}
FRICTION = ["motor.static_friction", "motor.bias_torque", "valve.hysteresis"]
VALVE = ["valve.deadband", "valve.hysteresis"]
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
    """Static friction, the bias (both move the pressure peaks) and the valve hysteresis; one
    Diagnoser for the faulty and the nominal trace, so they share the global search's runs."""
    d = dg.Diagnoser(SSP, FRICTION, client=client, samples=2, iterations=1, stop_time=26.0)
    yield d
    d.close()


@pytest.fixture(scope="module")
def valve_fit(client):
    """The deadband against its physical kin, the spool's hysteresis (both lost motion between
    current and flow).  Its fixed window lets the short trace's fit share the global runs."""
    d = dg.Diagnoser(SSP, VALVE, client=client, samples=2, iterations=1, stop_time=29.0)
    yield d
    d.close()


@pytest.fixture(scope="module")
def traces(friction_fit):
    """The three traces, made in parallel on the cluster."""
    out = friction_fit.traces([(v, *TRACE) for v in FAULTS.values()])
    return dict(zip(FAULTS, out))


def test_signature_does_not_depend_on_start_phase_length_or_noise(traces):
    full = sg.signature(traces["nominal"])
    later = {k: (tt[tt >= 12.0], y[tt >= 12.0]) for k, (tt, y) in traces["nominal"].items()}
    for other in (sg.signature(later), sg.signature(noisy(traces["nominal"]))):
        assert other["period"] == pytest.approx(full["period"], rel=0.02)
        for k in sg.PRESSURE_FEATURES[1:5]:
            assert other[k] == pytest.approx(full[k], abs=10.0), k
    # the faults are visible where the physics puts them: the bias shifts peaks and plateaus
    # alike, by its 150 psi (the asymmetry); static friction +20 % (84 psi) moves the
    # break-away peaks apart, not the plateaus; the deadband lengthens the cycle (the valve
    # must travel through it)
    f, d = (sg.signature(traces[k]) for k in ("static_bias", "deadband"))
    for k in sg.PRESSURE_FEATURES[3:5]:
        assert f[k] - full[k] == pytest.approx(150, abs=40), k
    shift = {k: f[f"pressure_{k}_hi"] - full[f"pressure_{k}_hi"] for k in ("peak", "level")}
    lower = {k: f[f"pressure_{k}_lo"] - full[f"pressure_{k}_lo"] for k in ("peak", "level")}
    assert (shift["peak"] + lower["peak"]) / 2 == pytest.approx(150, abs=40)
    assert (shift["peak"] - lower["peak"]) / 2 == pytest.approx(84, abs=30)
    assert abs(shift["level"] - lower["level"]) / 2 < 30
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
             ([str(SSP), str(tmp_path / "none.csv")], 3, "none.csv: file not found"),
             ([str(SSP), str(short)], 20, "too short to decide"),
             ([str(SSP), str(path), "--parameters", "motor.viscosity"], 2, "unknown motor.viscosity")]
    for args, code, text in cases:
        r = subprocess.run([sys.executable, "-m", "antenna_servo", "diagnose", *args],
                           capture_output=True, text=True, cwd=ROOT)
        assert r.returncode == code, (args, r.stderr)
        assert text in r.stderr and "Traceback" not in r.stderr
        assert len(r.stderr.strip().splitlines()) == 1


def _honest(d, truth):
    """Every true value within 3 sigma of its estimate, and sigma > 0."""
    for n, v in truth.items():
        assert 0 < d.sigma[n], n
        assert abs(d.estimate[n] - v) <= 3 * d.sigma[n], (n, d.estimate[n], v, d.sigma[n])


def _verdicts(d, faults):
    """The faults out of tolerance; no parameter at its nominal value out of tolerance."""
    for n in d.names:
        if n in faults:
            assert d.verdicts[n].startswith("out of tolerance by"), (n, d.verdicts[n])
        else:
            assert not d.verdicts[n].startswith("out of tolerance"), (n, d.verdicts[n])


def _truth(names, faults):
    return {n: faults.get(n, dg.PARAMETERS[n][0]) for n in names}


@pytest.mark.parametrize("name", ["static_bias", "nominal"])
def test_diagnosis_of_friction_and_bias(traces, friction_fit, name):
    """Static friction +20 % with the DSS-14's 150 psi bias: both found, and the hysteresis
    (which a pressure trace hardly sees, and the fit's jitter once read as 0.046 mA out of
    tolerance) not declared out of tolerance.  The nominal trace: the frictions in tolerance."""
    truth = _truth(FRICTION, FAULTS[name])
    d = friction_fit.diagnose(noisy(traces[name], seed=3))
    est = d.estimate
    assert est["motor.static_friction"] == pytest.approx(truth["motor.static_friction"], rel=0.05)
    assert est["motor.bias_torque"] == pytest.approx(truth["motor.bias_torque"], abs=10 * V12)
    _honest(d, truth)
    _verdicts(d, FAULTS[name])
    if name == "nominal":
        for n in ("motor.static_friction", "motor.bias_torque"):
            assert d.verdicts[n] == "in tolerance", (n, d.verdicts[n])
    assert not d.pairs                      # peaks and asymmetry separate the two
    assert {r["stage"] for r in d.runs} >= {"global-physics", "profile"}


def test_diagnosis_of_the_valve_deadband(traces, valve_fit):
    """The deadband lengthens the cycle, a hysteresis of the same width hardly does
    (docs/studies.md), so the deadband is found and the hysteresis is not mistaken for it."""
    dd = valve_fit.diagnose(noisy(traces["deadband"], seed=5))
    assert dd.estimate["valve.deadband"] == pytest.approx(0.05, abs=0.01)
    _honest(dd, _truth(VALVE, FAULTS["deadband"]))
    _verdicts(dd, FAULTS["deadband"])
    assert {r["stage"] for r in dd.runs} >= {"global", "jacobian", "refine"}


def test_a_short_noisy_trace_leaves_the_valve_undetermined(traces, valve_fit):
    """Three cycles of the nominal trace with 60 psi of noise (just inside what the signature
    accepts): the valve's lost motion, whose deadband the long trace above resolves to better
    than its 0.01 mA tolerance, is now said to be undetermined, not in or out of tolerance."""
    t, p = traces["nominal"]["pressure"]
    keep = t < 26.0
    rng = np.random.default_rng(11)
    short = {"pressure": (t[keep], p[keep] + rng.normal(0.0, 12 * NOISE["pressure"], keep.sum()))}
    d = valve_fit.diagnose(short)
    assert d.measured["cycles"] == 3
    _honest(d, _truth(VALVE, {}))
    assert d.verdicts["valve.hysteresis"].startswith("undetermined: +-"), d.verdicts
    assert "cannot resolve it" in d.verdicts["valve.hysteresis"]
    assert not d.verdicts["valve.deadband"].startswith("out of tolerance"), d.verdicts


def test_a_model_run_on_the_package_read_once_is_a_fresh_load_bit_for_bit():
    """simulate_trace reads the package once per process and gives each run its values with
    System.with_parameters: the second and third runs (other values, then the first's again)
    give what a fresh load with those values gives, bit for bit."""
    from antenna_servo.servo import system as servo_system
    from antenna_servo.studies.diagnose_fit import STIMULUS, simulate_trace
    first, other = FAULTS["static_bias"], {"valve.deadband": 0.05}
    for values in (first, other, first):
        got = simulate_trace(SSP, "az", values, 3.0)
        fresh = servo_system.load(SSP, parameter_set="az", parameters=dict(values)).run(
            stop_time=3.0, inputs=dict(STIMULUS), output_interval=0.002, error_estimate=False)
        assert np.array_equal(got["pressure"][1], np.asarray(fresh["motor.pressure"]))
        assert np.array_equal(got["encoder_counts"][1],
                              np.asarray(fresh["structure.encoder_counts"]))
    a, b = simulate_trace(SSP, "az", first, 3.0), simulate_trace(SSP, "az", other, 3.0)
    assert not np.array_equal(a["pressure"][1], b["pressure"][1])     # the values do apply
