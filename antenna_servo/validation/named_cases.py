"""The report's two configurations as runnable cases: Fig. 9 (linear equivalents) and DSS-14
(Fig. 10, with the 150 psi bias torque), and the friction split across the gearbox.

Each is a parameter set of the package (servo_package/topology.py: fig9, dss14) and a validation case
here (cases.Case with axis = the set name), so the master, the engines and the validation run
the same values.  The split moves a fraction f of the motor's Coulomb and static friction to
the axis side of the gearbox (structure.axis_coulomb_friction = f x 44.57 ft.lbf x N): the
report's "unknown" distribution.  The monolithic reference has no axis friction, so the split
runs through the FMUs only.
"""
from . import cases, cosim_loop, metrics, reference_model
from .physics import axis_parameters


def split_overrides(fraction, set_name="dss14"):
    """Overrides moving `fraction` of the motor's friction across the gearbox."""
    m = axis_parameters("motor", set_name)
    n = axis_parameters("structure", set_name)["gear_ratio"]
    return {"motor": {"coulomb_friction": m["coulomb_friction"] * (1 - fraction),
                      "static_friction": m["static_friction"] * (1 - fraction)},
            "structure": {"axis_coulomb_friction": m["coulomb_friction"] * fraction * n}}


def run(set_name, stop_time=40.0, start=15.0, reference=True, overrides=None):
    """(co-simulation record, its metrics, reference metrics or None) of the 3-count step."""
    case = cases.limit_cycle_case(stop_time, axis=set_name, overrides=overrides or {})
    cs = cosim_loop.simulate(case, 1e-3)
    mr = metrics.limit_cycle(reference_model.simulate(case), start) if reference else None
    return cs, metrics.limit_cycle(cs, start), mr
