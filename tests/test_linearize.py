"""`linearize`: the rate and position loops' margins from the coupled FMUs against the analytic
linear model, and the chirp stimulus against its analytic instantaneous frequency.

Tolerances: the coupled FMUs at h = 0.1 ms differ from the continuous model by the coupling's
zero-order holds, of order w h (0.7 % of a radian at the rate loop's 71 rad/s phase crossover):
0.1 dB and 0.5 % on the rate loop's gain margin and its frequency.  The position loop samples
at 50 ms, where that is negligible: 0.02 dB, 0.05 deg, 0.1 %.
"""
import math
import subprocess
import sys

import numpy as np
import pytest

from antenna_servo.orchestrator import errors
from antenna_servo.orchestrator.stimuli import Converter, parse
from antenna_servo.fmi.units import KNOWN
from antenna_servo.validation import linearize
from antenna_servo.validation import cases, linear_model as lm, position_loop as pl
from fmus_for_tests.fixtures import ROOT


@pytest.fixture(scope="module")
def loops(fmu_paths):
    coupled = linearize.CoupledRateLoop("az", 1e-4)
    return {"rate": linearize.rate_loop(coupled, lm.SPEC_AZ),
            "position": linearize.position_loop(coupled, lm.SPEC_AZ)}


def test_rate_loop_margins_of_the_coupled_fmus_match_the_linear_model(loops):
    lp = loops["rate"]
    (wa, ga, wm, gm), *narrow = linearize.phase_crossings(lp)
    ref = lm.margins(points=2000)   # the first phase crossover's: 11.0 dB at 71.0 rad/s (docs/model.md)
    assert ga == pytest.approx(ref["gain_margin_first_db"], abs=1e-6) and wa == pytest.approx(71.0, abs=0.1)
    assert lp.margins["gain_margin_first_db"] == gm and lp.margins["phase_crossover_first"] == wm
    # the worst, on the undamped pedestal mode: the same as the validation report's
    assert lp.analytic["margins"]["gain_margin_db"] == pytest.approx(ref["gain_margin_db"], abs=1e-6)
    assert gm == pytest.approx(ga, abs=0.1) and wm == pytest.approx(wa, rel=5e-3)
    m, a = lp.margins, lp.analytic["margins"]
    assert m["phase_margin"] == pytest.approx(a["phase_margin"], abs=0.1)
    assert m["crossover"] == pytest.approx(ref["crossover"], rel=1e-3)
    # the narrow structural resonances are found on both sides alike, at the same frequencies
    assert m["gain_margin_db"] == pytest.approx(a["gain_margin_db"], abs=0.1)
    assert m["phase_crossover"] == pytest.approx(a["phase_crossover"], rel=1e-4)
    assert m["bandwidth_first"] == pytest.approx(a["bandwidth_first"], rel=1e-3)


def test_position_loop_margins_and_bandwidth(loops):
    lp = loops["position"]
    (wa, ga, wm, gm), *_ = linearize.phase_crossings(lp)
    assert gm == pytest.approx(ga, abs=0.02) and wm == pytest.approx(wa, rel=1e-3)
    m, a = lp.margins, lp.analytic["margins"]
    assert m["phase_margin"] == pytest.approx(a["phase_margin"], abs=0.05)
    assert m["crossover"] == pytest.approx(a["crossover"], rel=1e-3)
    # the first -3 dB crossing against validation.position_loop's own (independent) search
    c = cases.pid_controller()
    sys_ = pl.closed_loop(*(np.asarray(c[k]) for k in "abcd"))
    assert a["bandwidth_first"] == pytest.approx(pl.bandwidth(sys_)[0], rel=1e-6)
    assert m["bandwidth_first"] == pytest.approx(a["bandwidth_first"], rel=1e-3)


def test_structural_damping_reaches_the_fmus_and_moves_the_margins_as_in_the_analytic_model(loops):
    """1 % damping on every structural mode (structure.modal_damping and base_damping in the
    FMU, zeta and zeta_P in the analytic model) removes the pedestal needle from the rate loop
    and lifts the position loop's first-mode margin (docs/model.md's table)."""
    rate, pos = linearize.measure("az", 1e-4, damping=0.01)
    m, a = rate.margins, rate.analytic["margins"]
    assert m["gain_margin_db"] == pytest.approx(a["gain_margin_db"], abs=0.1)
    assert a["gain_margin_db"] == pytest.approx(10.99, abs=0.01) and a["phase_crossover"] == pytest.approx(71.0, abs=0.1)
    assert loops["rate"].margins["gain_margin_db"] < 2.0        # undamped: the 178.6 rad/s needle
    m, a = pos.margins, pos.analytic["margins"]
    assert m["gain_margin_db"] == pytest.approx(a["gain_margin_db"], abs=0.05)
    assert a["gain_margin_db"] == pytest.approx(12.89, abs=0.01)
    assert loops["position"].margins["gain_margin_db"] < 5.0


def test_table_lists_every_loop_and_writes_csv(loops, tmp_path):
    rows = linearize.table_rows(list(loops.values()))
    assert {r[0] for r in rows} == {"rate", "position"}
    linearize.write_csv(list(loops.values()), tmp_path / "t.csv")
    lines = (tmp_path / "t.csv").read_text().splitlines()
    assert lines[0] == "loop,quantity,unit,coupled_fmus,analytic" and len(lines) == len(rows) + 1
    png = linearize.bode(list(loops.values()), tmp_path / "bode.png", "test")
    assert png.read_bytes()[:4] == b"\x89PNG"


def _conv():
    return Converter(KNOWN.get)


def test_chirp_crosses_zero_where_its_phase_says():
    f0, f1, dur, t0 = 0.2, 3.0, 8.0, 1.0
    stim = parse("u", f"chirp:2mdeg,{f0}Hz,{f1},{dur:g}s@{t0:g}", KNOWN["rad"], _conv())
    t = np.linspace(0.0, 10.0, 400001)
    y = stim(t)
    assert np.all(y[(t < t0 - 1e-9) | (t > t0 + dur + 1e-9)] == 0.0)
    assert np.max(np.abs(y)) == pytest.approx(math.radians(2e-3), rel=1e-6)
    on = (t > t0 + 1e-6) & (t < t0 + dur - 1e-6)
    ts, ys = t[on], y[on]
    i = np.nonzero(np.sign(ys[:-1]) != np.sign(ys[1:]))[0]
    tc = ts[i] - ys[i] * (ts[i + 1] - ts[i]) / (ys[i + 1] - ys[i])
    # phase 2 pi (f0 tau + k tau^2 / 2) = n pi  ->  tau_n from the quadratic
    k = (f1 - f0) / dur
    n = np.arange(1, len(tc) + 1)
    tau = (-f0 + np.sqrt(f0 ** 2 + 2 * k * n / 2)) / k
    np.testing.assert_allclose(tc - t0, tau, atol=2e-6)
    # the instantaneous frequency f0 + k tau, from the spacing of the crossings
    mid = (tc[1:] + tc[:-1]) / 2 - t0
    np.testing.assert_allclose(0.5 / np.diff(tc), f0 + k * mid, rtol=2e-3)


@pytest.mark.parametrize("spec,text", [("chirp:1,2,3", "chirp needs AMP,F0_HZ,F1_HZ,DURATION"),
                                       ("chirp:1,0.1,2,-1", "duration > 0 s"),
                                       ("chirp:1psi,0.1,2,5", "cannot be converted")])
def test_chirp_refuses_bad_arguments(spec, text):
    with pytest.raises(errors.StimulusError, match=text):
        parse("u", spec, KNOWN["rad"], _conv())


def _cli(*args, env=None):
    import os
    p = subprocess.run([sys.executable, "-m", "antenna_servo", "linearize", *map(str, args)],
                       cwd=ROOT, capture_output=True, text=True, env={**os.environ, **(env or {})})
    return p.returncode, p.stdout, p.stderr


def test_linearize_refuses_a_damping_ratio_out_of_range(capsys):
    assert linearize.main(["--damping", "-0.1"]) == 2
    assert capsys.readouterr().err.strip() == "error: --damping -0.1: must be a damping ratio in [0, 1)"


def test_console_linearize_refuses_a_bad_step_and_missing_fmus(tmp_path):
    code, _, err = _cli("--step", "0.003")
    assert code == 2 and err.strip() == "error: --step 0.003: must be positive, at most 1 ms and divide 50 ms"
    code, _, err = _cli(env={"ANTENNA_SERVO_BUILD": str(tmp_path)})
    assert code == 3 and err.startswith("error: ") and "not found" in err
    assert err.strip().count("\n") == 0 and "Traceback" not in err
