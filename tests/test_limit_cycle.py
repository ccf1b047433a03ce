"""The one limit-cycle definition (antenna_servo/orchestrator/limit_cycle.py) against analytic signals,
and the studies' figures, the validation's metrics, the run summary and the diagnosis's
signature all giving its period."""
import math

import numpy as np
import pytest

from antenna_servo.orchestrator import limit_cycle
lc = limit_cycle
from antenna_servo.studies import figures, signature
from antenna_servo.validation import metrics

PERIOD = 4.6                     # s, about the AZ limit cycle's


def wave(t, offset=0.0, noise=0.0, seed=0):
    """A square-ish cycle (pressure-like, psi) of PERIOD with a 100 psi offset option."""
    y = 400 * np.tanh(3 * np.sin(2 * math.pi * t / PERIOD + 0.7)) + offset
    return y + np.random.default_rng(seed).normal(0, noise, len(t)) if noise else y


def test_period_of_an_analytic_cycle_and_its_crossings():
    t = np.arange(0.0, 30.0, 0.002)
    y = wave(t)
    tc = lc.crossings(t, y, level=0.0)
    # the upward zero crossings of sin(2 pi t / P + 0.7): t = (k P - 0.7 P / (2 pi))
    first = PERIOD - 0.7 * PERIOD / (2 * math.pi)
    np.testing.assert_allclose(tc, first + PERIOD * np.arange(len(tc)), atol=1e-5)
    assert lc.period(t, y) == pytest.approx(PERIOD, abs=1e-6)
    # a level that the signal does not reach, or two crossings only: no period
    assert math.isnan(lc.period(t, y, level=1e4))
    assert math.isnan(lc.period(t[t < 7.0], y[t < 7.0]))
    # a rise that was never below the arming level is no crossing (a step's first response)
    ramp = np.where(t < 2.0, 0.9, 1.1)
    ramp[-1] = 0.0                        # mean ~1.09, arming level ~0.55: 0.9 is above it
    assert len(lc.crossings(t, ramp)) == 0 and math.isnan(lc.period(t, ramp))


def test_hysteresis_keeps_noise_at_the_level_from_adding_cycles():
    t = np.arange(0.0, 30.0, 0.002)
    noisy = wave(t, noise=20.0)
    naive = np.nonzero((noisy[:-1] < noisy.mean()) & (noisy[1:] >= noisy.mean()))[0]
    assert len(naive) > 2 * len(lc.crossings(t, wave(t)))     # the plain rule counts noise
    assert len(lc.crossings(t, noisy)) == len(lc.crossings(t, wave(t)))
    assert lc.period(t, noisy) == pytest.approx(PERIOD, rel=2e-3)


def test_sustained_and_decaying():
    t = np.arange(0.0, 40.0, 0.005)
    assert lc.sustained(t, wave(t))
    decaying = np.exp(-t / 3.0) * np.sin(2 * math.pi * t / PERIOD)
    assert not lc.sustained(t, decaying)
    o = lc.oscillation(t, wave(t))
    assert o["sustained"] and o["period"] == pytest.approx(PERIOD, abs=1e-4)
    assert o["peak_to_peak"] == pytest.approx(2 * 400 * math.tanh(3), rel=1e-4)


def test_every_user_gives_the_same_period():
    t = np.arange(0.0, 40.0, 0.002)
    y = wave(t, offset=150.0)              # asymmetric, like the DSS-14 bias's cycle
    fig = figures.metric("period", t, y, 0.0, 40.0)
    osc = limit_cycle.oscillation(t, y)["period"]
    rec = {"time": t, "pressure": y, "axis_rate": y, "valve_current": y, "encoder_counts": y,
           "position_command": np.zeros(len(t))}
    met = metrics.limit_cycle(rec, start=20.0)["period"]
    sig = signature.signature({"pressure": (t, y)})["period"]
    for value in (fig, osc, met, sig):
        assert value == pytest.approx(PERIOD, abs=2e-3)
    assert figures.metric("sustained", t, y, 0.0, 40.0) == 1.0
