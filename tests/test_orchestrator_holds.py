"""Holds on the coupling signals (orchestrator/holds.py): their frequency response, the step
each allows, and their convergence order measured against independent references."""
import math
import subprocess
import sys

import numpy as np
import pytest
from scipy.linalg import expm

from antenna_servo import orchestrator
from antenna_servo.servo import system as servo_system
from antenna_servo.orchestrator import errors, holds
from antenna_servo.validation import linear_model
from fmus_for_tests.fixtures import FMU_DIR, ROOT, _need_fmus, package, ssp_file  # noqa: F401
from fmus_for_tests.ssp_text import CONNECTORS, ssd_text, write_package, zip_package

RATE_LOOP = ("amplifier", "valve", "motor", "structure")
V_STEP = 0.005     # V on the rate command: below the limiter's slewing threshold (7.5 mV)


def run_cli(*args):
    p = subprocess.run([sys.executable, "-m", "antenna_servo.orchestrator", *map(str, args)], cwd=ROOT,
                       capture_output=True, text=True)
    return p.returncode, p.stdout, p.stderr


@pytest.mark.parametrize("order,series", [(0, lambda t: t / 2), (1, lambda t: t * t / 3),
                                          (2, lambda t: t * t / 12)])
def test_hold_error_follows_its_derived_series(order, series):
    """|H(jwh) - 1| of each hold against the leading term derived in holds.py (analytic)."""
    for theta in (1e-3, 1e-2):
        assert holds.error(order, theta) == pytest.approx(series(theta), rel=5 * theta)
    # first-order hold: the phase lag is only ~theta^3/4 (zero-order: theta/2)
    assert holds.phase_lag(0, 1e-2) == pytest.approx(5e-3, rel=1e-6)
    assert holds.phase_lag(1, 1e-2) == pytest.approx(1e-6 / 4, rel=1e-3)


def test_allowed_step_keeps_the_zero_order_error():
    theta_z = 2 * math.radians(holds.PHASE_BUDGET_DEG)
    budget = holds.error(0, theta_z)
    for order in (1, 2):
        ratio = holds.allowed_ratio(order)
        assert holds.error(order, ratio * theta_z) == pytest.approx(budget, rel=1e-9)
        assert holds.error(order, 1.01 * ratio * theta_z) > budget
    # foh from its series: (w h)^2 / 3 = theta_z / 2 (its theta^3 term is 2% there); soh's
    # theta^3 phase term is no longer small at its limit, so only: it allows more than foh
    assert holds.allowed_ratio(1) == pytest.approx(math.sqrt(1.5 * theta_z) / theta_z, rel=0.02)
    assert holds.allowed_ratio(2) > holds.allowed_ratio(1) > 6


def test_plan_shows_each_hold_and_its_step(ssp_file):
    code, out, err = run_cli("plan", ssp_file, "--parameter-set", "az", "--hold", "foh")
    assert code == 0, err
    ratio, bound = holds.step_ratio(1), holds.allowed_ratio(1)
    assert f"foh  |H-1| ~ (wh)^2/3" in out and f"{ratio:.3g} x max_step [{bound:.3g}]" in out
    # 2.5 ms allowed (the measured ratio; the frequency criterion's 6.26 ms is shown beside it)
    assert "base step 2.5 ms" in out and bound > ratio
    assert "valve.flow -> motor.flow: foh" in out
    assert "structure.encoder_counts -> controller.encoder_counts: zoh (controller is sampled" in out
    code, out, err = run_cli("plan", ssp_file, "--parameter-set", "az", "--hold", "zoh")
    assert code == 0 and "base step 1 ms" in out and "valve.flow -> motor.flow: zoh" in out


def test_hold_on_a_quantized_connection_is_refused(ssp_file):
    code, _, err = run_cli("plan", ssp_file, "--hold", "amplifier.rate_command_voltage=foh")
    assert code == errors.MismatchError.exit_code
    assert err.strip().count("\n") == 0 and "dac.voltage -> amplifier.rate_command_voltage" in err
    assert "must stay zero-order" in err
    code, _, err = run_cli("plan", ssp_file, "--hold", "cubic")
    assert code == errors.UnknownReferenceError.exit_code and "unknown hold 'cubic'" in err


@pytest.fixture(scope="module")
def rate_loop(tmp_path_factory):
    """The rate loop alone: amplifier, valve, motor, structure; the rate command voltage is a
    system input (no controller, no DAC, no encoder quantization), friction off."""
    _need_fmus()
    conns = [("amplifier", "valve_current", "valve", "valve_current"), ("valve", "flow", "motor", "flow"),
             ("motor", "motor_rate", "amplifier", "motor_rate"),
             ("motor", "motor_rate", "structure", "motor_rate"),
             ("structure", "reaction_torque", "motor", "load_torque"),
             (None, "rate_command_voltage", "amplifier", "rate_command_voltage"),
             ("motor", "pressure", None, "pressure")]
    ssd = ssd_text(blocks=RATE_LOOP, connectors={b: CONNECTORS[b] for b in RATE_LOOP},
                   connections=conns, binding=None,
                   system_connectors=[("rate_command_voltage", "input", "V"),
                                      ("pressure", "output", "psi")])
    d = tmp_path_factory.mktemp("rate_loop")
    return zip_package(write_package(d / "pkg", FMU_DIR, ssd=ssd), d / "rate_loop.ssp")


def linear_step_response(t):
    """Pressure [psi] and motor rate [rad/s] of the independent linear rate loop
    (validation/linear_model.py, assembled from the spec) after a V_STEP step."""
    a, b, _, _ = linear_model.rate_loop()
    n = a.shape[0]
    m = np.zeros((n + 1, n + 1))
    m[:n, :n], m[:n, n] = a, b[:, 0] * V_STEP
    x = np.array([expm(m * tt)[:n, n] for tt in t])
    return x[:, 6], x[:, 7]


def rate_loop_errors(ssp, hold, steps, stop=0.3):
    out = []
    for h in steps:
        system = servo_system.load(ssp, parameters={"motor.coulomb_friction": 0.0,
                                                    "motor.static_friction": 0.0,
                                                    **{f"{b}.max_step": h for b in RATE_LOOP}})
        r = system.run(stop_time=stop, inputs={"rate_command_voltage": f"step:{V_STEP}@0"}, step=h,
                       uniform=True, hold=hold, output_interval=0.01)
        p, w = linear_step_response(r.time)
        out.append((float(np.abs(r["motor.pressure"] - p).max()),
                    float(np.abs(r["motor.motor_rate"] - w).max())))
    return np.array(out)


def orders(e, ratio=2.0):
    return np.log(e[:-1] / e[1:]) / np.log(ratio)


def test_holds_converge_at_their_order_on_the_linear_rate_loop(rate_loop):
    """Step response of the linear rate loop: zoh first order, foh second order (and soh
    second order too, with a smaller constant: one constant input per step caps the order)."""
    steps = (2e-3, 1e-3, 5e-4)
    z, f, s = (rate_loop_errors(rate_loop, hold, steps) for hold in ("zoh", "foh", "soh"))
    assert np.all(np.abs(orders(z[:, 0]) - 1.0) < 0.15), z
    assert np.all(orders(f[:, 0]) > 1.85), f
    assert np.all(orders(f[:, 1]) > 1.85), f
    assert np.all(orders(s[:, 0]) > 1.5), s
    assert np.all(f[:, 0] < z[:, 0] / 5) and np.all(s[:, 0] < f[:, 0])


def test_holds_on_the_limit_cycle_against_the_reference():
    """The paper's AZ limit cycle (8 s, stick-slip and quantizers included) against the
    monolithic reference computed here: zoh converges at first order, foh and soh at second,
    and foh at 2.5 ms beats zoh at 1 ms with 2.5 times fewer steps."""
    _need_fmus()
    from antenna_servo.validation import hold_study
    stop = 8.0
    ref = hold_study.reference(stop)

    def err(name, h):
        return hold_study.run_config(name, h, None, ref, stop)["max_dp"]

    z = [err("zoh", h) for h in (1e-3, 5e-4)]
    f = [err("foh", h) for h in (2.5e-3, 1.25e-3)]
    s = [err("soh", h) for h in (2.5e-3, 1.25e-3)]
    assert 0.8 < math.log2(z[0] / z[1]) < 1.3, z
    assert math.log2(f[0] / f[1]) > 1.6, f
    assert math.log2(s[0] / s[1]) > 1.6, s
    assert f[0] < z[0] and s[0] < f[0]


def test_foh_gives_the_midpoint_value_and_the_monitor_checks_what_was_used(ssp_file):
    """With foh the valve gets u_k + (u_k - u_{k-1}) / 2 of the amplifier's current over each
    step, and the coupling defect is measured against that value (what the FMU used)."""
    system = servo_system.load(ssp_file, parameter_set="az")
    h = holds.step_ratio(1) * 1e-3
    r = system.run(stop_time=0.5, inputs={"position_command": "step:3counts@0"}, hold="foh",
                   output_interval=0.0025, record=["amplifier.valve_current", "valve.valve_current"])
    assert r.plan.step_of("valve") == pytest.approx(0.0025) == h
    src, used = r["amplifier.valve_current"], r["valve.valve_current"]
    np.testing.assert_allclose(used[1:-1], src[1:-1] + 0.5 * (src[1:-1] - src[:-2]), rtol=1e-12,
                               atol=1e-15)
    (c,) = [c for c in r.coupling if c.label == "amplifier.valve_current -> valve.valve_current"]
    assert c.max_defect == pytest.approx(np.abs(src[1:] - used[:-1]).max(), rel=1e-12)
