"""The master's own coupling-error estimate (orchestrator/error_estimate.py): on every run it
can afford, step doubling over the first window; one warning per connection above the
tolerance.  Checked against refinement on a corpus: the warning fires where the error against
an analytic solution or a converged run is above the tolerance, and stays silent where it is
below: the servo, an effort/flow bond of two C FMUs, and a Reference-FMU-like integrator loop."""
import math
from pathlib import Path

import numpy as np
import pytest

from antenna_servo import orchestrator
from antenna_servo.orchestrator.error_estimate import DEFAULT_TOLERANCE
from antenna_servo.servo import system as servo_system
from foreign_fmus.build import build_all
from foreign_fmus.systems import GAIN, INTEGRATOR, MASS, SPRING, ssd
from foreign_fmus.systems import package as foreign_package
from fmus_for_tests.fixtures import package, ssp_file  # noqa: F401

STEP = {"position_command": "step:3counts@0"}
PLANT = ("amplifier", "valve", "motor", "structure")
#: cases whose true error is within this factor of the tolerance are not judged (either
#: verdict is right there); every other case must get the verdict its true error gives
GREY = 1.5


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    return build_all(tmp_path_factory.mktemp("foreign"))


def _warned(result):
    return {w.split(": ")[0].removeprefix("coupling error estimate of ")
            for w in result.warnings if w.startswith("coupling error estimate of ")}


def _judge(estimate_warned, true_rel, label):
    """The verdict the true error gives, where it is clear."""
    tol = DEFAULT_TOLERANCE
    if true_rel > GREY * tol:
        assert label in estimate_warned, (label, true_rel)
        return "warn"
    if true_rel < tol / GREY:
        assert label not in estimate_warned, (label, true_rel)
        return "silent"
    return "grey"


def _true_rel(t, got, exact, window):
    sel = t <= window + 1e-12
    err, span = np.max(np.abs(got[sel] - exact[sel])), np.ptp(exact[sel])
    return float(err / span) if span > 0 else (0.0 if err == 0 else math.inf)


def _servo_truth(system, result, **kw):
    """Relative error of each estimated connection's source over the window, against a
    converged run (zoh at 62.5 us) of the same system."""
    est = result.error_estimate
    sources = {label: label.split(" -> ")[0] for label in est.links}
    ref = system.run(stop_time=est.window, inputs=STEP, step=6.25e-5, hold="zoh",
                     record=sorted(set(sources.values())), output_interval=0.01,
                     error_estimate=False)
    out = {}
    for label, col in sources.items():
        n = len(ref.time)
        got, exact = result[col][:n], ref[col]
        out[label] = _true_rel(result.time[:n], got, exact, est.window)
    return out


def test_the_servos_default_run_is_silent_where_refinement_is_within_tolerance(ssp_file):
    system = servo_system.load(ssp_file, parameter_set="az")
    rec = ["valve.flow", "amplifier.valve_current", "motor.motor_rate", "structure.reaction_torque"]
    r = system.run(stop_time=4.0, inputs=STEP, record=rec)
    plain = system.run(stop_time=4.0, inputs=STEP, record=rec, error_estimate=False)
    np.testing.assert_array_equal(r.data, plain.data)      # the estimate changes nothing
    assert r.error_estimate.window == pytest.approx(0.1) and r.error_estimate.order == 2
    truth = _servo_truth(system, r)
    verdicts = [_judge(_warned(r), truth[label], label) for label in r.error_estimate.links]
    # (the motor is still stuck at 0.1 s: its rate and the reaction torque are exactly 0)
    assert verdicts.count("silent") >= 3 and "warn" not in verdicts
    # the estimate is an estimate: within a factor 2 of the truth where there is an error
    e, t = r.error_estimate.links["valve.flow -> motor.flow"][1], truth["valve.flow -> motor.flow"]
    assert t > 1e-3 and 0.5 < e / t < 2


def test_a_servo_step_too_long_for_its_hold_warns_where_refinement_agrees(ssp_file):
    system = servo_system.load(ssp_file, parameter_set="az",
                               parameters={f"{b}.max_step": 0.005 for b in PLANT})
    rec = ["valve.flow", "amplifier.valve_current", "motor.motor_rate", "structure.reaction_torque"]
    r = system.run(stop_time=4.0, inputs=STEP, record=rec, hold="zoh")
    assert r.plan.step_of("motor") == 0.005 and r.error_estimate.order == 1
    truth = _servo_truth(system, r)
    verdicts = [_judge(_warned(r), truth[label], label) for label in r.error_estimate.links]
    assert "warn" in verdicts
    assert any("not converged at this step" in w for w in r.warnings)


def _bond(tmp_path, fmus, w, h):
    text = ssd({"mass": ("resources/mass.fmu", MASS), "spring": ("resources/spring.fmu", SPRING)},
               [("mass", "v", "spring", "v"), ("spring", "F", "mass", "F")],
               parameters={"spring.k": float(w * w), "mass.v0": 1.0}, base_step=h, stop_time=4.0)
    return foreign_package(Path(tmp_path) / f"bond_{h}", text, [fmus["mass"], fmus["spring"]])


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_an_effort_flow_bond_warns_exactly_where_its_error_is_above_tolerance(tmp_path, fmus,
                                                                            algorithm):
    """m v' = F, F = -k s, s' = v: v = cos(w t), F = -w sin(w t) (m = 1, v0 = 1, k = w^2),
    at steps from well resolved to unstable."""
    w = 20.0
    seen = []
    for h in (1e-4, 5e-4, 2e-3, 5e-3, 2e-2):
        r = orchestrator.load(_bond(tmp_path, fmus, w, h)).run(output_interval=h,
                                                                algorithm=algorithm)
        est, t = r.error_estimate, r.time
        truth = {"mass.v -> spring.v": _true_rel(t, r["mass.v"], np.cos(w * t), est.window),
                 "spring.F -> mass.F": _true_rel(t, r["spring.F"], -w * np.sin(w * t), est.window)}
        assert set(est.links) == set(truth)
        seen += [_judge(_warned(r), truth[label], label) for label in truth]
    assert "warn" in seen and "silent" in seen


def test_a_reference_fmu_like_integrator_loop_is_judged_like_its_refinement(tmp_path, fmus):
    """x' = -x through a feedthrough gain (x = exp(-t)), one link delayed by Gauss-Seidel."""
    seen = []
    for h in (0.001, 0.05):
        text = ssd({"int": ("resources/integrator.fmu", INTEGRATOR),
                    "g": ("resources/gain.fmu", GAIN)},
                   [("int", "x", "g", "u"), ("g", "y", "int", "u")],
                   parameters={"int.x0": 1.0, "g.a": -1.0}, base_step=h, stop_time=20.0)
        pkg = foreign_package(tmp_path / f"loop{h}", text, [fmus["integrator"], fmus["gain"]])
        r = orchestrator.load(pkg).run(output_interval=h)
        est, t = r.error_estimate, r.time
        truth = {"int.x -> g.u": _true_rel(t, r["int.x"], np.exp(-t), est.window),
                 "g.y -> int.u": _true_rel(t, r["g.y"], -np.exp(-t), est.window)}
        seen += [_judge(_warned(r), truth[label], label) for label in est.links]
    assert "silent" in seen and "warn" in seen


def test_the_summary_reports_the_estimate_or_why_there_is_none(ssp_file):
    from antenna_servo.orchestrator.cli import main
    import contextlib
    import io
    for extra, text in (([], "coupling error estimate over the first 0.1 s (step doubling, "
                             "2.5 ms against 1.25 ms): largest"),
                        (["--no-error-estimate"], "no coupling error estimate: not asked for"),
                        (["--check-step", "0.2"], "coupling error estimate over the first 0.2 s"),
                        (["--check-step", "0.2"], "step-doubling check over 0.2 s")):
        out = io.StringIO()
        with contextlib.redirect_stderr(io.StringIO()):
            code = main(["run", str(ssp_file), "--stop-time", "4", "--input",
                         "position_command=step:3counts@0", "--summary", "--quiet", *extra], out=out)
        assert code == 0 and text in out.getvalue(), out.getvalue()
