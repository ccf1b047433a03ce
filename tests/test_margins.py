"""The worst gain margin of validation/margins.py (grid refined across every pole) against two
independent computations, with the paper's undamped structure (zeta = 0: the AZ pedestal modes'
needle-thin resonance at 178.6 rad/s) and with damping (zeta = 0.01 on every structural mode):

- closed-loop eigenvalues: the smallest factor k > 1 on the loop gain at which a closed-loop
  pole leaves the left half plane (rate loop) or the unit circle (the 50 ms position loop) is
  10^(GM/20), and the pole leaves at the phase crossover's frequency;
- the loop gain by direct solves (linear_model.freq_response, not the modal form the margins
  use) on a uniform grid 5e-6 rad/s apart around the phase crossover.
"""
import math

import numpy as np
import pytest

from antenna_servo.validation import cases, damping, linear_model as lm, position_loop as pl
from antenna_servo.validation.margins import loop_margins


def _first_unstable_gain(growth, k_max=8.0, ratio=1.005):
    """The smallest k in (1, k_max] with growth(k) > 0 (geometric scan, then bisection)."""
    lo = 1.0
    assert growth(lo) < 0                               # the nominal loop is stable
    k = lo
    while k < k_max:
        hi = k * ratio
        if growth(hi) > 0:
            break
        lo = k = hi
    else:
        return math.inf
    for _ in range(40):
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if growth(mid) < 0 else (lo, mid)
    return hi


def _rate_closed(p, k):
    """Eigenvalues [1/s] of the rate loop with its loop gain multiplied by k: A_ol - k b c."""
    a, b, c = lm.open_loop(p)
    lam = np.linalg.eigvals(a - k * b @ c)
    return lam[np.abs(lam) > 1e-3]                      # not the position (rigid-body) mode


CASES = [("az", 0.0), ("az", 0.01), ("el", 0.0)]


@pytest.mark.parametrize("axis,zeta", CASES)
def test_rate_loop_worst_margin_is_where_a_closed_loop_pole_crosses(axis, zeta):
    p = damping.damped(lm.SPECS[axis], zeta)
    m = lm.margins(p)
    # k = 1 is the assembled rate loop itself
    np.testing.assert_allclose(lm.sort_eigenvalues(_rate_closed(p, 1.0)),
                               lm.sort_eigenvalues(lm.eigenvalues(p)[np.abs(lm.eigenvalues(p)) > 1e-3]),
                               rtol=1e-9, atol=1e-9)
    k = _first_unstable_gain(lambda k: _rate_closed(p, k).real.max())
    assert 20 * math.log10(k) == pytest.approx(m["gain_margin_db"], abs=1e-3)
    lam = _rate_closed(p, k * 1.0001)
    assert abs(lam[np.argmax(lam.real)].imag) == pytest.approx(m["phase_crossover"], rel=1e-4)
    assert m["gain_margin_db"] <= m["gain_margin_first_db"]


def test_the_worst_az_margins_against_the_damping():
    """The undamped pedestal mode costs the AZ rate loop 9 dB; 1 % damping gives them back."""
    m0 = lm.margins(lm.SPEC_AZ)
    m1 = lm.margins(damping.damped(lm.SPEC_AZ, 0.01))
    assert m0["gain_margin_db"] == pytest.approx(1.68, abs=0.01) and m0["phase_crossover"] == pytest.approx(178.55, abs=0.01)
    assert m0["gain_margin_first_db"] == pytest.approx(10.99, abs=0.01)
    assert m1["gain_margin_db"] == m1["gain_margin_first_db"] == pytest.approx(10.99, abs=0.01)
    # a plain log grid (no poles to refine across) steps over the needle: the old 11 dB
    a_ol, b_ol, c_ol = lm.open_loop(lm.SPEC_AZ)
    a, b, c, _ = lm.rate_loop(lm.SPEC_AZ)
    plain = loop_margins(lambda w: lm.freq_response(a_ol, b_ol, c_ol, w),
                         lambda w: lm.freq_response(a, b, c[1:2], w), 0.05, 2000.0, 2000)
    assert plain["gain_margin_db"] > 10.0


@pytest.mark.parametrize("zeta", [0.0, 0.01])
def test_rate_loop_margin_against_a_dense_local_grid(zeta):
    p = damping.damped(lm.SPEC_AZ, zeta)
    m = lm.margins(p)
    w0 = m["phase_crossover"]
    w = np.linspace(w0 - 0.01, w0 + 0.01, 4001)
    L = lm.freq_response(*lm.open_loop(p), w)
    k = np.where((np.sign(L.imag[:-1]) != np.sign(L.imag[1:])) & (L.real[:-1] < 0))[0]
    t = L.imag[k] / (L.imag[k] - L.imag[k + 1])         # linear interpolation to Im L = 0
    re = L.real[k] + t * (L.real[k + 1] - L.real[k])
    gm = -20 * np.log10(np.abs(re))
    assert gm.min() == pytest.approx(m["gain_margin_db"], abs=1e-3)
    assert (w[k] + t * (w[k + 1] - w[k]))[np.argmin(gm)] == pytest.approx(w0, abs=1e-5)


def _position_poles(plant, k):
    """Poles z of the closed position loop with the controller's output scaled by k."""
    c = cases.pid_controller()
    a_c, b_c, c_c, d_c = (np.asarray(c[x], float) for x in "abcd")
    z = np.linalg.eigvals(pl.closed_loop(a_c, b_c, k * c_c, k * d_c, sampled_plant=plant)[0])
    z = z[np.abs(z - 1.0) > 1e-9]                       # the rate loop's rigid-body mode, if open
    return z


@pytest.mark.parametrize("zeta", [0.0, 0.01])
def test_position_loop_worst_margin_is_where_a_closed_loop_pole_leaves_the_unit_circle(zeta):
    p = damping.damped(lm.SPEC_AZ, zeta)
    m = pl.margins(p)
    plant = pl.plant(p)
    k = _first_unstable_gain(lambda k: np.abs(_position_poles(plant, k)).max() - 1.0)
    assert 20 * math.log10(k) == pytest.approx(m["gain_margin_db"], abs=2e-3)
    z = _position_poles(plant, k * 1.0001)
    z = z[np.argmax(np.abs(z))]
    assert abs(np.angle(z)) / pl.T == pytest.approx(m["phase_crossover"], rel=1e-4)
