"""Structure through its FMU, against an independently assembled mass-spring model of Table 1."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

N = 28730.0
KG, JB, B = 2.1654e11, 1.4965e8, 2.13e8
K = np.array([2.238, 4.516, 3.651, 1.233, 0.564]) * 1e9
W2 = np.array([63.47, 69.09, 97.81, 189.0, 285.68])
A = np.array([0.1331, 0.2767, 0.1169, 0.0099, 0.0376])
JP = np.array([2.105e8, 1.74e8])
WP2 = np.array([3.0936e4, 4.063e4])
COUNT = 2 * math.pi / 2 ** 20


def second_order_model(zeta=0.0):
    """M q'' + Cd q' + Kq q = f over q = [theta_B, theta_1..5, theta_P1, theta_P2], plus theta_G.

    Written from the model spec's equations of motion as generalized coordinates, independently of
    the FMU's first-order assembly.  Gearbox deflection: theta_G - (theta_B - theta_P1 - theta_P2).
    """
    ji = K / W2
    kp = JP * WP2
    n = 8
    m = np.diag(np.concatenate([[JB], ji, JP]))
    kq = np.zeros((n, n))
    cd = np.zeros((n, n))
    # gearbox spring between theta_G and the relative angle: energy KG/2 (theta_G - g.q)^2
    g = np.zeros(n)
    g[0], g[6], g[7] = 1.0, -1.0, -1.0
    kq += KG * np.outer(g, g)
    for i in range(5):          # mode springs between theta_B and theta_i
        e = np.zeros(n)
        e[0], e[1 + i] = 1.0, -1.0
        kq += K[i] * np.outer(e, e)
        cd += 2 * zeta * math.sqrt(W2[i]) * ji[i] * np.outer(e, e)
    for j in range(2):          # base modes to ground
        kq[6 + j, 6 + j] += kp[j]
    cd[0, 0] += B
    return m, cd, kq, g


def simulate_reference(motor_rate, t_eval, torque=0.0, zeta=0.0):
    m, cd, kq, g = second_order_model(zeta)
    minv = np.linalg.inv(m)
    f_d = np.zeros(8)
    f_d[0] = torque

    def rhs(t, s):
        q, qd, th_g = s[:8], s[8:16], s[16]
        f = KG * th_g * g + f_d
        qdd = minv @ (f - cd @ qd - kq @ q)
        return np.concatenate([qd, qdd, [motor_rate(t) / N]])

    sol = solve_ivp(rhs, (0, t_eval[-1]), np.zeros(17), t_eval=t_eval, method="DOP853",
                    rtol=1e-10, atol=1e-16, max_step=1e-3)
    q, qd, th_g = sol.y[:8], sol.y[8:16], sol.y[16]
    enc = g @ q
    return {"encoder_angle": enc, "bullgear_angle": q[0],
            "reaction_torque": KG * (th_g - enc) / N, "encoder_rate": g @ qd,
            "ira_angle": (1 - A.sum()) * q[0] + A @ q[1:6]}


def test_motor_rate_pulse_response_matches_the_independent_model(load):
    structure = load("structure")
    h, n = 1e-3, 1500
    pulse = lambda t: 200.0 if t < 0.1 else 0.0     # noqa: E731  rad/s at the motor, held per step
    names = ["encoder_angle", "bullgear_angle", "reaction_torque", "encoder_rate", "ira_angle"]
    rows = np.array(structure.run(h, n, {"motor_rate": pulse}, names))
    t = h * np.arange(1, n + 1)
    ref = simulate_reference(pulse, t)
    for k, name in enumerate(names):
        scale = np.max(np.abs(ref[name]))
        assert scale > 0
        err = np.max(np.abs(rows[:, k] - ref[name])) / scale
        assert err < 1e-6, f"{name}: relative error {err:.2e}"


SETTLE = {"modal_damping": 0.05, "base_damping": 0.05}


def test_base_damping_damps_the_base_modes():
    """With zeta_P = 0 (the paper) the base modes barely decay; the parameter gives them damping."""
    import structure_dynamics as sd
    for zeta, lo, hi in ((0.0, 0.0, 0.01), (0.05, 0.04, 0.06)):
        a, _, _ = sd.state_space(**dict(sd.AZIMUTH, base_damping=zeta))
        ev = np.linalg.eigvals(a)
        top = ev[np.argsort(-np.abs(ev))][:4]          # the two base modes (178, 205 rad/s)
        ratios = -top.real / np.abs(top)
        assert np.all((ratios >= lo) & (ratios <= hi)), ratios


def test_steady_rate_needs_the_axis_damping_torque(load):
    structure = load("structure", **SETTLE)
    w_m = 100.0
    structure.run(0.01, 6000, {"motor_rate": lambda t: w_m})      # 60 s: slowest mode decays at 0.38 1/s
    assert structure.get("encoder_rate") == pytest.approx(w_m / N, rel=1e-6)
    assert structure.get("reaction_torque") == pytest.approx(B * w_m / N / N, rel=1e-5)


def test_static_torque_deflects_gearbox_and_base(load):
    structure = load("structure", **SETTLE)
    td = 1e6
    structure.run(0.01, 4000, {"disturbance_torque": lambda t: td})
    enc = structure.get("encoder_angle")
    assert enc == pytest.approx(td / KG, rel=1e-5)
    assert structure.get("bullgear_angle") == pytest.approx(td / KG + np.sum(td / (JP * WP2)), rel=1e-5)
    assert structure.get("ira_angle") == pytest.approx(structure.get("bullgear_angle"), rel=1e-5)
    assert structure.get("reaction_torque") == pytest.approx(-td / N, rel=1e-5)
    assert structure.get("encoder_counts") == round(enc / COUNT)


def test_encoder_counts_quantize_at_2_to_the_20_per_revolution(load):
    structure = load("structure", modal_damping=0.05)
    rows = np.array(structure.run(1e-3, 3000, {"motor_rate": lambda t: 30.0},
                                  ["encoder_angle", "encoder_counts"]))
    assert np.array_equal(rows[:, 1], np.floor(rows[:, 0] / COUNT + 0.5))
    assert rows[-1, 1] >= 5                           # it crossed several counts
    assert COUNT * 180 / math.pi == pytest.approx(0.000343, rel=1e-3)


def test_elevation_parameters_are_settable_the_same_way(load):
    """EL: stiffer gearbox, alidade base; the static deflection follows the EL numbers."""
    el = {"gear_stiffness": 3.0759e11, "bullgear_inertia": 8.7989e7, **SETTLE,
          "base_inertia[1]": 1.197e7, "base_inertia[2]": 1.098e8,
          "base_frequency_squared[1]": 4600.0, "base_frequency_squared[2]": 1026.0}
    for i, (k, w2, a) in enumerate(zip([22.61, 6.564, 1.566, 3.406, 0.699],
                                       [218.77, 313.04, 411.12, 476.72, 656.85],
                                       [0.2939, 0.0977, 0.0266, 0.0309, 0.0050]), start=1):
        el.update({f"mode_stiffness[{i}]": k * 1e9, f"mode_frequency_squared[{i}]": w2,
                   f"ira_coefficient[{i}]": a})
    structure = load("structure", **el)
    td = 1e6
    structure.run(0.01, 4000, {"disturbance_torque": lambda t: td})
    assert structure.get("encoder_angle") == pytest.approx(td / 3.0759e11, rel=1e-5)
    base = td / (1.197e7 * 4600.0) + td / (1.098e8 * 1026.0)
    assert structure.get("bullgear_angle") == pytest.approx(td / 3.0759e11 + base, rel=1e-5)
