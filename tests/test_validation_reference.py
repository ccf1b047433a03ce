"""Co-simulation of the FMUs against the monolithic reference: limit cycle and convergence."""

import numpy as np
import pytest

from antenna_servo.validation import cases, convergence, cosim_loop, limit_cycle, metrics, reference_model


@pytest.fixture(scope="module")
def limit_cycle_runs(fmu_paths):
    case = cases.limit_cycle_case(26.0)
    return cosim_loop.simulate(case, 1e-3), reference_model.simulate(case, 1e-4)


def test_limit_cycle_is_sustained_and_passes_static_friction_both_ways(limit_cycle_runs):
    cs, _ = limit_cycle_runs
    m = metrics.limit_cycle(cs, start=6.0)
    assert m["cycles"] >= 3
    assert limit_cycle.passes_static_friction(m)
    assert m["counts_min"] <= -1 and m["counts_max"] >= 1     # the encoder hunts about the target
    # magnitudes inside the paper's Fig. 9/10 axis ranges
    assert m["axis_rate_amplitude"] < 0.0015
    assert m["valve_current_amplitude"] < 0.2
    assert m["pressure_max"] < 600


def test_limit_cycle_amplitude_and_period_within_2_percent_of_the_reference(limit_cycle_runs):
    cs, ref = limit_cycle_runs
    mc, mr = metrics.limit_cycle(cs, start=6.0), metrics.limit_cycle(ref, start=6.0)
    for key in ("period", "pressure_amplitude", "axis_rate_amplitude", "valve_current_amplitude"):
        assert mc[key] == pytest.approx(mr[key], rel=0.02), key
    assert mc["counts_amplitude"] == mr["counts_amplitude"]


def test_without_friction_the_same_step_settles():
    r = reference_model.simulate(cases.limit_cycle_case(30.0, overrides=cases.NO_FRICTION))
    late = r["time"] > 20
    assert np.ptp(r["encoder_counts"][late]) == 0
    assert np.max(np.abs(r["pressure"][late])) < 50


def test_slew_is_rate_and_acceleration_limited():
    r = reference_model.simulate(cases.slew_case(6.0))
    rate = r["axis_rate"]
    assert rate.max() == pytest.approx(0.25, rel=0.01)       # rate limit 0.25 deg/s
    t = r["time"]
    up = (t > 0.2) & (t < 1.0)
    accel = np.gradient(rate[up], t[up])
    # the limiter ramps the command at 0.2 deg/s^2; the axis follows it through the rate loop's lag
    assert 0.17 < np.median(accel) <= 0.2
    assert np.max(np.abs(np.diff(rate) / np.diff(t))) < 0.3


def test_coupling_error_converges_at_first_order(fmu_paths):
    case = convergence.fine_quantizer_case(cases.slew_case(3.0))
    rows, _ = convergence.study(case, steps=(1e-3, 5e-4))
    for name, _ in convergence.SIGNALS:
        assert rows[1][name] < rows[0][name]
        assert 0.8 < rows[1]["order"][name] < 1.3, name
