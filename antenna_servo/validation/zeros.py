"""The report's second linear cross-check: transfer-function zeros of the rate loop.

Hill 1988, Sec. III: the zeros computed from the simulation program's linear matrices were
"unreasonable" until the "inertia and stiffness parameters" were scaled "according to the
square of the gear ratio"; then they agreed with his earlier linear model.  Here:

* analytic: linear_model.rate_loop, as assembled (structure in axis units, inertias ~1e8
  ft.lbf.s^2, stiffnesses ~1e11 ft.lbf/rad, gear ratio 28730 in the couplings), and scaled:
  every structural inertia, stiffness and damping divided by N^2 and N set to 1, i.e. the
  structure referred to the motor shaft;
* coupled FMUs: the continuous (A, B) of the four rate-loop FMUs, from their one-step map with
  the rate command as input (linearize_fmus.RateLoopFmus): log of the augmented map
  [[Phi_h, Gamma_h], [0, 1]] / h = [[A, B], [0, 0]] + O(h), Richardson-extrapolated in h
  entrywise; scaled by the state transformation that multiplies every structure angle and rate
  by N (the same referral to the motor shaft, done on the FMU's own coordinates).

Zeros are the finite generalized eigenvalues of the Rosenbrock pencil
([[A, B], [C, 0]], [[I, 0], [0, 0]]) (scipy's QZ), for the input V_RC [V] and the outputs motor
rate and encoder (axis) rate.  They include the rate loop's decoupling zero at 0 (the position
mode, invisible in a rate).
"""
import numpy as np
from scipy.linalg import eig, logm

from . import cases, linear_model, linearize_fmus

OUTPUTS = ("motor_rate", "encoder_rate")
BAND = 1000.0                        # rad/s: zeros compared below this (the loop's band and more)
# Steps of the FMU map: zeros are more sensitive than eigenvalues, and Richardson amplifies the
# round-off of finer maps; 1, 0.5, 0.25 ms measured best (encoder-rate zeros within 3.4e-3 1/s,
# against 0.06 at 1 ms / 4 levels and 0.7 at 0.1 ms / 3 levels).
H0, LEVELS = 1e-3, 3
STRUCT0 = 8                          # FMU state X: amplifier 5, valve 1, motor 2, structure 17


def invariant_zeros(a, b, c, big=1e9):
    """Finite invariant zeros [1/s] of (A, B, C, D = 0), SISO, sorted by |z| then imag."""
    n = a.shape[0]
    m = np.block([[a, b.reshape(n, 1)], [c.reshape(1, n), np.zeros((1, 1))]])
    e = np.zeros((n + 1, n + 1))
    e[:n, :n] = np.eye(n)
    z = eig(m, e, right=False)
    z = z[np.isfinite(z) & (np.abs(z) < big)]
    return linear_model.sort_eigenvalues(z)


def scaled_spec(p):
    """The spec with the structure referred to the motor shaft: J, K, B over N^2, N = 1."""
    n2 = p["N"] ** 2
    return dict(p, N=1.0, K_G=p["K_G"] / n2, J_B=p["J_B"] / n2, B=p["B"] / n2,
                K_i=[k / n2 for k in p["K_i"]], J_P=[j / n2 for j in p["J_P"]])


def analytic_system(p=linear_model.SPEC_AZ, scaled=False):
    """(A, B, {output: C row}) of the analytic rate loop (motor rate, encoder rate)."""
    q = scaled_spec(p) if scaled else p
    a, b, c, _ = linear_model.rate_loop(q)
    nq = (a.shape[0] - 9) // 2
    enc_rate = np.zeros(a.shape[0])
    enc_rate[9 + nq:] = c[3, 9:9 + nq]          # the encoder angle's row, on the rates
    return a, b[:, 0], {"motor_rate": c[0], "encoder_rate": enc_rate}


def fmu_system(case=None, h0=H0, levels=LEVELS):
    """(A, B, {output: C row}) of the coupled rate-loop FMUs, in their own state units."""
    case = case or cases.limit_cycle_case(1.0, overrides=cases.NO_FRICTION)
    fmus = linearize_fmus.RateLoopFmus(case)
    try:
        n = fmus.n
        tables = []
        for k in range(levels):
            h = h0 / 2 ** k
            aug = np.zeros((n + 1, n + 1))
            aug[:n, :n] = fmus.step_map(h)
            aug[:n, n] = fmus.input_map(h)
            aug[n, n] = 1.0
            tables.append(np.real(logm(aug)) / h)
        n_struct = fmus.n_struct
    finally:
        fmus.close()
    for p in range(1, levels):                  # Richardson, step ratio 2, error series in h
        tables = [(2 ** p * tables[i + 1] - tables[i]) / (2 ** p - 1) for i in range(len(tables) - 1)]
    m = tables[0]
    # structure_dynamics state order: theta_G, theta_B, w_B, theta_1..5, w_1..5, theta_P, w_P
    w_b, w_p = STRUCT0 + 2, [STRUCT0 + 15, STRUCT0 + 16]
    c_w, c_e = np.zeros(n), np.zeros(n)
    c_w[7] = 1.0
    c_e[w_b], c_e[w_p] = 1.0, -1.0
    assert n_struct == 17
    return m[:n, :n], m[:n, n], {"motor_rate": c_w, "encoder_rate": c_e}


def fmu_scaling(n, gear_ratio):
    """Diagonal T: X' = T X with the structure's angles and rates multiplied by N."""
    t = np.ones(n)
    t[STRUCT0:] = gear_ratio
    return t


def scale_system(a, b, cs, t):
    ti = 1.0 / t
    return a * t[:, None] * ti[None, :], b * t, {k: c * ti for k, c in cs.items()}


def in_band(z, band=BAND):
    return z[np.abs(z) < band]


def all_zeros(p=linear_model.SPEC_AZ, case=None):
    """{(source, scaled): {output: zeros}} for source analytic / fmus (every finite zero)."""
    out = {}
    for scaled in (False, True):
        a, b, cs = analytic_system(p, scaled)
        out["analytic", scaled] = {k: invariant_zeros(a, b, c) for k, c in cs.items()}
    a, b, cs = fmu_system(case)
    out["fmus", False] = {k: invariant_zeros(a, b, c) for k, c in cs.items()}
    a, b, cs = scale_system(a, b, cs, fmu_scaling(a.shape[0], p["N"]))
    out["fmus", True] = {k: invariant_zeros(a, b, c) for k, c in cs.items()}
    return out
