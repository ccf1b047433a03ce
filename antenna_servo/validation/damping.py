"""The loop margins against the assumed structural damping.

Hill 1988's structure model (Fig. 7, Table 1) has no modal damping: its flexible modes and the
pedestal (AZ) / alidade (EL) modes are undamped, and the only dissipation they see is the axis
damping B through the drive.  The pedestal modes at 178.6 and 205.1 rad/s then have a damping
ratio of about 5e-6, and the AZ rate loop's gain has needle-thin resonances there that set its
worst gain margin.  The structure block's damping ratios (structure.modal_damping for the five
flexible modes, structure.base_damping for the pedestal/alidade modes; the analytic model's
zeta and zeta_P) default to 0, as the paper.  This module varies them together and reports the
worst and the first (classical) gain margin of the rate loop and the position loop, analytic
(validation.linear_model, position_loop) and, at chosen points, from the coupled FMUs
(validation.linearize).
"""
from . import linear_model, position_loop

ZETAS = (0.0, 0.005, 0.01, 0.02)            # 1: damping ratios of the table
AXES = (("az", linear_model.SPEC_AZ), ("el", linear_model.SPEC_EL))
#: (axis, zeta) measured on the coupled FMUs as well
FMU_POINTS = (("az", 0.0), ("az", 0.01), ("el", 0.01))
LABELS = {"all": "all (flexible and base)", "base": "pedestal/alidade only"}
KEYS = ("gain_margin_db", "phase_crossover", "gain_margin_first_db", "phase_crossover_first")


WHICH = ("all", "base")         # damped: every structural mode, or the pedestal/alidade modes only


def damped(p, zeta, which="all"):
    """The analytic spec p with the damping ratio zeta [1] on every structural mode (which =
    "all") or on the pedestal/alidade modes only ("base")."""
    return dict(p, zeta=zeta if which == "all" else 0.0, zeta_P=zeta)


def structure_overrides(zeta, which="all"):
    """The structure block's parameters for the same damping."""
    return {"modal_damping": float(zeta) if which == "all" else 0.0, "base_damping": float(zeta)}


def _pick(m):
    return {k: m[k] for k in KEYS}


def table(zetas=ZETAS, axes=AXES, which=WHICH):
    """Rows {axis, which, zeta, rate: {...}, position: {...}} of the analytic model, each loop's
    worst gain margin [dB] and its phase crossover [rad/s], and the first crossover's (KEYS)."""
    rows = []
    for axis, p in axes:
        for wh in which:
            for z in zetas:
                q = damped(p, z, wh)
                rows.append({"axis": axis, "which": wh, "zeta": z,
                             "rate": _pick(linear_model.margins(q)),
                             "position": _pick(position_loop.margins(q))})
    return rows


def fmu_check(points=FMU_POINTS, h=1e-4):
    """Rows {axis, zeta, rate, position, analytic_rate, analytic_position} of the same margins
    measured on the coupled FMUs at step h [s] (linearize.measure)."""
    from antenna_servo.validation import linearize
    rows = []
    for axis, z in points:
        rate, pos = linearize.measure(axis, h, damping=z)
        rows.append({"axis": axis, "zeta": z, "rate": _pick(rate.margins),
                     "position": _pick(pos.margins), "analytic_rate": _pick(rate.analytic["margins"]),
                     "analytic_position": _pick(pos.analytic["margins"])})
    return rows


def table_lines(rows):
    """Markdown lines of table()'s rows."""
    out = ["| axis | modes damped | zeta | rate loop: worst GM [dB] at [rad/s] | first phase crossover GM [dB] "
           "at [rad/s] | position loop: worst GM [dB] at [rad/s] | first phase crossover GM [dB] "
           "at [rad/s] |", "|---|---|---|---|---|---|---|"]
    f = lambda m, a, b: f"{m[a]:.2f} at {m[b]:.1f}"   # noqa: E731
    for r in rows:
        out.append(f"| {r['axis'].upper()} | {LABELS[r['which']]} | {r['zeta']:g} | "
                   f"{f(r['rate'], 'gain_margin_db', 'phase_crossover')} | "
                   f"{f(r['rate'], 'gain_margin_first_db', 'phase_crossover_first')} | "
                   f"{f(r['position'], 'gain_margin_db', 'phase_crossover')} | "
                   f"{f(r['position'], 'gain_margin_first_db', 'phase_crossover_first')} |")
    return out
