"""Sensitivity of the limit cycle to friction levels, DAC resolution, valve hysteresis and deadband.

Hook for the sweep tool (not run by the report yet): `points()` lists the
parameter variations, `run_point(point)` simulates one and returns its
limit-cycle metrics (a plain, picklable function of a plain dict, so any
parallel map -- a Dask bag/futures map, multiprocessing -- can call it), and
`sweep(map_fn)` runs them all with the given map.
"""
import functools

from . import cases, metrics, reference_model

STATIC_PSI = [380.0, 400.0, 420.0, 440.0, 460.0]      # static friction, psi equivalent
COULOMB_PSI = [300.0, 325.0, 350.0, 375.0, 400.0]     # Coulomb friction, psi equivalent
DAC_BITS = [10, 11, 12, 13, 14, 16]
HYSTERESIS_MA = [0.0, 0.02, 0.05, 0.1, 0.2]
DEADBAND_MA = [0.0, 0.02, 0.05, 0.1, 0.2]
PSI_TO_FTLBF = 1.528 / 12.0                           # motor displacement V / 12 [paper]


def points():
    """One-at-a-time variations about the AZ limit-cycle case: [{"parameter", "value"}]."""
    out = [{"parameter": "static_friction_psi", "value": v} for v in STATIC_PSI]
    out += [{"parameter": "coulomb_friction_psi", "value": v} for v in COULOMB_PSI]
    out += [{"parameter": "dac_bits", "value": v} for v in DAC_BITS]
    out += [{"parameter": "valve_hysteresis_mA", "value": v} for v in HYSTERESIS_MA]
    out += [{"parameter": "valve_deadband_mA", "value": v} for v in DEADBAND_MA]
    return out


def case_for(point, stop_time=40.0):
    base = cases.limit_cycle_case(stop_time)
    name, v = point["parameter"], point["value"]
    if name == "dac_bits":
        return base.with_(dac=dict(base.dac, bits=int(v)))
    over = {"static_friction_psi": {"motor": {"static_friction": v * PSI_TO_FTLBF}},
            "coulomb_friction_psi": {"motor": {"coulomb_friction": v * PSI_TO_FTLBF}},
            "valve_hysteresis_mA": {"valve": {"hysteresis": v}},
            "valve_deadband_mA": {"valve": {"deadband": v}}}[name]
    return base.with_(overrides=over)


def run_point(point, stop_time=40.0, simulate=reference_model.simulate):
    """Limit-cycle metrics of one variation (reference model by default; pass the
    co-simulation's simulate to sweep the FMUs)."""
    r = simulate(case_for(point, stop_time))
    return {**point, **metrics.limit_cycle(r, start=stop_time * 0.4)}


def sweep(map_fn=map, stop_time=40.0):
    return list(map_fn(functools.partial(run_point, stop_time=stop_time), points()))
