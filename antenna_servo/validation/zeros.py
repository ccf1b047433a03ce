"""The report's second linear cross-check: transfer-function zeros of the rate loop.

Hill 1988, Sec. III: the zeros computed from the simulation program's linear matrices were
"unreasonable" until the "inertia and stiffness parameters" were scaled "according to the
square of the gear ratio"; then they agreed with his earlier linear model.  Here:

* analytic: linear_model.rate_loop, as assembled (structure in axis units, inertias ~1e8
  ft.lbf.s^2, stiffnesses ~1e11 ft.lbf/rad, gear ratio 28730 in the couplings), and scaled:
  every structural inertia, stiffness and damping divided by N^2 and N set to 1, i.e. the
  structure referred to the motor shaft;
* coupled FMUs: the continuous (A, B) of the four rate-loop FMUs, each block's (A_i, B_i) the
  log of its own exact one-step map with held inputs, C_i its outputs at a set state, closed
  by the loop's connections (linearize_fmus.RateLoopFmus.continuous_system: no step-size
  error, so no extrapolation); scaled by the state transformation that multiplies every
  structure angle and rate by N (the same referral to the motor shaft, done on the FMU's own
  coordinates).  The coupled co-simulation's map with Richardson extrapolation, which the
  eigenvalue check uses, is not fit for zeros: its amplified round-off moved the encoder-rate
  zeros by up to 3.3e-2 1/s depending on the CPU's SIMD kernels; this route agrees with the
  analytic zeros to about 1e-10 relative.

Zeros are the finite generalized eigenvalues of the Rosenbrock pencil
([[A, B], [C, 0]], [[I, 0], [0, 0]]) (scipy's QZ), for the input V_RC [V] and the outputs motor
rate and encoder (axis) rate.  They include the rate loop's decoupling zero at 0 (the position
mode, invisible in a rate).  The state is first balanced (a diagonal similarity, LAPACK's
gebal through scipy's matrix_balance), which leaves the zeros unchanged and does for any
basis what Hill's scaling by N^2 did for his: without it the QZ of the unscaled model returns
spurious zeros far out, and even the scaled FMU system loses six digits on its lightly damped
zeros (4e-6 1/s at 7.96 rad/s).
"""
import numpy as np
from scipy.linalg import eig, matrix_balance

from . import cases, linear_model, linearize_fmus

OUTPUTS = ("motor_rate", "encoder_rate")
BAND = 1000.0                        # rad/s: zeros compared below this (the loop's band and more)
# The blocks' map step: any step with |Im(lambda)| h < pi gives the same (A, B) to round-off
# (1 ms and 0.25 ms agree to 1e-10 1/s in the zeros).
H = 1e-3
# The agreement asked of the FMU zeros: |difference| <= ZERO_TOL * max(1, |z|).  Measured:
# 6e-11 at most (numpy without AVX2, OpenBLAS Sandybridge and Nehalem alike); the bound leaves
# four decades for other CPUs and compilers.
ZERO_TOL = 1e-6
STRUCT0 = 8                          # FMU state X: amplifier 5, valve 1, motor 2, structure 17


def invariant_zeros(a, b, c, big=1e9, balance=True):
    """Finite invariant zeros [1/s] of (A, B, C, D = 0), SISO, sorted by |z| then imag.
    balance=False: the pencil as assembled (how Hill's program met the conditioning problem)."""
    n = a.shape[0]
    if balance:
        _, (s, _) = matrix_balance(a, permute=False, separate=True)
        a, b, c = a / s[:, None] * s[None, :], b / s, c * s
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


def fmu_system(case=None, h=H, fmus=None):
    """(A, B, {output: C row}) of the coupled rate-loop FMUs, in their own state units.
    fmus: a linearize_fmus.RateLoopFmus to use (and leave open), else one made for `case`."""
    own = fmus is None
    if own:
        fmus = linearize_fmus.RateLoopFmus(
            case or cases.limit_cycle_case(1.0, overrides=cases.NO_FRICTION))
    try:
        a, b = fmus.continuous_system(h)
        n, n_struct = fmus.n, fmus.n_struct
    finally:
        if own:
            fmus.close()
    # structure_dynamics state order: theta_G, theta_B, w_B, theta_1..5, w_1..5, theta_P, w_P
    w_b, w_p = STRUCT0 + 2, [STRUCT0 + 15, STRUCT0 + 16]
    c_w, c_e = np.zeros(n), np.zeros(n)
    c_w[7] = 1.0
    c_e[w_b], c_e[w_p] = 1.0, -1.0
    assert n_struct == 17
    return a, b, {"motor_rate": c_w, "encoder_rate": c_e}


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


def largest_difference(ref, got):
    """The largest |difference| of matched zeros relative to max(1, |z|), or inf when the
    counts differ (a zero lost or gained is a disagreement, not a number)."""
    if len(ref) != len(got):
        return np.inf
    m = linearize_fmus._match(ref, got)
    return float(np.max(np.abs(m - ref) / np.maximum(1.0, np.abs(ref)), initial=0.0))


def agree(ref, got, tol=ZERO_TOL):
    """The cross-check's verdict: the same number of in-band zeros, each within tol."""
    return largest_difference(in_band(ref), in_band(got)) <= tol


def unbalanced_zeros(p=linear_model.SPEC_AZ):
    """{scaled: {output: zeros}} of the analytic system's pencil as assembled, not balanced."""
    out = {}
    for scaled in (False, True):
        a, b, cs = analytic_system(p, scaled)
        out[scaled] = {k: invariant_zeros(a, b, c, balance=False) for k, c in cs.items()}
    return out


def all_zeros(p=linear_model.SPEC_AZ, case=None, fmus=None):
    """{(source, scaled): {output: zeros}} for source analytic / fmus (every finite zero,
    balanced pencils)."""
    out = {}
    for scaled in (False, True):
        a, b, cs = analytic_system(p, scaled)
        out["analytic", scaled] = {k: invariant_zeros(a, b, c) for k, c in cs.items()}
    a, b, cs = fmu_system(case, fmus=fmus)
    out["fmus", False] = {k: invariant_zeros(a, b, c) for k, c in cs.items()}
    a, b, cs = scale_system(a, b, cs, fmu_scaling(a.shape[0], p["N"]))
    out["fmus", True] = {k: invariant_zeros(a, b, c) for k, c in cs.items()}
    return out
