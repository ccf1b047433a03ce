"""The paper's linear cross-check: rate-loop eigenvalues two independent ways, and loop numbers."""
import numpy as np
import pytest

from antenna_servo.validation import cases, linear_model, linearize_fmus, reference_model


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


@pytest.mark.parametrize("name, k_dc", [("az", 39.98), ("az_appendix", 42.26)])
def test_dc_loop_gain_of_each_amplifier_set(name, k_dc):
    """|L(0)| of the assembled loop against the hand product of the stages' DC gains;
    Fig. 3's set gives the report's K_DC = 40, the appendix's 42.26."""
    p = linear_model.SPECS[name]
    m = linear_model.margins(p)
    assert m["dc_loop_gain"] == pytest.approx(linear_model.dc_loop_gain(p), rel=1e-6)
    assert m["dc_loop_gain"] == pytest.approx(k_dc, abs=0.005)


@pytest.mark.parametrize("name", ["az", "az_appendix", "el"])
def test_gain_margin_is_where_the_scaled_loop_reaches_the_imaginary_axis(name):
    """Independent check of the margin: multiplying the compensation gain by the gain margin
    puts a closed-loop pole pair on the imaginary axis at the phase crossover."""
    p = linear_model.SPECS[name]
    m = linear_model.margins(p)
    g, zs, ps = p["comp"]
    at_margin = dict(p, comp=(g * 10 ** (m["gain_margin_db"] / 20), zs, ps))
    lam = linear_model.eigenvalues(at_margin)
    k = int(np.argmin(np.abs(lam.imag - m["phase_crossover"])))
    assert abs(lam[k].real) < 1e-6 * m["phase_crossover"]
    assert lam[k].imag == pytest.approx(m["phase_crossover"], rel=1e-6)
    # that pair crosses there: 2 % less gain damps it, 2 % more makes it grow
    for f, sign in ((0.98, -1), (1.02, 1)):
        lam = linear_model.eigenvalues(dict(at_margin, comp=(at_margin["comp"][0] * f, zs, ps)))
        k = int(np.argmin(np.abs(lam - 1j * m["phase_crossover"])))
        assert np.sign(lam[k].real) == sign
    assert np.max(linear_model.eigenvalues(p).real) < 1e-9         # the nominal loop is stable


def test_rate_loop_numbers_against_the_paper():
    m = linear_model.margins()
    # with Fig. 3's amplifier, at the first phase crossover: 11.0 dB at 71 rad/s (12.0 dB at
    # 78 rad/s with the appendix set); the worst is on an undamped pedestal mode (test_margins.py)
    assert m["gain_margin_first_db"] == pytest.approx(11.0, abs=0.05)
    assert m["phase_crossover_first"] == pytest.approx(71.0, abs=0.1)
    assert m["phase_crossover"] == pytest.approx(178.55, abs=0.01) and m["gain_margin_db"] < 2.0
    assert linear_model.hydraulic_resonance() == pytest.approx(7.87, abs=0.01)
    # 19.48 V per deg/s calibrates the loop to about unity rate gain
    assert m["closed_loop_dc"] == pytest.approx(1.0, abs=0.01)
    # a stable loop with margins; crossovers inside the spec's 8-30 rad/s band plus the 44 rad/s mode
    assert np.all(np.real(linear_model.eigenvalues()) <= 1e-9)
    assert m["phase_margin"] > 20 and m["gain_margin_first_db"] > 6
    assert any(8 <= w <= 30 for w in m["crossovers"])
