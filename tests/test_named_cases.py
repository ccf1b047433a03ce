"""The report's named configurations: the motor's bias torque, the structure's axis-side Coulomb
friction, and the fig9 / dss14 parameter sets run through the orchestrator."""
import math
from pathlib import Path

import numpy as np
import pytest

V, C, D = 1.528, 0.00314, 0.00314 * 0.60
STC = 53.48
BIAS = 150.0 * V / 12                         # 150 psi at the motor shaft [paper, Sec. IV]
N = 28730.0
SSP = Path(__file__).resolve().parents[1] / "build" / "antenna_servo.ssp"


@pytest.mark.parametrize("flow, edge_psi", [(2.0, 420.0 + 150.0), (-2.0, -420.0 + 150.0)])
def test_bias_torque_moves_the_break_away_pressure_by_150_psi(load, flow, edge_psi):
    """Stuck shaft, constant flow: P(t) = (Q/D)(1 - exp(-D t / C)) until V P / 12 - bias = +-STC."""
    motor = load("motor", bias_torque=BIAS)
    h = 1e-3
    p_inf, lam = flow / D, D / C
    t_break = -math.log(1 - edge_psi / p_inf) / lam
    n = int(t_break / h) + 50
    rows = np.array(motor.run(h, n, {"flow": lambda t: flow}, ["pressure", "stuck"]))
    t = h * np.arange(1, n + 1)
    first_moving = int(np.argmax(rows[:, 1] == 0))
    assert t[first_moving - 1] <= t_break < t[first_moving]
    assert abs(rows[first_moving - 1, 0]) < abs(12 * STC / V + 150.0 * math.copysign(1, flow))


def test_bias_torque_is_a_load_torque_at_the_motor_shaft(load):
    biased = load("motor", instance="biased", bias_torque=BIAS)
    loaded = load("motor", instance="loaded")
    inputs = {"flow": lambda t: 3.0 * math.sin(2.0 * t)}
    a = np.array(biased.run(1e-3, 3000, inputs, ["pressure", "motor_rate", "stuck"]))
    b = np.array(loaded.run(1e-3, 3000, dict(inputs, load_torque=lambda t: BIAS),
                            ["pressure", "motor_rate", "stuck"]))
    np.testing.assert_array_equal(a, b)
    assert a[:, 2].min() == 0 and a[:, 2].max() == 1          # it did stick and slip


def test_axis_friction_holds_a_disturbance_below_its_level(load):
    s = load("structure", axis_coulomb_friction=1e6)
    rows = np.array(s.run(1e-3, 200, {"disturbance_torque": lambda t: 0.9e6},
                          ["bullgear_angle", "encoder_rate"]))
    assert np.all(rows == 0.0)
    free = load("structure", instance="free")
    rows = np.array(free.run(1e-3, 200, {"disturbance_torque": lambda t: 0.9e6}, ["bullgear_angle"]))
    assert rows[-1, 0] > 0                                      # without friction it moves


def test_axis_friction_above_its_level_acts_as_coulomb_until_the_first_reversal(load):
    """T_d > F from rest: the bull gear moves as the frictionless one under T_d - F while w_B > 0."""
    f, td = 1e6, 5e6
    s = load("structure", instance="fric", axis_coulomb_friction=f)
    ref = load("structure", instance="ref")
    h, n = 1e-3, 40                      # the gearbox mode (~38 rad/s) reverses it after ~80 ms
    a = np.array(s.run(h, n, {"disturbance_torque": lambda t: td}, ["bullgear_angle", "encoder_rate"]))
    b = np.array(ref.run(h, n, {"disturbance_torque": lambda t: td - f}, ["bullgear_angle", "encoder_rate"]))
    assert np.all(b[:, 1] > 0)
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-20)


def _limit_cycle(set_name, stop_time=20.0, **inputs):
    from antenna_servo import orchestrator
    from antenna_servo.servo import system as servo_system
    res = servo_system.load(SSP, parameter_set=set_name).run(
        stop_time=stop_time, inputs={"position_command": "step:3counts@0", **inputs},
        output_interval=0.001)
    t = np.asarray(res.time)
    late = t >= 8.0
    p = np.asarray(res["motor.pressure"])[late]
    return p, np.asarray(res["amplifier.valve_current"])[late]


@pytest.fixture(scope="module")
def az_cycle(fmu_paths):
    return _limit_cycle("az")


def test_dss14_bias_shifts_the_pressure_cycle_by_150_psi(az_cycle):
    p_az, _ = az_cycle
    p, _ = _limit_cycle("dss14")
    assert np.mean([p_az.max(), p_az.min()]) == pytest.approx(0.0, abs=15)
    mid = (p.max() + p.min()) / 2
    assert mid == pytest.approx(150.0, abs=15)
    # the same static load applied at the axis through the disturbance input: T_d = -bias x N
    p_d, _ = _limit_cycle("az", disturbance_torque=f"const:{-BIAS * N}ft.lbf")
    assert (p_d.max() + p_d.min()) / 2 == pytest.approx(mid, abs=10)
    assert p_d.max() == pytest.approx(p.max(), rel=0.03)
    assert p_d.min() == pytest.approx(p.min(), rel=0.05)


def test_fig9_linear_equivalents_give_the_same_kind_of_limit_cycle(az_cycle):
    p_az, i_az = az_cycle
    p, i = _limit_cycle("fig9")
    # the linear amplifier keeps the friction limit cycle: static friction passed both ways,
    # magnitudes in the paper's Fig. 9 ranges (pressure to ~600 psi)
    assert p.max() > 420 and p.min() < -420 and np.abs(p).max() < 600
    assert np.ptp(i) == pytest.approx(np.ptp(i_az), rel=0.2)
