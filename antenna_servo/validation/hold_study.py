"""Accuracy per cost of the orchestrator's default, its holds and its error-controlled step,
on the paper's limit cycle (3-count step), against two judges: the monolithic reference
(reference_model.py, 0.1 ms; the AZ set) and a converged run of the same FMUs (zoh at
CONVERGED_STEP, every block at that step; any parameter set).

For each configuration the project's master (orchestrator API, the built package) runs the
case; each judge runs it once.  All are recorded every 10 ms.  Reported per configuration and
judge:

  pressure amplitude error [psi]  |A - A_ref|, A = half the peak-to-peak pressure after 20 s
  period error [s]                period - period_ref (mean spacing of upward zero crossings
                                  of pressure after 20 s)
  max |dp| [psi]                  largest pointwise pressure difference over the whole run
  FMU steps                       doStep calls of all six blocks (rejected ones included)
  wall [s]                        the run's wall time

A fixed step h is obtained by giving every continuous block max_step = h / (the hold's step
ratio), so the negotiation lands on h itself (steps dividing the 10 ms rows and 50 ms samples).
"""
import math
import time
from pathlib import Path

import numpy as np

from . import cases, metrics, reference_model

ROOT = Path(__file__).resolve().parents[2]
SSP = ROOT / "build" / "antenna_servo.ssp"
CONTINUOUS = ("amplifier", "valve", "motor", "structure")
ROW = 0.01          # s between recorded rows (every step below divides it)
START = 20.0        # s: the limit cycle is measured after this

#: tolerances of the error-controlled step, in each destination input's unit: half the largest
#: per-step defect the 1 ms zero-order hold shows on the limit-cycle case (its estimate of the
#: same quantity), times `scale`
BASE_TOLERANCES = {"valve.valve_current": 0.042, "motor.flow": 0.87, "amplifier.motor_rate": 0.0058,
                   "structure.motor_rate": 0.0058, "motor.load_torque": 0.046}

CONFIGS = [
    ("default", None, None),
    ("zoh", 5e-4, None), ("zoh", 1e-3, None), ("zoh", 2e-3, None),
    ("foh", 1e-3, None), ("foh", 2.5e-3, None), ("foh", 5e-3, None),
    ("soh", 1e-3, None), ("soh", 2e-3, None), ("soh", 2.5e-3, None), ("soh", 5e-3, None),
    ("error-controlled zoh", None, 1.0), ("error-controlled foh", None, 1.0),
    ("error-controlled foh", None, 4.0),
]
#: the converged run, the second judge: zoh at 62.5 us, every block at that step (zoh at
#: 0.125 ms agrees with it to 0.27 psi on the AZ case)
CONVERGED_STEP = 6.25e-5
#: the parameter sets the bench measures (the reference model is the AZ one)
PARAMETER_SETS = ("az", "el", "fig9")


def hold_of(name):
    """The hold a configuration asks for (None: the run's default)."""
    return None if name == "default" else \
        "foh" if "foh" in name else "soh" if "soh" in name else "zoh"


def reference(stop_time=40.0, h_ref=1e-4):
    case = cases.limit_cycle_case(stop_time)
    return reference_model.simulate(case, h_ref, record_step=ROW)


def _series(res):
    t = np.asarray(res.time)
    return {"time": t, "pressure": np.asarray(res["motor.pressure"]),
            "axis_rate": np.degrees(np.asarray(res["motor.bullgear_rate"])),
            "valve_current": np.asarray(res["amplifier.valve_current"]),
            "encoder_counts": np.asarray(res["structure.encoder_counts"]),
            "position_command": np.full(len(t), math.radians(3 * cases.COUNT_DEG))}


RECORD = ["motor.pressure", "motor.bullgear_rate", "amplifier.valve_current",
          "structure.encoder_counts"]


def converged(stop_time=40.0, ssp=SSP, parameter_set="az"):
    """The converged co-simulation's series (zoh at CONVERGED_STEP, every block)."""
    from antenna_servo.servo import system as servo_system
    system = servo_system.load(ssp, parameter_set=parameter_set)
    res = system.run(stop_time=stop_time, inputs={"position_command": "step:3counts@0"},
                     output_interval=ROW, hold="zoh", step=CONVERGED_STEP, uniform=True,
                     record=RECORD, error_estimate=False)
    return _series(res)


def _against(s, ref, start):
    """(amplitude error, period error, max |dp|) of series s against series ref."""
    m, mr = metrics.limit_cycle(s, start), metrics.limit_cycle(ref, start)
    k = min(len(s["time"]), len(ref["time"]))
    return (abs(m["pressure_amplitude"] - mr["pressure_amplitude"]), m["period"] - mr["period"],
            float(np.max(np.abs(s["pressure"][:k] - ref["pressure"][:k]))))


def run_config(name, h, scale, ref, stop_time=40.0, ssp=SSP, parameter_set="az", conv=None):
    """One row of the table (dict): against the reference model's series `ref` (None: not
    compared) and the converged run's `conv` (None: not compared)."""
    from antenna_servo.servo import system as servo_system
    from antenna_servo.orchestrator import holds
    hold = hold_of(name)
    params, control = {}, None
    if h is not None:
        params = {f"{b}.max_step": h / holds.step_ratio(holds.ORDERS[hold]) for b in CONTINUOUS}
    elif name != "default":
        control = {k: v * scale for k, v in BASE_TOLERANCES.items()}
    system = servo_system.load(ssp, parameter_set=parameter_set, parameters=params)
    t0 = time.perf_counter()
    res = system.run(stop_time=stop_time, inputs={"position_command": "step:3counts@0"},
                     output_interval=ROW, hold=hold, error_control=control, record=RECORD)
    wall = time.perf_counter() - t0
    plan = res.plan
    if res.step_stats is not None:
        fmu_steps = res.step_stats.fmu_steps
        step_text = (f"{res.step_stats.smallest * 1e3:g}-{res.step_stats.largest * 1e3:g} ms "
                     f"(tol x{scale:g}; {res.step_stats.rejected} rejected)")
    else:
        n = round((stop_time - res.start_time) / plan.base_step)
        fmu_steps = sum(n // b.factor for b in plan.blocks.values())
        step_text = f"{plan.step_of('motor') * 1e3:g} ms"
    s = _series(res)
    start = min(START, stop_time / 2)
    row = {"case": parameter_set, "config": name, "step": step_text, "fmu_steps": int(fmu_steps),
           "wall": wall, "warnings": len(res.warnings)}
    for key, judge in (("", ref), ("conv_", conv)):
        if judge is not None:
            a, p, d = _against(s, judge, start)
            row.update({f"{key}amplitude_error": a, f"{key}period_error": p, f"{key}max_dp": d})
    return row


def study(configs=CONFIGS, stop_time=40.0, ssp=SSP, progress=None, parameter_sets=("az",),
          with_converged=False):
    """(rows, the reference's AZ limit-cycle metrics): every configuration on every parameter
    set, against the reference model (AZ) and, with_converged, the converged run."""
    ref = reference(stop_time)
    rows = []
    for pset in parameter_sets:
        conv = converged(stop_time, ssp, pset) if with_converged else None
        for name, h, scale in configs:
            rows.append(run_config(name, h, scale, ref if pset == "az" else None, stop_time,
                                   ssp, pset, conv))
            if progress:
                progress(rows[-1])
    return rows, metrics.limit_cycle(ref, min(START, stop_time / 2))


HEADER = ("| case | configuration | step | FMU steps | wall [s] | reference: amplitude error [psi] | "
          "period error [s] | max abs dp [psi] | converged: amplitude error [psi] | "
          "period error [s] | max abs dp [psi] |")


def table_lines(rows):
    out = [HEADER, "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(table_row(r))
    return out


def table_row(r):
    def f(key, fmt):
        return format(r[key], fmt) if key in r else "-"
    return (f"| {r['case']} | {r['config']} | {r['step']} | {r['fmu_steps']} | {r['wall']:.1f} | "
            f"{f('amplitude_error', '.3g')} | {f('period_error', '+.2g')} | {f('max_dp', '.3g')} | "
            f"{f('conv_amplitude_error', '.3g')} | {f('conv_period_error', '+.2g')} | "
            f"{f('conv_max_dp', '.3g')} |")
