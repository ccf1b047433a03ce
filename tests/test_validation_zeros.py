"""The report's second cross-check: rate-loop zeros, analytic and from the coupled FMUs."""
import numpy as np
import pytest

from antenna_servo.validation import linear_model, linearize_fmus, zeros


@pytest.fixture(scope="module")
def all_zeros(fmu_paths):  # noqa: ARG001 (the FMUs must be built)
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
            assert zeros.agree(ref, got), (output, key, zeros.largest_difference(ref, got))
            # the verdict's margin: measured at most 6e-11, four decades inside the tolerance
            assert zeros.largest_difference(ref, got) < 1e-2 * zeros.ZERO_TOL, (output, key)
    # the motor-rate zeros to the eigenvalue check's three decimals
    got = zeros.in_band(all_zeros["fmus", True]["motor_rate"])
    ref = zeros.in_band(all_zeros["analytic", True]["motor_rate"])
    assert linearize_fmus.agree(ref, got).all()


def test_the_zeros_check_sees_a_stiffness_one_percent_off(fmu_paths):  # noqa: ARG001
    """A check that could fail: FMUs whose gear (motor-rate zeros) or first structural mode
    (encoder-rate zeros) is 1 % stiffer disagree with the analytic model."""
    from antenna_servo.validation import cases, physics
    k_mode = list(physics.axis_parameters("structure", "az")["mode_stiffness"])
    k_mode[0] *= 1.01
    for output, change in (("motor_rate", {"gear_stiffness": 2.1654e11 * 1.01}),
                           ("encoder_rate", {"mode_stiffness": k_mode})):
        case = cases.limit_cycle_case(1.0, overrides={**cases.NO_FRICTION, "structure": change})
        got = zeros.all_zeros(case=case)
        ref = zeros.in_band(got["analytic", True][output])
        assert not zeros.agree(ref, zeros.in_band(got["fmus", False][output])), output


def test_unbalanced_unscaled_pencil_has_spurious_far_zeros():
    """Hill's observation: the pencil as assembled, without his scaling by the gear ratio
    squared (or a balancing), returns extra zeros far out; scaled, it has none."""
    z = zeros.unbalanced_zeros()
    extra = sum(len(z[False][o]) - len(z[True][o]) for o in zeros.OUTPUTS)
    assert extra > 0
    assert all(np.all(np.abs(z[True][o]) < zeros.BAND) for o in zeros.OUTPUTS)
    # balanced, the unscaled system's finite zeros are the scaled system's
    for o in zeros.OUTPUTS:
        a, b, cs = zeros.analytic_system(scaled=False)
        assert len(zeros.invariant_zeros(a, b, cs[o])) == len(z[True][o])
