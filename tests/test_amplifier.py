"""Amplifier through its FMU: time constants, gains and the nonlinear calibrations (Jacobs' tests 1-2)."""
import math

import numpy as np
import pytest
from scipy import signal

K_C, TACH_GAIN = 1.2801, 0.04852
LIM_POLE = 1001.0 / 1.925                     # small-signal limiter pole [rad/s]
# The paper's two amplifier sets, as it writes them: Fig. 3 (the simulation diagram) and the
# appendix (AZ).  {set: (tach pole, [(gain, zeros, poles) of each stage], driver (gain, pole))}
PAPER = {
    "fig3": (464.0, [(16.0, [5.0], [80.0]), (0.4494, [4.4], [0.24])], (1200.0, 300.0)),
    "appendix": (1006.0, [(7.61, [5.0, 4.47], [0.238, 82.4])], (1217.0, 303.0)),
}


def parameters(name):
    """The set's values under the FMU's parameter names (one combined compensation)."""
    pole, stages, (gd, pd) = PAPER[name]
    zeros = [z for _, zs, _ in stages for z in zs]
    poles = [q for _, _, qs in stages for q in qs]
    lead_pole = max(poles)                           # 80 / 82.4: the lead network's
    return {"tach_pole": pole, "comp_gain": math.prod(g for g, _, _ in stages),
            "comp_zero_1": 5.0, "comp_zero_2": [z for z in zeros if z != 5.0][0],
            "comp_pole_1": min(poles), "comp_pole_2": lead_pole,
            "driver_gain": gd, "driver_pole": pd}


def compensation_tf(name):
    num, den = np.array([1.0]), np.array([1.0])
    for g, zs, ps in PAPER[name][1]:
        num = np.polymul(num, g * np.poly([-z for z in zs]))
        den = np.polymul(den, np.poly([-q for q in ps]))
    return num, den


def driver_tf(name):
    gd, pd = PAPER[name][2]
    return [gd], [1.0, pd]


@pytest.fixture(params=sorted(PAPER))
def amp_set(request, load):
    """(set name, its amplifier FMU instance)."""
    return request.param, load("amplifier", **parameters(request.param))


def test_the_fmu_defaults_are_the_fig3_set(load):
    amp = load("amplifier")
    for name, value in parameters("fig3").items():
        assert amp.get(name) == pytest.approx(value, rel=1e-15), name


def chain(*tfs):
    num, den = np.array([1.0]), np.array([1.0])
    for n, d in tfs:
        num, den = np.polymul(num, n), np.polymul(den, d)
    return signal.lti(num, den)


def test_tach_filter_step_response_is_the_sets_lag(amp_set):
    name, amp = amp_set
    h, n = 1e-4, 40
    rows = amp.run(h, n, {"motor_rate": lambda t: 10.0}, ["tach_voltage"])
    t = h * np.arange(1, n + 1)
    expected = 10.0 * TACH_GAIN * (1 - np.exp(-PAPER[name][0] * t))
    assert np.allclose(np.ravel(rows), expected, rtol=1e-9, atol=1e-12)


def test_tach_filter_phase_reaches_45_degrees_at_its_pole_with_gain_0707(amp_set):
    """Jacobs' first standard test: the frequency where the phase is 45 deg, gain 0.707."""
    name, amp = amp_set
    w, h = PAPER[name][0], 1e-5
    n = int(round(20 * 2 * math.pi / w / h))
    # input held over each step: drive at the step midpoints so the hold adds no phase
    rows = np.ravel(amp.run(h, n, {"motor_rate": lambda t: math.sin(w * (t + h / 2))}, ["tach_voltage"]))
    t = h * np.arange(1, n + 1)
    tail = t > 10 * 2 * math.pi / w
    basis = np.column_stack([np.sin(w * t[tail]), np.cos(w * t[tail])])
    (a, b), *_ = np.linalg.lstsq(basis, rows[tail], rcond=None)
    gain = math.hypot(a, b) / TACH_GAIN
    phase = math.degrees(math.atan2(b, a))
    assert gain == pytest.approx(1 / math.sqrt(2), rel=2e-3)
    assert phase == pytest.approx(-45.0, abs=0.2)


def test_small_command_step_follows_the_linear_transfer_function(amp_set):
    """V_RC step of 1 mV (inside the limiter's linear range): i(t) against scipy's step response."""
    name, amp = amp_set
    h, n, dv = 1e-3, 3000, 1e-3
    rows = np.ravel(amp.run(h, n, {"rate_command_voltage": lambda t: dv}, ["valve_current"]))
    t = h * np.arange(1, n + 1)
    sys = chain(([K_C * LIM_POLE], [1.0, LIM_POLE]), compensation_tf(name), driver_tf(name))
    _, expected = signal.step(sys, T=np.concatenate([[0.0], t]))
    assert np.allclose(rows, dv * expected[1:], rtol=1e-6, atol=1e-12)


def test_valve_driver_dc_gain_and_compensation_dc_gain(amp_set):
    """DC: i/V_RA = 1200/300 (Fig. 3) or 1217/303 = 4.02 mA/V (appendix); V_RA/e the compensation's
    zero/pole ratio x gain -> i/V_RC after settling."""
    name, amp = amp_set
    dv = 1e-3
    amp.run(0.05, 2000, {"rate_command_voltage": lambda t: dv})     # 100 s >> 1/0.238 s
    driver_dc = PAPER[name][2][0] / PAPER[name][2][1]
    num, den = compensation_tf(name)
    comp_dc = num[-1] / den[-1]
    assert driver_dc == pytest.approx({"fig3": 4.0, "appendix": 4.02}[name], abs=0.005)
    assert amp.get("valve_current") == pytest.approx(dv * K_C * comp_dc * driver_dc, rel=1e-6)


def test_rate_limit_is_0_25_deg_per_s_and_acceleration_limit_0_2_deg_per_s2(load):
    amp = load("amplifier")
    h = 1e-3
    rows = np.array(amp.run(h, 2000, {"rate_command_voltage": lambda t: 9.0}, ["limiter_voltage"]))
    v = rows[:, 0]
    slope = np.diff(v[:1000]) / h
    assert np.allclose(slope, 3.896, rtol=2e-3)                      # V/s
    assert 3.896 / 19.48 == pytest.approx(0.2, rel=1e-3)             # deg/s^2
    assert v[-1] == pytest.approx(4.87, abs=1e-12)                   # clamp
    assert 4.87 / 19.48 == pytest.approx(0.25, rel=1e-3)             # deg/s
    # reaches the clamp exactly when the slew says it should
    t_clamp = 4.87 / 3.896
    k = int(t_clamp / h)
    assert v[k - 2] < 4.87 and v[k + 1] == pytest.approx(4.87)


def test_slew_then_linear_tail_is_exact_at_any_step(load):
    """The limiter's regime change inside a step is located exactly: 1 ms and 20 ms steps agree."""
    fine, coarse = load("amplifier", instance="fine"), load("amplifier", instance="coarse")
    fine.run(1e-3, 200, {"rate_command_voltage": lambda t: 0.3})
    coarse.run(20e-3, 10, {"rate_command_voltage": lambda t: 0.3})
    for name in ("limiter_voltage", "valve_current", "tach_voltage"):
        assert coarse.get(name) == pytest.approx(fine.get(name), rel=1e-9, abs=1e-12)
    assert fine.get("limiter_voltage") == pytest.approx(0.3, rel=1e-9)


def test_current_limit_clamps_the_valve_current(load):
    amp = load("amplifier")
    rows = np.ravel(amp.run(1e-3, 3000, {"rate_command_voltage": lambda t: 4.0}, ["valve_current"]))
    assert rows.max() == 10.0
    assert np.all(np.abs(rows) <= 10.0)


def test_tachometer_feedback_is_negative(load):
    amp = load("amplifier")
    amp.run(1e-3, 1000, {"motor_rate": lambda t: 1.0})
    assert amp.get("valve_current") < 0
