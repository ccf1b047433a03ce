"""The paper's linear cross-check: rate-loop eigenvalues two independent ways, and loop numbers."""
import numpy as np
import pytest

from validation import cases, linear_model, linearize_fmus, reference_model


@pytest.fixture(scope="module")
def analytic():
    return linear_model.eigenvalues()


def test_coupled_fmu_eigenvalues_agree_with_the_analytic_model_to_three_decimals(fmu_paths, analytic):
    lam, raw = linearize_fmus.eigenvalues(h0=1e-4, levels=4)
    assert len(lam) == len(analytic) == 25
    lam = linearize_fmus._match(analytic, lam)
    # the stated criterion: re and im within 1e-3 1/s (|lambda| < 100), 1e-3 relative above
    assert linearize_fmus.agree(analytic, lam).all()
    # and in fact the stricter absolute bound for every eigenvalue
    assert np.all(np.abs(analytic.real - lam.real) <= 1e-3)
    assert np.all(np.abs(analytic.imag - lam.imag) <= 1e-3)
    # Richardson matters: the raw 100 us co-simulation eigenvalues are off by more than that
    raw0 = linearize_fmus._match(analytic, raw[1e-4])
    assert np.max(np.abs(raw0 - analytic)) > 1e-2


def test_agreement_criterion_rejects_a_fourth_decimal_disagreement(analytic):
    shifted = analytic.copy()
    k = int(np.argmin(np.abs(np.abs(analytic) - 2.46)))
    shifted[k] += 2e-3
    assert not linearize_fmus.agree(analytic, shifted).all()


def test_reference_model_assembly_has_the_analytic_eigenvalues(analytic):
    """The monolithic reference (blocks' own matrices) against the spec-built model."""
    ref = reference_model.ReferenceModel(cases.limit_cycle_case(1.0, overrides=cases.NO_FRICTION))
    lam = linear_model.sort_eigenvalues(np.linalg.eigvals(ref.systems[0, False].a))
    assert linearize_fmus.agree(analytic, lam, abs_tol=1e-7, rel_tol=1e-9).all()


def test_rate_loop_numbers_against_the_paper():
    m = linear_model.margins()
    # K_DC: paper 40; the spec's reconstruction 42.4 (ours includes leakage and axis damping)
    assert m["dc_loop_gain"] == pytest.approx(42.4, abs=0.3)
    assert linear_model.hydraulic_resonance() == pytest.approx(7.87, abs=0.01)
    # 19.48 V per deg/s calibrates the loop to about unity rate gain
    assert m["closed_loop_dc"] == pytest.approx(1.0, abs=0.01)
    # a stable loop with margins; crossovers inside the spec's 8-30 rad/s band plus the 44 rad/s mode
    assert np.all(np.real(linear_model.eigenvalues()) <= 1e-9)
    assert m["phase_margin"] > 20 and m["gain_margin_db"] > 6
    assert any(8 <= w <= 30 for w in m["crossovers"])
