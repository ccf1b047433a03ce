"""The blocks' own matrix exponential (fmus/common/lti.py, numpy only) against analytic
exponentials and against scipy's, on matrices of every Pade degree's range."""
import math

import numpy as np
import pytest
from scipy.linalg import expm as scipy_expm

import lti


@pytest.mark.parametrize("t", [1e-4, 0.01, 0.2, 0.9, 2.0, 5.0, 40.0, 300.0])
def test_a_rotation_and_a_decay_are_exact(t):
    w = np.array([[0.0, -t], [t, 0.0]])                  # exp = rotation by t
    np.testing.assert_allclose(lti.expm(w), [[math.cos(t), -math.sin(t)],
                                             [math.sin(t), math.cos(t)]], rtol=0, atol=1e-13 * max(1, t))
    d = np.diag([-t, -2 * t, 0.5 * t])
    np.testing.assert_allclose(lti.expm(d), np.diag(np.exp(np.diag(d))), rtol=1e-14 * max(1, t))


def test_it_agrees_with_scipy_on_random_matrices_of_every_size_and_norm():
    rng = np.random.default_rng(1)
    for n in (1, 3, 8, 25):
        for scale in (1e-3, 0.1, 0.5, 1.5, 4.0, 10.0):
            a = rng.standard_normal((n, n)) * scale / math.sqrt(n)
            ref = scipy_expm(a)
            np.testing.assert_allclose(lti.expm(a), ref, rtol=0,
                                       atol=1e-13 * np.max(np.abs(ref)))


def test_the_zero_order_hold_discretization_of_a_first_order_lag():
    """x' = -x/tau + u/tau held over h: Ad = exp(-h/tau), Bd = 1 - exp(-h/tau)."""
    tau, h = 1 / 464.0, 2.5e-3
    ad, bd = lti.discretize([[-1 / tau]], [[1 / tau]], h)
    assert ad[0, 0] == pytest.approx(math.exp(-h / tau), rel=1e-15)
    assert bd[0, 0] == pytest.approx(1 - math.exp(-h / tau), rel=1e-14)
