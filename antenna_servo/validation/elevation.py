"""The elevation axis, validated like azimuth: rate-loop eigenvalues and margins, a position step,
the friction limit cycle, and the gain margin's sensitivity to the assumed alidade coupling.

EL parameters: Table 1 EL values; the amplifier from the appendix formulas for EL
(fmus/amplifier/amplifier_circuit.py, APPENDIX_ELEVATION); the same PID equivalent and friction
as AZ (Table 1 gives one friction for both axes).

The alidade (Hill's Fig. 8b, eq. 7) is where the EL rate loop's margin is decided: its two modes
(J_A = 1.197e7, 1.098e8 ft.lbf.s^2, omega^2 = 4600, 1026 (rad/s)^2: stiffnesses 5.5e10 and
1.13e11 ft.lbf/rad) are softer than the gearbox (3.08e11 ft.lbf/rad), and how they couple to the
drive is our assumption (structure_dynamics: two parallel base modes driven by the gearbox
reaction, the motor housing on the base, encoder = bull gear - base).  alidade_sensitivity()
varies that assumption: both alidade stiffnesses scaled together, each alone, and a rigid alidade.
"""
import numpy as np

from . import cases, cosim_loop, linear_model, limit_cycle, linearize_fmus, metrics, reference_model

STEP_DEG = 0.01                       # deg: the position step (as the AZ controller check)
STIFFNESS_SCALES = (0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 4.0)


def el_case(stop_time, command):
    return cases.Case("el", command, stop_time, axis="el")


def eigen_check(h0=1e-4, levels=4):
    """(analytic, FMU-extrapolated (matched), agree flags) for the EL rate loop."""
    ref = linear_model.eigenvalues(linear_model.SPEC_EL)
    fmus = linearize_fmus.RateLoopFmus(el_case(1.0, cases.Command()).with_(
        overrides=cases.NO_FRICTION))
    try:
        lam, _ = linearize_fmus.eigenvalues(h0, levels, fmus=fmus)
    finally:
        fmus.close()
    lam = linearize_fmus._match(ref, lam)
    return ref, lam, linearize_fmus.agree(ref, lam)


def _scaled(p, scales):
    """The spec with the alidade modes' stiffness J_A omega_A^2 scaled (inertia kept)."""
    return dict(p, w2_P=[w2 * s for w2, s in zip(p["w2_P"], scales)])


def alidade_sensitivity(p=linear_model.SPEC_EL, scales=STIFFNESS_SCALES):
    """Rows (label, scale of mode 1, scale of mode 2, margins dict) of the EL rate loop as the
    alidade stiffness moves about Table 1's, and with the alidade rigid (no base modes)."""
    rows = []
    for s in scales:
        rows.append(("both", s, s, linear_model.margins(_scaled(p, (s, s)))))
    for s in (0.5, 2.0):
        rows.append(("mode 1 only", s, 1.0, linear_model.margins(_scaled(p, (s, 1.0)))))
        rows.append(("mode 2 only", 1.0, s, linear_model.margins(_scaled(p, (1.0, s)))))
    rows.append(("rigid", np.inf, np.inf, linear_model.margins(dict(p, J_P=[], w2_P=[]))))
    return rows


def step_runs(duration=8.0, h=1e-3):
    """(co-simulation, reference, their step metrics at +-5 %) of a 0.01 deg EL step."""
    case = el_case(duration, cases.Command(step_deg=STEP_DEG))
    cs, ref = cosim_loop.simulate(case, h), reference_model.simulate(case)
    return cs, ref, metrics.step(cs, STEP_DEG, 0.05), metrics.step(ref, STEP_DEG, 0.05)


def limit_cycle_runs(stop_time=40.0, h=1e-3, start=15.0):
    """(case, co-simulation, reference, their limit-cycle metrics) of the 3-count EL step."""
    return limit_cycle.run(stop_time, h, start=start, axis="el")
