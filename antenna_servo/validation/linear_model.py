"""Analytic linear model of the rate loop, assembled from the spec, independently of the FMU code.

Built from the transfer functions of docs/model.md (Hill 1988 Fig. 3 and
appendix) and the mass-spring equations with Table 1 values, written out here
again on purpose: this is the independent side of the paper's eigenvalue
cross-check, so it must not import the blocks' matrices.  Friction and the
limiters are linearized away (the limiter is its small-signal lag
1001/1.925 = 520 rad/s; no current clamp; linear valve).

Rate loop (AZ): V_RC -> limiter -> k_c -(+)- comp -> driver -> valve -> motor
-> structure, with the tachometer feeding motor rate back to the sum.

State x (25):
    [V_RL, V_AT, comp(2), i, Q, P, w_m, theta_G, q(8), qdot(8)]
    q = [theta_B, theta_1..5, theta_P1, theta_P2]   (rad), motor states psi, rad/s.
Units: V, mA, in^3/s, psi, rad, rad/s, ft.lbf.
"""
import math

import numpy as np
from scipy import signal

# ---- spec values (Hill 1988 Fig. 3, appendix, Table 1) -----------------------------------
# The amplifier sets (docs/model.md): Fig. 3, the report's simulation diagram; the appendix's
# AZ transfer functions; the appendix's formulas evaluated for EL (R_M = 7.847 kOhm).
AMPLIFIER_FIG3 = {
    "tach": (0.04852 * 464.0, 464.0),     # V per rad/s of motor rate, pole rad/s
    "comp": (16.0 * 0.4494, (5.0, 4.4), (80.0, 0.24)),   # 16(s+5)/(s+80) x 0.4494(s+4.4)/(s+0.24)
    "driver": (1200.0, 300.0),            # mA/V numerator, pole rad/s
}
AMPLIFIER_APPENDIX_AZ = {
    "tach": (0.04852 * 1006.0, 1006.0),
    "comp": (7.61, (5.0, 4.47), (0.238, 82.4)),
    "driver": (1217.0, 303.0),
}
AMPLIFIER_APPENDIX_EL = {
    "tach": (0.04852 * 1163.0, 1163.0),
    "comp": (7.77, (5.0, 4.47), (0.238, 84.01)),
    "driver": (1217.0, 303.0),
}
SPEC_AZ = {
    "limiter_pole": 1001.0 / 1.925,       # rad/s: gain 1001 into R_IN*C24 = 1.925 s
    "k_c": 960.1 / 750.0,                 # (R65 + R66) / R15
    **AMPLIFIER_FIG3,
    "valve_gain": 38.3,                   # in^3/s per mA
    "valve_tau": 1.0 / 200.0,             # s [assumed in the spec]
    "V": 1.528, "C": 0.00314, "D_over_C": 0.60, "J_M": 1.00, "N": 28730.0,
    "K_G": 2.1654e11, "J_B": 1.4965e8, "B": 2.13e8,
    "K_i": [2.238e9, 4.516e9, 3.651e9, 1.233e9, 0.564e9],
    "w2_i": [63.47, 69.09, 97.81, 189.0, 285.68],
    "J_P": [2.105e8, 1.74e8], "w2_P": [3.0936e4, 4.063e4],
    "zeta": 0.0,                          # flexible modes' damping ratio [assumed 0, as the paper]
    "zeta_P": 0.0,                        # pedestal damping ratio [assumed 0, as the paper]
    "dac_scale": 19.48,                   # V per deg/s at the rate-command input
}
SPEC_AZ_APPENDIX = dict(SPEC_AZ, **AMPLIFIER_APPENDIX_AZ)
SPEC_EL = dict(                           # Table 1 EL; the alidade in place of the pedestal
    SPEC_AZ, **AMPLIFIER_APPENDIX_EL,
    J_M=0.664, K_G=3.0759e11, J_B=8.7989e7,
    K_i=[22.61e9, 6.564e9, 1.566e9, 3.406e9, 0.699e9],
    w2_i=[218.77, 313.04, 411.12, 476.72, 656.85],
    J_P=[1.197e7, 1.098e8], w2_P=[4600.0, 1026.0])
SPECS = {"az": SPEC_AZ, "az_appendix": SPEC_AZ_APPENDIX, "el": SPEC_EL}


def dc_loop_gain(p=SPEC_AZ):
    """K_DC by hand: tach x compensation x driver x valve gain at DC over the motor's effective
    displacement V + 12 D B / (N^2 V) (leakage D carrying the axis damping's pressure)."""
    kt, pt = p["tach"]
    g, zs, ps = p["comp"]
    kd, pd = p["driver"]
    v = p["V"] + 12.0 * p["D_over_C"] * p["C"] * p["B"] / (p["N"] ** 2 * p["V"])
    return kt / pt * g * math.prod(zs) / math.prod(ps) * kd / pd * p["valve_gain"] / v


def _tf_ss(num, den):
    a, b, c, d = signal.tf2ss(num, den)
    return a, b.reshape(-1), c.reshape(-1), float(np.squeeze(d))


def structure_matrices(p=SPEC_AZ):
    """(M, D, K, g) of q = [theta_B, theta_1..5, theta_P1, theta_P2] without the gearbox:
    M q'' + D q' + K q = g T_G, with T_G = K_G (theta_G - g.q) and the encoder angle g.q
    (the gearbox pushes the bull gear forward and the base back).  ft.lbf, rad, s."""
    nm, nb = len(p["K_i"]), len(p["J_P"])
    n = 1 + nm + nb
    m = np.zeros((n, n))
    k = np.zeros((n, n))
    dmp = np.zeros((n, n))
    m[0, 0] = p["J_B"]
    dmp[0, 0] = p["B"]
    for i, (ki, w2) in enumerate(zip(p["K_i"], p["w2_i"]), start=1):
        m[i, i] = ki / w2                 # J_i = K_i / omega_i^2
        k[np.ix_([0, i], [0, i])] += ki * np.array([[1.0, -1.0], [-1.0, 1.0]])
        ci = 2.0 * p.get("zeta", 0.0) * math.sqrt(w2) * ki / w2     # c_i = 2 zeta omega_i J_i
        dmp[np.ix_([0, i], [0, i])] += ci * np.array([[1.0, -1.0], [-1.0, 1.0]])
    for j, (jp, w2) in enumerate(zip(p["J_P"], p["w2_P"]), start=1 + nm):
        m[j, j] = jp
        k[j, j] += jp * w2
        dmp[j, j] = 2.0 * p.get("zeta_P", 0.0) * math.sqrt(w2) * jp
    g = np.zeros(n)                       # encoder angle theta_E = theta_B - sum theta_P = g.q
    g[0] = 1.0
    g[1 + nm:] = -1.0
    return m, dmp, k, g


def rate_loop(p=SPEC_AZ):
    """(A, B, C, names): x' = A x + B [V_RC], outputs C x = [motor rate, axis rate deg/s, V_AT,
    encoder angle rad, e (summing junction)]."""
    m, dmp, k, g = structure_matrices(p)
    nq = m.shape[0]
    ac, bc, cc, dc = _tf_ss(p["comp"][0] * np.poly([-z for z in p["comp"][1]]),
                            np.poly([-q for q in p["comp"][2]]))
    n = 9 + 2 * nq
    VRL, VAT, C0, I, Q, P, W, TG = 0, 1, 2, 4, 5, 6, 7, 8
    q0, v0 = 9, 9 + nq
    a = np.zeros((n, n))
    b = np.zeros((n, 1))
    lp = p["limiter_pole"]
    a[VRL, VRL], b[VRL, 0] = -lp, lp
    kt, pt = p["tach"]
    a[VAT, VAT], a[VAT, W] = -pt, kt
    e_row = np.zeros(n)                   # e = k_c V_RL - V_AT
    e_row[VRL], e_row[VAT] = p["k_c"], -1.0
    a[C0:C0 + 2, C0:C0 + 2] = ac
    a[C0:C0 + 2] += np.outer(bc, e_row)
    v_ra = np.zeros(n)                    # V_RA = cc.xc + dc e
    v_ra[C0:C0 + 2] = cc
    v_ra += dc * e_row
    kd, pd = p["driver"]
    a[I] += kd * v_ra
    a[I, I] -= pd
    a[Q, I] = p["valve_gain"] / p["valve_tau"]
    a[Q, Q] = -1.0 / p["valve_tau"]
    cap, lk = p["C"], p["D_over_C"] * p["C"]
    a[P, Q], a[P, W], a[P, P] = 1.0 / cap, -p["V"] / cap, -lk / cap
    t_g = np.zeros(n)                     # gearbox torque T_G = K_G (theta_G - g.q)
    t_g[TG] = p["K_G"]
    t_g[q0:q0 + nq] = -p["K_G"] * g
    a[W, P] = p["V"] / 12.0 / p["J_M"]
    a[W] -= t_g / p["N"] / p["J_M"]       # reaction torque reflected to the motor
    a[TG, W] = 1.0 / p["N"]
    minv = np.linalg.inv(m)
    a[q0:q0 + nq, v0:v0 + nq] = np.eye(nq)
    a[v0:v0 + nq, q0:q0 + nq] = -minv @ k
    a[v0:v0 + nq] += np.outer(minv @ g, t_g)
    a[v0:v0 + nq, v0:v0 + nq] -= minv @ dmp
    c = np.zeros((5, n))
    c[0, W] = 1.0
    c[1, W] = math.degrees(1.0) / p["N"]
    c[2, VAT] = 1.0
    c[3, q0:q0 + nq] = g
    c[4] = e_row
    return a, b, c, ("motor_rate", "axis_rate_deg_s", "tach_voltage", "encoder_angle", "e")


def eigenvalues(p=SPEC_AZ):
    """Eigenvalues [1/s] of the rate-loop portion, sorted by |lambda| then imaginary part."""
    return sort_eigenvalues(np.linalg.eigvals(rate_loop(p)[0]))


def sort_eigenvalues(lam):
    lam = np.asarray(lam)
    return lam[np.lexsort((lam.imag, np.round(np.abs(lam), 6)))]


def open_loop(p=SPEC_AZ):
    """(A, B, C) of the loop broken at the tachometer: input e at the summing junction,
    output V_AT; L(s) = V_AT/e is the rate loop's loop gain (negative feedback)."""
    a, b, c, _ = rate_loop(p)
    n = a.shape[0]
    ac, bc, cc, dc = _tf_ss(p["comp"][0] * np.poly([-z for z in p["comp"][1]]),
                            np.poly([-q for q in p["comp"][2]]))
    a_ol = a.copy()
    # remove the summing-junction feedback (e depends on V_RL, V_AT) and feed e from outside
    a_ol[2:4, :] = 0.0
    a_ol[2:4, 2:4] = ac
    a_ol[4, :] = 0.0
    a_ol[4, 2:4] = p["driver"][0] * cc
    a_ol[4, 4] = -p["driver"][1]
    b_ol = np.zeros((n, 1))
    b_ol[2:4, 0] = bc
    b_ol[4, 0] = p["driver"][0] * dc
    c_ol = np.zeros((1, n))
    c_ol[0, 1] = 1.0
    return a_ol, b_ol, c_ol


def freq_response(a, b, c, w):
    """Complex response C (jw I - A)^-1 B at frequencies w [rad/s] (SISO)."""
    n = a.shape[0]
    eye = np.eye(n)
    return np.array([(c @ np.linalg.solve(1j * wk * eye - a, b)).item() for wk in w])


def margins(p=SPEC_AZ, w_min=0.05, w_max=2000.0, points=8000):
    """Rate-loop stability margins and bandwidth of the spec p, by margins.loop_margins (its
    keys; the grid refined across every open- and closed-loop pole, so the needle-thin
    resonances of the undamped pedestal modes are not stepped over): gain_margin_db is the
    worst over all phase crossovers, gain_margin_first_db the first's (the classical figure).
    Loop broken at the tachometer (L = V_AT / e); closed loop V_RC -> axis rate, scaled to
    axis deg/s per deg/s of rate command (closed_loop_dc, at 19.48 V per deg/s)."""
    from .margins import Response, continuous_modes, loop_margins
    a_ol, b_ol, c_ol = open_loop(p)
    a, b, c, _ = rate_loop(p)
    open_r, closed_r = Response(a_ol, b_ol, c_ol), Response(a, b, c[1:2])
    return loop_margins(lambda ws: open_r(1j * np.asarray(ws)),
                        lambda ws: closed_r(1j * np.asarray(ws)) * p["dac_scale"], w_min, w_max,
                        points, continuous_modes(a_ol) + continuous_modes(a))


def reduced_rate_loop(p=SPEC_AZ, w_fit=1.0):
    """(gain, tau): the rate loop as k / (tau s + 1) from rate command [deg/s] to axis rate
    [deg/s] for position-loop design: k the closed-loop DC gain, tau [s] matching the phase
    of the full rate loop at w_fit [rad/s] (near the position loop's crossover)."""
    a, b, c, _ = rate_loop(p)
    k = abs(freq_response(a, b, c[1:2], [1e-5])[0]) * p["dac_scale"]
    ph = np.angle(freq_response(a, b, c[1:2], [w_fit])[0])
    return k, math.tan(-ph) / w_fit


def hydraulic_resonance(p=SPEC_AZ):
    """sqrt(V^2 / (12 C J_M)) [rad/s]: the oil column against the motor inertia alone."""
    return math.sqrt(p["V"] ** 2 / (12 * p["C"] * p["J_M"]))
