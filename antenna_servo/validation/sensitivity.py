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


# ---------------------------------------------------------------- through the Dask study tool
STUDY_FILE = __import__("pathlib").Path(__file__).resolve().parents[1] / "studies" / "examples" / \
    "sensitivity.toml"
NOMINAL = {"motor.coulomb_friction": 44.57, "dac.bits": 12.0, "valve.hysteresis": 0.0,
           "valve.deadband": 0.0}
AXES = (("motor.coulomb_friction", "friction (Coulomb; static scaled with it)", "ft.lbf"),
        ("dac.bits", "DAC resolution", "bits"),
        ("valve.hysteresis", "valve hysteresis", "mA"),
        ("valve.deadband", "valve deadband", "mA"))
FIGURES = (("pressure_p2p", "pressure p-p [psi]"), ("encoder_counts_p2p", "encoder p-p [counts]"),
           ("period", "period [s]"))


def run_study(package, out_dir, workers=2):
    """Run studies/examples/sensitivity.toml on a local Dask cluster; returns its rows (dicts)."""
    import csv
    from antenna_servo.studies.study import run_study as study_run
    folder = __import__("pathlib").Path(out_dir) / "sensitivity_study"
    study_run(STUDY_FILE, package, out=folder, workers=workers, progress=False, plot=False)
    with open(folder / "runs.csv", newline="") as f:
        return list(csv.DictReader(f))


def one_at_a_time(rows):
    """{axis: [(value, row)]}: each axis varied with the others at the nominal point."""
    def at(row, name):
        return float(row[name])
    out = {}
    for axis, _, _ in AXES:
        others = [n for n in NOMINAL if n != axis]
        sel = [r for r in rows if r["status"] == "ok" and
               all(abs(at(r, n) - NOMINAL[n]) < 1e-9 for n in others)]
        out[axis] = sorted(((at(r, axis), r) for r in sel), key=lambda p: p[0])
    return out


def plot(rows, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    oat = one_at_a_time(rows)
    fig, axes = plt.subplots(len(FIGURES), len(AXES), figsize=(13, 7.5), sharey="row")
    for j, (axis, label, unit) in enumerate(AXES):
        xs = [v for v, _ in oat[axis]]
        for i, (fig_name, fig_label) in enumerate(FIGURES):
            ys = [float(r[fig_name]) for _, r in oat[axis]]
            ax = axes[i][j]
            ax.plot(xs, ys, "o-")
            ax.axvline(NOMINAL[axis], color="0.7", lw=0.8)
            ax.grid(alpha=0.3)
            if j == 0:
                ax.set_ylabel(fig_label)
            if i == len(FIGURES) - 1:
                ax.set_xlabel(f"{label} [{unit}]")
    fig.suptitle("Limit-cycle sensitivity, AZ 3-count step (one parameter at a time; grey: nominal)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
