"""The elevation axis: the appendix's amplifier formulas, EL rate-loop cross-checks and margins,
the alidade sensitivity, and the EL limit cycle through the FMUs."""
import numpy as np
import pytest

from antenna_servo.validation import cases, cosim_loop, elevation, limit_cycle, linear_model, metrics
from antenna_servo.validation.physics import axis_parameters, module


def test_appendix_formulas_reproduce_the_papers_azimuth_numbers():
    """Appendix I-II: Z1 = -297, P1 = -258, P2 = -1006, PL1 = -82.38, ZL1 = -5.00 (AZ)."""
    az = module("amplifier_circuit").appendix_network("az")
    assert az["Z1"] == pytest.approx(297, abs=0.5)
    assert az["P1"] == pytest.approx(258, abs=0.5)
    assert az["P2"] == pytest.approx(1006, abs=1.0)
    assert az["PL1"] == pytest.approx(82.38, abs=0.01)
    assert az["ZL1"] == pytest.approx(5.00, abs=0.005)


def test_elevation_amplifier_comes_from_the_formulas_with_the_el_column():
    amp = module("amplifier_circuit")
    el = amp.appendix_network("el")                   # R_M = 7.847 kOhm [paper]
    assert el["PL1"] == pytest.approx(84.01, abs=0.01)  # the paper's EL lead pole
    p = axis_parameters("amplifier", "el")
    assert p["comp_pole_2"] == 84.01
    assert p["tach_pole"] == pytest.approx(el["P2"], abs=0.5)
    # the gain follows R53 / (R_s + R66) from the AZ value 7.61: a smaller source resistance on EL
    ratio = el["hf_gain"] / amp.appendix_network("az")["hf_gain"]
    assert 1.0 < ratio < 1.05
    assert p["comp_gain"] == pytest.approx(7.61 * ratio, abs=5e-4)
    # what is not axis-specific in the circuit stays at the appendix's AZ values
    az = axis_parameters("amplifier", "az_appendix")
    for name in ("tach_gain", "comp_zero_1", "comp_zero_2", "comp_pole_1", "driver_gain",
                 "driver_pole", "k_c"):
        assert p[name] == az[name], name
    # the analytic side carries the same numbers, written out independently
    g, zs, ps = linear_model.SPEC_EL["comp"]
    assert (g, linear_model.SPEC_EL["tach"][1], max(ps)) == (p["comp_gain"], p["tach_pole"],
                                                             p["comp_pole_2"])


def test_elevation_eigenvalues_of_the_coupled_fmus_agree_with_the_analytic_model(fmu_paths):
    ref, lam, ok = elevation.eigen_check()
    assert len(ref) == 25 and ok.all()
    assert np.max(np.abs(ref - lam)) < 1e-3
    assert np.all(ref.real <= 1e-9)                   # the EL rate loop is stable


def test_elevation_gain_margin_rises_with_the_alidade_stiffness():
    rows = elevation.alidade_sensitivity(scales=(0.5, 1.0, 2.0))
    both = [ms["gain_margin_db"] for label, _, _, ms in rows if label == "both"]
    assert both[0] < both[1] < both[2]
    nominal = linear_model.margins(linear_model.SPEC_EL)
    assert both[1] == pytest.approx(nominal["gain_margin_db"], rel=1e-12)
    assert 3.0 < nominal["gain_margin_db"] < 5.0       # a small margin, near 190 rad/s
    assert 180 < nominal["phase_crossover"] < 200
    rigid = [ms for label, _, _, ms in rows if label == "rigid"][0]
    assert rigid["gain_margin_db"] > both[2]           # the alidade is what costs the margin


def test_elevation_limit_cycle_is_sustained_through_the_fmus(fmu_paths):
    r = cosim_loop.simulate(cases.limit_cycle_case(20.0, axis="el"), 1e-3)
    m = metrics.limit_cycle(r, start=5.0)
    assert m["cycles"] >= 2
    assert limit_cycle.passes_static_friction(m)
    assert m["counts_min"] <= -1 and m["counts_max"] >= 1
    assert m["valve_current_amplitude"] < 0.5
