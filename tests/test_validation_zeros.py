"""The report's second cross-check: rate-loop zeros, analytic and from the coupled FMUs."""
import numpy as np
import pytest

from antenna_servo.validation import linear_model, linearize_fmus, zeros


@pytest.fixture(scope="module")
def all_zeros(fmu_paths):
    return zeros.all_zeros()


def test_scaling_by_the_gear_ratio_squared_leaves_the_transfer_function_unchanged():
    """Referring the structure to the motor shaft is an exact change of units: same response."""
    w = np.array([0.5, 3.0, 12.0, 40.0, 150.0])
    for scaled in (False, True):
        a, b, cs = zeros.analytic_system(scaled=scaled)
        r = linear_model.freq_response(a, b.reshape(-1, 1), cs["motor_rate"].reshape(1, -1), w)
        if not scaled:
            base = r
    np.testing.assert_allclose(r, base, rtol=1e-8)


def test_zeros_are_the_roots_of_the_transfer_function_numerator():
    """Independent check of the pencil: the scaled analytic zeros null the frequency response
    continued to s = z (|G(z)| tiny against |G| nearby)."""
    a, b, cs = zeros.analytic_system(scaled=True)
    c = cs["motor_rate"]
    n = a.shape[0]
    g = lambda s: c @ np.linalg.solve(s * np.eye(n) - a, b)  # noqa: E731
    for z in zeros.in_band(zeros.invariant_zeros(a, b, c)):
        if abs(z) < 1e-9:
            continue           # the position mode's zero at 0 is a pole too
        near = abs(g(z + 0.05 * abs(z)))
        assert abs(g(z)) < 1e-6 * near, z


def test_coupled_fmu_zeros_agree_with_the_analytic_ones_in_band(all_zeros):
    for output in zeros.OUTPUTS:
        ref = zeros.in_band(all_zeros["analytic", True][output])
        assert len(ref) >= 16
        for key in (("fmus", False), ("fmus", True), ("analytic", False)):
            got = zeros.in_band(all_zeros[key][output])
            assert len(got) == len(ref), (output, key)
            diff = np.abs(linearize_fmus._match(ref, got) - ref)
            assert np.max(diff) < 1e-2, (output, key)
    # the motor-rate zeros to the eigenvalue check's three decimals
    got = zeros.in_band(all_zeros["fmus", True]["motor_rate"])
    ref = zeros.in_band(all_zeros["analytic", True]["motor_rate"])
    assert linearize_fmus.agree(ref, got).all()


def test_unscaled_analytic_system_has_spurious_far_zeros(all_zeros):
    """Hill's observation in a milder form: without the scaling extra zeros appear far out."""
    extra = sum(len(all_zeros["analytic", False][o]) - len(all_zeros["analytic", True][o])
                for o in zeros.OUTPUTS)
    assert extra > 0
