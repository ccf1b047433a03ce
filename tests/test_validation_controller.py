"""Controller design: the gains file, the paper's A, B, C, D mapping, and the law in the FMU."""
import json

import numpy as np
import pytest

from antenna_servo.validation import (controller_design, controller_performance, linear_model, metrics,
                        position_loop, reference_model)
from antenna_servo.validation.physics import module


def test_the_design_script_writes_the_gains_file_only_when_asked(tmp_path, monkeypatch, capsys):
    target = tmp_path / "controller_gains.json"
    monkeypatch.setattr(controller_design, "GAINS_FILE", target)
    assert controller_design.main([]) == 0 and not target.exists()
    assert "differs from this design (--write" in capsys.readouterr().out
    assert controller_design.main(["--write"]) == 0
    assert controller_design.load_gains(target)["sample_period"] == 0.05
    assert controller_design.main([]) == 0 and "holds this design" in capsys.readouterr().out


def test_the_gains_file_check_compares_numbers_not_their_text(tmp_path):
    """Last-digit differences (another CPU's LAPACK) still match; a real change does not."""
    data = controller_design.design()
    text = controller_design.gains_text(data)
    path = tmp_path / "g.json"
    perturbed = json.loads(text)
    perturbed["state_space"]["K"][0][0] *= 1 + 4e-14
    perturbed["state_space"]["N"] *= 1 - 2e-14
    path.write_text(json.dumps(perturbed, indent=2))          # other digits, other layout
    assert controller_design.gains_file_matches(data, path)
    perturbed["state_space"]["K"][0][0] *= 1 + 1e-6
    path.write_text(json.dumps(perturbed))
    assert not controller_design.gains_file_matches(data, path)
    perturbed = json.loads(text)
    perturbed["state_space"]["mode"] = 2
    path.write_text(json.dumps(perturbed))
    assert not controller_design.gains_file_matches(data, path)
    path.write_text("{not json")
    assert not controller_design.gains_file_matches(data, path)


def test_gains_file_is_what_the_design_script_produces(tmp_path):
    fresh = controller_design.write_gains(tmp_path / "g.json")
    stored = controller_design.load_gains()
    assert stored["pid"] == fresh["pid"]
    for key in ("A", "B", "C", "D"):
        np.testing.assert_allclose(stored["state_space"][key], fresh["state_space"][key],
                                   rtol=1e-12, atol=1e-15)
        assert np.shape(stored["state_space"][key]) == {"A": (6, 6), "B": (6, 3),
                                                        "C": (2, 6), "D": (2, 3)}[key]


def test_pid_matrices_match_the_controller_blocks_own_form():
    mine = controller_design.pid_matrices(1.3, 0.7, 0.2)
    theirs = module("controller_law").pid_state_space(1.3, 0.7, 0.2, 0.05)
    for a, b in zip(mine, theirs):
        np.testing.assert_allclose(a, b)


def test_block_form_reproduces_the_estimator_equations():
    """A, B, C, D against eqs. (4) and (2) iterated directly from Phi, Gamma, H, L, K, N."""
    d = controller_design.lqg()
    phi, gam, h, L, K, n = d["Phi"], d["Gamma"], d["H"], d["L"], d["K"], d["N"]
    m = np.array([[-1.0], [0.0], [0.0]])
    rng = np.random.default_rng(1)
    y, r = rng.normal(size=40), rng.normal(size=40)
    e = np.zeros((3, 1))
    x = np.zeros(6)
    for k in range(1, 40):
        u_prev = -K @ e + n * r[k - 1]
        e_pred = phi @ e + gam @ u_prev
        e = e_pred + L @ (y[k] - h @ e_pred) + m * r[k - 1]        # eq. (4) with eq. (1b)
        u = (-K @ e + n * r[k]).item()                              # eq. (2)
        w = np.array([y[k], r[k - 1], r[k]])
        out = d["C"] @ x + d["D"] @ w
        x = d["A"] @ x + d["B"] @ w
        assert out[0] == pytest.approx(u, abs=1e-12)
        assert out[1] == pytest.approx(e[1, 0], abs=1e-12)


def test_designs_are_stable_on_the_full_linear_loop():
    damped = dict(linear_model.SPEC_AZ, zeta_P=0.001)
    for ctrl in controller_performance.designs().values():
        law = controller_performance.law_matrices(ctrl)
        # with 0.1 % pedestal damping every mode of the sampled loop decays
        assert np.max(position_loop.growth_rates(*law, p=damped)) < 0
        # with the paper's undamped pedestal its 178.6 rad/s mode is at most marginal (Fig. 3 set: decays)
        # (growth below 1e-4 1/s: hours), every other mode decays
        rates = np.sort(position_loop.growth_rates(*law))
        assert rates[-1] < 1e-4 and rates[-3] < 0


@pytest.mark.parametrize("law", ["lqg", "pid"])
def test_law_loaded_into_the_controller_fmu_gives_the_reported_step(fmu_paths, law):
    ctrl = controller_performance.designs()[law]
    cs = controller_performance.cosim_step(ctrl, duration=8.0)
    ref = reference_model.simulate(controller_performance.step_case(ctrl, 8.0))
    mc, mr = metrics.step(cs, 0.01, 0.05), metrics.step(ref, 0.01, 0.05)
    assert mc["overshoot_pct"] == pytest.approx(mr["overshoot_pct"], abs=0.5)
    assert mc["settling_time"] == pytest.approx(mr["settling_time"], abs=0.1)
    # and it is the response the linear design predicts, up to friction and quantizers
    lin = position_loop.linear_metrics(*controller_performance.law_matrices(ctrl), duration=8.0)
    assert mc["overshoot_pct"] == pytest.approx(lin["overshoot_pct"], abs=3.0)
    if law == "lqg":
        assert ctrl["mode"] == module("controller_law").STATE_SPACE
        assert mc["settling_time"] < 6.0
