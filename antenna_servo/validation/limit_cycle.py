"""The paper's limit-cycle case (Fig. 9 simulation, Fig. 10 DSS-14 test): AZ, 3-count step.

What the OCR of Hill 1988 lets us read from the figures is only their axis
scales (the curves are lost); PAPER lists those, in the figures' units.
"""
from . import cases, cosim_loop, metrics, reference_model

PAPER = {
    "fig9_pressure_axis_psi": "to ~600 (a)",
    "fig9_axis_rate_axis_deg_s": "about +-0.001 to 0.0015 (b)",
    "fig9_encoder_axis_deg": "~0.0015 to 0.002 (e) (3 counts = 0.00103 deg)",
    "fig10_valve_current_axis_mA": "+-0.2 (c)",
    "fig10_axis_rate_ticks_deg_s": "0.0006, 0.0009 (b)",
    "static_friction_psi": 420.0,
    "coulomb_friction_psi": 350.0,
}


def run(stop_time=40.0, h=1e-3, h_ref=1e-4, start=15.0, controller=None, overrides=None,
        axis="az"):
    """(case, co-simulation record, reference record, their limit-cycle metrics); axis: the
    parameter set (az, el, fig9, dss14, ...)."""
    case = cases.limit_cycle_case(stop_time, controller=controller, overrides=overrides or {},
                                  axis=axis)
    cs = cosim_loop.simulate(case, h)
    ref = reference_model.simulate(case, h_ref)
    return case, cs, ref, metrics.limit_cycle(cs, start), metrics.limit_cycle(ref, start)


def passes_static_friction(m, static_psi=PAPER["static_friction_psi"]):
    """The pressure swings past the static-friction level in both directions."""
    return m["pressure_max"] > static_psi and m["pressure_min"] < -static_psi


def run_orchestrator(ssp="build/antenna_servo.ssp", stop_time=40.0, start=15.0):
    """Limit-cycle metrics of the same case run by the project's master (orchestrator API),
    or None when the orchestrator or the SSP package is not available."""
    import math
    from pathlib import Path

    import numpy as np
    try:
        from antenna_servo import orchestrator
        from antenna_servo.servo import system as servo_system
    except ImportError:
        return None
    if not Path(ssp).exists():
        return None
    system = servo_system.load(ssp, parameter_set="az")
    res = system.run(stop_time=stop_time, inputs={"position_command": "step:3counts@0"},
                     output_interval=0.001)
    t = np.asarray(res.time)
    r = {"time": t, "pressure": np.asarray(res["motor.pressure"]),
         "axis_rate": np.degrees(np.asarray(res["motor.bullgear_rate"])),
         "valve_current": np.asarray(res["amplifier.valve_current"]),
         "encoder_counts": np.asarray(res["structure.encoder_counts"]),
         "position_command": np.full(len(t), math.radians(3 * cases.COUNT_DEG))}
    return metrics.limit_cycle(r, start)
