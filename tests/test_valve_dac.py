"""Valve and DAC through their FMUs: lag, hysteresis, deadband, flow gain, quantization."""
import math

import numpy as np
import pytest

K_V, TAU = 38.3, 1.0 / 200.0


def test_valve_rolloff_is_a_5_ms_lag_with_the_paper_flow_gain(load):
    valve = load("valve")
    h, n = 1e-3, 30
    rows = np.ravel(valve.run(h, n, {"valve_current": lambda t: 1.5}, ["flow"]))
    t = h * np.arange(1, n + 1)
    assert np.allclose(rows, K_V * 1.5 * (1 - np.exp(-t / TAU)), rtol=1e-12)
    # Jacobs' test 1: 63.2 % at one time constant
    assert rows[4] / (K_V * 1.5) == pytest.approx(1 - math.exp(-1), rel=1e-12)


def quasi_static_loop(valve, amplitude, n=4000, h=1e-3):
    """Slow triangle sweep (period >> lag): returns (current, flow) over one up and one down ramp."""
    period = n * h
    tri = lambda t: amplitude * (4 * abs(((t / period) % 1) - 0.5) - 1)   # noqa: E731
    rows = valve.run(h, 2 * n, {"valve_current": tri}, ["flow", "spool_current"])
    t = h * np.arange(1, 2 * n + 1)
    return np.array([tri(x) for x in t - h]), np.array(rows)


def test_hysteresis_width_and_deadband_width(load):
    width, dead = 0.6, 0.4
    valve = load("valve", hysteresis=width, deadband=dead)
    current, rows = quasi_static_loop(valve, 2.0)
    flow = rows[:, 0]
    second = slice(len(current) // 2, None)        # one full cycle after the first
    c, f = current[second], flow[second]
    rising = np.diff(c, prepend=c[0]) > 0
    # flow leaves zero going up at +dead/2 + width/2 (lag-corrected: current leads by tau*slope)
    slope = 2.0 * 4 / 4.0
    lag = TAU * slope
    up_edge = c[rising & (f > 1e-9)].min()
    down_edge = c[~rising & (f < -1e-9)].max()
    assert up_edge == pytest.approx(dead / 2 + width / 2 + lag, abs=2.5e-3)
    assert down_edge == pytest.approx(-(dead / 2 + width / 2) - lag, abs=2.5e-3)
    # outside the band the slope is the flow gain
    mask = rising & (c > 1.0) & (c < 1.8)
    gain = np.polyfit(c[mask], f[mask], 1)[0]
    assert gain == pytest.approx(K_V, rel=1e-3)
    # horizontal width of the loop at a flow level = hysteresis width (+2 lag)
    level = 0.5 * K_V
    up_at = np.interp(level, f[rising & (c > 0)], c[rising & (c > 0)])
    down_at = np.interp(level, f[~rising & (c > 0)][::-1], c[~rising & (c > 0)][::-1])
    assert up_at - down_at == pytest.approx(width + 2 * lag, abs=5e-3)


def test_linear_valve_has_no_band(load):
    valve = load("valve")
    valve.run(1e-3, 100, {"valve_current": lambda t: 1e-4})
    assert valve.get("flow") == pytest.approx(K_V * 1e-4 * (1 - math.exp(-20)), rel=1e-12)


def test_dac_quantization_step_scale_and_range(load):
    dac = load("dac")
    lsb = 20.0 / 4096
    # feedthrough: output follows the input set before any step
    for u in (0.0, 1e-4, 1.2e-4, 1.3e-4, -1.3e-4, 0.1, -0.1):
        dac.set("rate_command", u)
        v = dac.get("voltage")
        assert v == pytest.approx(round(u * 19.48 / lsb) * lsb, abs=1e-15)
    # half an LSB is the threshold of the first code
    dac.set("rate_command", 0.49 * lsb / 19.48)
    assert dac.get("voltage") == 0.0
    dac.set("rate_command", 0.51 * lsb / 19.48)
    assert dac.get("voltage") == pytest.approx(lsb)
    # range: +-10 V (two's complement: the top code is 10 V - 1 LSB)
    dac.set("rate_command", 1.0)
    assert dac.get("voltage") == pytest.approx(10.0 - lsb)
    dac.set("rate_command", -1.0)
    assert dac.get("voltage") == pytest.approx(-10.0)


def test_dac_bits_are_a_parameter(load):
    dac = load("dac", bits=16, full_scale=5.0)
    dac.set("rate_command", 0.01)
    lsb = 10.0 / 2 ** 16
    assert dac.get("voltage") == pytest.approx(round(0.1948 / lsb) * lsb, abs=1e-15)


def test_valve_rolloff_phase_reaches_45_degrees_at_200_rad_s(load):
    """Jacobs' first standard test on the roll-off: -45 deg and gain 0.707 at 1/tau."""
    valve = load("valve")
    w, h = 1 / TAU, 1e-5
    n = int(round(20 * 2 * math.pi / w / h))
    rows = np.ravel(valve.run(h, n, {"valve_current": lambda t: math.sin(w * (t + h / 2))}, ["flow"]))
    t = h * np.arange(1, n + 1)
    tail = t > 10 * 2 * math.pi / w
    (a, b), *_ = np.linalg.lstsq(np.column_stack([np.sin(w * t[tail]), np.cos(w * t[tail])]),
                                 rows[tail] / K_V, rcond=None)
    assert math.hypot(a, b) == pytest.approx(1 / math.sqrt(2), rel=2e-3)
    assert math.degrees(math.atan2(b, a)) == pytest.approx(-45.0, abs=0.2)
