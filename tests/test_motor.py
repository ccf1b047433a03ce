"""Hydraulic motor with friction through its FMU: resonance, break-away, sliding, stick/slip timing."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

V, C, D, J = 1.528, 0.00314, 0.00314 * 0.60, 1.00
FRC, STC = 44.57, 53.48
NO_FRICTION = {"coulomb_friction": 0.0, "static_friction": 0.0}


def test_friction_levels_are_350_and_420_psi_equivalents():
    assert 12 * FRC / V == pytest.approx(350.0, abs=0.05)
    assert 12 * STC / V == pytest.approx(420.0, abs=0.05)


def test_flow_step_response_matches_an_independent_integration(load):
    """No friction, no load: the hydraulic resonance with the motor inertia, sqrt(V^2/(12 C J)) = 7.87 rad/s."""
    motor = load("motor", **NO_FRICTION)
    q, h, n = 10.0, 1e-3, 3000
    rows = np.array(motor.run(h, n, {"flow": lambda t: q}, ["pressure", "motor_rate"]))
    t = h * np.arange(1, n + 1)
    ref = solve_ivp(lambda t, x: [(q - V * x[1] - D * x[0]) / C, V * x[0] / (12 * J)],
                    (0, t[-1]), [0.0, 0.0], t_eval=t, rtol=1e-11, atol=1e-12, method="DOP853")
    assert np.allclose(rows[:, 0], ref.y[0], rtol=1e-7, atol=1e-6)
    assert np.allclose(rows[:, 1], ref.y[1], rtol=1e-7, atol=1e-9)
    # oscillation frequency of the rate about its final value Q/V, from its zero crossings
    w = rows[:, 1] - q / V
    crossings = t[1:][np.diff(np.sign(w)) != 0]
    omega_d = math.pi / np.mean(np.diff(crossings[:6]))
    omega_n = math.sqrt(V ** 2 / (12 * C * J))
    assert omega_n == pytest.approx(7.87, abs=0.01)
    zeta = (D / C) / (2 * omega_n)
    assert omega_d == pytest.approx(omega_n * math.sqrt(1 - zeta ** 2), rel=1e-3)


def test_break_away_exactly_at_the_static_level_then_sliding_at_coulomb(load):
    motor = load("motor")
    q, h = 2.0, 1e-3
    lam, p_inf = D / C, q / D
    t_break = -math.log(1 - 420.0 * (12 * STC / V / 420.0) / p_inf) / lam   # P reaches 12 STC / V
    n = int(t_break / h) + 300
    rows = np.array(motor.run(h, n, {"flow": lambda t: q},
                              ["pressure", "motor_rate", "stuck", "friction_torque"]))
    t = h * np.arange(1, n + 1)
    stuck = rows[:, 2].astype(bool)
    first_moving = np.argmax(~stuck)
    assert t[first_moving - 1] <= t_break < t[first_moving]
    # while stuck, friction holds exactly the applied torque and the pressure is below STC
    assert np.all(rows[stuck, 1] == 0.0)
    assert np.allclose(rows[stuck, 3], V * rows[stuck, 0] / 12, rtol=1e-12)
    assert rows[first_moving - 1, 0] < 12 * STC / V
    # sliding: friction is the Coulomb level
    assert np.all(rows[first_moving:, 3] == FRC)
    # the motion after break-away starts exactly at t_break from P = 12 STC / V (event located)
    p0 = 12 * STC / V
    ref = solve_ivp(lambda t, x: [(q - V * x[1] - D * x[0]) / C, (V * x[0] / 12 - FRC) / J],
                    (t_break, t[-1]), [p0, 0.0], t_eval=t[first_moving:], rtol=1e-11, atol=1e-13)
    assert np.allclose(rows[first_moving:, 1], ref.y[1], rtol=1e-6, atol=1e-9)


def event_located_reference(flow, t_end, h, load_torque=0.0):
    """Exact stick/slip with Coulomb and static friction, flow held over each step h.

    Returns the times at which the shaft sticks and breaks away.
    """
    def sliding(t, x, q, sgn):
        return [(q - V * x[1] - D * x[0]) / C, (V * x[0] / 12 - load_torque - sgn * FRC) / J]

    def stuck_rhs(t, x, q, sgn):
        return [(q - D * x[0]) / C, 0.0]

    x, stuck, sgn, t = np.array([0.0, 0.0]), True, 0.0, 0.0
    sticks, breaks = [], []
    k = 0
    while k * h < t_end - 1e-12:
        t0, t1, q = k * h, (k + 1) * h, flow(k * h)
        t = t0
        while t < t1 - 1e-15:
            if stuck:
                ev = lambda t, x, q, s: abs(V * x[0] / 12 - load_torque) - STC   # noqa: E731
                ev.terminal = True
                sol = solve_ivp(stuck_rhs, (t, t1), x, args=(q, 0.0), events=ev, rtol=1e-11, atol=1e-12)
                x, t = sol.y[:, -1].copy(), sol.t[-1]
                if sol.status == 1:
                    stuck, sgn = False, math.copysign(1.0, V * x[0] / 12 - load_torque)
                    breaks.append(t)
            else:
                ev = lambda t, x, q, s: x[1]   # noqa: E731
                ev.terminal, ev.direction = True, -sgn
                sol = solve_ivp(sliding, (t, t1), x, args=(q, sgn), events=ev, rtol=1e-11, atol=1e-12)
                x, t = sol.y[:, -1].copy(), sol.t[-1]
                if sol.status == 1:
                    x[1] = 0.0
                    t_a = V * x[0] / 12 - load_torque
                    if abs(t_a) <= STC:
                        stuck = True
                        sticks.append(t)
                    else:
                        sgn = math.copysign(1.0, t_a)
        k += 1
    return np.array(sticks), np.array(breaks)


def test_stick_slip_timing_against_an_event_located_reference(load):
    """Sinusoidal valve flow: the shaft sticks and slips twice a period.

    Break-away is event-located inside the FMU too, so it agrees to the step resolution; sticking
    is predicted by Hill's algorithm at the 5 ms friction samples, so it lags by at most one
    friction interval.
    """
    h, t_end = 1e-3, 3.0
    flow = lambda t: 8.0 * math.sin(2 * math.pi * 1.0 * t)   # noqa: E731
    sticks_ref, breaks_ref = event_located_reference(flow, t_end, h)
    motor = load("motor")
    rows = np.array(motor.run(h, int(round(t_end / h)), {"flow": flow}, ["stuck"]))
    stuck = rows[:, 0].astype(bool)
    t = h * np.arange(1, len(stuck) + 1)
    change = np.diff(np.concatenate([[True], stuck]).astype(int))
    breaks = t[change == -1]        # first step end at which it is moving
    sticks = t[change == 1]         # first step end at which it is stuck
    assert len(breaks_ref) >= 4 and len(sticks_ref) >= 4
    assert len(breaks) == len(breaks_ref) and len(sticks) == len(sticks_ref)
    # the reference event lies inside the step that ends at the observed change
    assert np.all((breaks - breaks_ref > 0) & (breaks - breaks_ref <= h + 1e-9))
    assert np.all((sticks - sticks_ref > -1e-9) & (sticks - sticks_ref <= 0.005 + h + 1e-9))


@pytest.mark.parametrize("name", ["fig3", "appendix"])
def test_rate_loop_dc_gain_is_near_the_papers_40(load, name):
    """Open rate loop at DC through the FMUs: omega_m -> amplifier -> valve -> motor -> omega_m.
    Fig. 3's amplifier gives the report's K_DC = 40; the appendix's about 6 % more."""
    from test_amplifier import compensation_tf, driver_tf, parameters
    amp = load("amplifier", **parameters(name))
    amp.run(0.05, 2000, {"motor_rate": lambda t: 1.0})          # 100 s: past the 0.238 rad/s pole
    current = amp.get("valve_current")
    valve = load("valve")
    valve.run(0.01, 100, {"valve_current": lambda t: current})
    flow = valve.get("flow")
    motor = load("motor", **NO_FRICTION)
    motor.run(0.01, 8000, {"flow": lambda t: flow})              # 80 s: resonance decays as exp(-0.3 t)
    loop_gain = -motor.get("motor_rate") / 1.0
    num, den = compensation_tf(name)
    (gd,), (_, pd) = driver_tf(name)
    expected = 0.04852 * num[-1] / den[-1] * gd / pd * 38.3 / V
    assert loop_gain == pytest.approx(expected, rel=1e-4)
    assert loop_gain == pytest.approx({"fig3": 40.08, "appendix": 42.37}[name], abs=0.01)
