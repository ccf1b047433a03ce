"""Hardware diagnosis from a field trace: fit the co-simulation to the trace's limit-cycle
signature (Hill 1988, Sec. IV: "a hardware diagnostic aid that relates specific hardware
out-of-tolerance conditions to abnormal field test measurements").

    python -m antenna_servo.studies.diagnose SSP TRACE.csv [--parameters motor.static_friction,...]
        [--parameter-set az] [--workers 2] [--out results/diagnosis]
    antenna-servo diagnose ...            (the same)

TRACE.csv: a time column and any of pressure, axis_rate, valve_current, encoder_counts, each
header 'name [unit]' (units: psi, deg/s, mdeg/s, rad/s, mA, count; time in s or ms).  The
pressure is required.  The system is driven as in the report's field test: a 3-count position
step at t = 0; the trace may start at any phase of the cycle and have any length (at least
three cycles).

Method (studies/diagnose_fit.py): the signature (studies/signature.py: period, break-away
peaks, friction plateaus and their asymmetry, dwell at the friction levels, the phase-aligned
mean cycle) of runs of the co-simulation is fitted to the trace's: a global search over the
parameter box on the Dask cluster of studies/execute.py, then Levenberg-Marquardt with
central-difference Jacobians a tolerance wide, the estimate the best of every run; uncertainties
from the Jacobian corrected for the runs' jitter, scaled by the misfit, with the model's own
errors (a finer step, the first structural mode +5 %) and a cycle bootstrap of the trace, checked
on a profile of the misfit; pairs with |correlation| > 0.9 cannot be told apart; per parameter,
the signals that identify it and the measurement that would settle it
(studies/diagnose_identify.py).  Verdicts: in tolerance, out of tolerance by how much
(outside the band by more than 2 sigma), or undetermined (sigma above the tolerance, or outside
the band by less than 2 sigma).

Exit codes: 0 diagnosed (whatever the verdicts), 2 usage, 3 file missing, 4 the trace is not
readable (column, unit, values), 20 the trace cannot decide (too short, too noisy).
"""
import argparse
import csv
import json
import math
import sys
from pathlib import Path

import numpy as np

from ..fmi.files import not_regular, unfit_input
from ..fmi.tables import MAX_CSV_BYTES
from ..fmi.text import say
from . import signature as sig
from .diagnose_fit import (DEFAULT, PAIR_CORRELATION, PARAMETERS, STIMULUS,  # noqa: F401
                           Diagnoser, Diagnosis, simulate_trace, verdict)

EXIT_USAGE, EXIT_MISSING, EXIT_BAD_TRACE, EXIT_UNDECIDABLE = 2, 3, 4, 20
#: a trace's times (s) and values must lie within these (the master's own bound on times)
MAX_TIME_S = 1e9
MAX_VALUE = 1e12


class TraceError(ValueError):
    """The trace file cannot be read: one line naming the file, column and what is wrong."""


# ---------------------------------------------------------------- reading the trace
_TIME_UNITS = {"s": 1.0, "ms": 1e-3}
_COUNTS = {"count", "counts", "1"}


def read_trace(path):
    """{signal: (t [s], values in the model's unit)} from a CSV with 'name [unit]' headers."""
    from antenna_servo.fmi.units import KNOWN
    path = Path(path)
    why = unfit_input(path, MAX_CSV_BYTES)
    if why is not None:
        raise TraceError(f"{path}: {why}")
    try:
        with open(path, newline="", encoding="utf-8") as f:
            rows = list(csv.reader(f))
    except UnicodeDecodeError:
        raise TraceError(f"{path}: not a UTF-8 text file (a trace is a CSV)") from None
    except (csv.Error, OSError) as exc:
        raise TraceError(f"{path}: not a readable CSV file ({exc})") from None
    if len(rows) < 3:
        raise TraceError(f"{path}: fewer than two data rows")
    heads = [h.strip() for h in rows[0]]
    parsed = []
    for h in heads:
        name, _, unit = h.partition("[")
        parsed.append((name.strip(), unit.rstrip("]").strip()))
    body = [(i, r) for i, r in enumerate(rows[1:], 2) if r]
    for i, r in body:
        if len(r) != len(heads):
            raise TraceError(f"{path}: row {i} has {len(r)} values, the header {len(heads)}")
    try:
        data = np.array([[float(x) for x in r] for _, r in body], dtype=float)
    except ValueError:
        raise TraceError(f"{path}: a value is not a number") from None
    if not np.all(np.isfinite(data)):
        raise TraceError(f"{path}: non-finite values")
    if np.any(np.abs(data) > MAX_VALUE):
        raise TraceError(f"{path}: a value beyond {MAX_VALUE:g} (times within 1e9 s, signals "
                         "in their units)")
    names = [n for n, _ in parsed]
    if "time" not in names:
        raise TraceError(f"{path}: no 'time [s]' column (columns: {', '.join(heads)})")
    k = names.index("time")
    tu = parsed[k][1] or "s"
    if tu not in _TIME_UNITS:
        raise TraceError(f"{path}: column 'time': unit '{tu}' (use s or ms)")
    t = data[:, k] * _TIME_UNITS[tu]
    if np.any(np.abs(t) > MAX_TIME_S):
        raise TraceError(f"{path}: column 'time': beyond {MAX_TIME_S:g} s")
    if np.any(np.diff(t) <= 0):
        raise TraceError(f"{path}: column 'time' is not increasing")
    out = {}
    for j, (name, unit) in enumerate(parsed):
        if j == k:
            continue
        if name not in sig.SIGNALS:
            raise TraceError(f"{path}: column '{name}': not one of {', '.join(sig.SIGNALS)}")
        target = sig.UNITS[name]
        if name == "encoder_counts":
            if unit and unit not in _COUNTS:
                raise TraceError(f"{path}: column '{name}': unit '{unit}' (use count)")
            out[name] = (t, data[:, j])
            continue
        if not unit:
            raise TraceError(f"{path}: column '{name}' has no unit (write '{name} [{target}]')")
        if unit not in KNOWN or not KNOWN[unit].compatible(KNOWN[target]):
            raise TraceError(f"{path}: column '{name}': unit '{unit}' is not a unit of {target}")
        out[name] = (t, KNOWN[unit].convert(data[:, j], KNOWN[target]))
    return out


def write_trace(path, trace):
    """Write {signal: (t, y)} (one common time base) as the CSV read_trace reads."""
    names = [n for n in sig.SIGNALS if n in trace]
    t = trace[names[0]][0]
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["time [s]"] + [f"{n} [{sig.UNITS[n]}]" for n in names])
        for k in range(len(t)):
            w.writerow([f"{t[k]:.6f}"] + [f"{trace[n][1][k]:.9g}" for n in names])


# ---------------------------------------------------------------- reporting
def report(d, out_dir, trace, package, set_name="az"):
    """Write diagnosis.md, diagnosis.json, runs.csv and diagnosis.png into out_dir."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    m = d.measured
    lines = ["# Diagnosis", "",
             f"{len(d.runs)} runs, {d.elapsed:.0f} s; fit runs over {d.window[0]:g}..{d.window[1]:g} s; "
             f"weighted cost {d.cost:.2f}; sigmas scaled by {d.scale:.2f} (misfit and jitter); "
             f"the runs' jitter {d.jitter:.2f} (in the cost's units). "
             f"Measured: {m['cycles']} cycles, period {m['period']:.3f} s, pressure peaks "
             f"{m['pressure_peak_hi']:+.0f}/{m['pressure_peak_lo']:+.0f} psi, plateaus "
             f"{m['pressure_level_hi']:+.0f}/{m['pressure_level_lo']:+.0f} psi.", "",
             "| parameter | estimate | +- 1 sigma | nominal | verdict |", "|---|---|---|---|---|"]
    for n in d.names:
        unit = PARAMETERS[n][4]
        lines.append(f"| {n} | {d.estimate[n]:.4g} {unit} | {d.sigma[n]:.2g} | "
                     f"{PARAMETERS[n][0]:g} | {d.verdicts[n]} |")
    lines += ["", f"Cannot tell apart (|correlation| > {PAIR_CORRELATION}): " +
              (", ".join(f"{a} / {b} ({c:+.2f})" for a, b, c in d.pairs) or "none") + ".", ""]
    if d.local_worse:
        lines += [f"The local stage ended at cost {d.local_worse[0]:.2f}; a run of the fit had "
                  f"{d.local_worse[1]:.2f}: that run is the estimate.", ""]
    lines += _identifiability_lines(d)
    (out / "diagnosis.md").write_text("\n".join(lines) + "\n")
    (out / "diagnosis.json").write_text(json.dumps(
        {"estimate": d.estimate, "sigma": d.sigma, "verdicts": d.verdicts,
         "not_separable": d.pairs, "cost": d.cost, "runs": len(d.runs), "scale": d.scale, "jitter": d.jitter,
         "correlation": d.correlation.tolist(), "elapsed_s": d.elapsed,
         "window_s": list(d.window), "sigma_parts": d.sigma_parts,
         "identifiability": d.identifiability,
         "local_stage_worse": list(d.local_worse) if d.local_worse else None}, indent=1))
    keys = sorted({k for row in d.runs for k in row})
    with open(out / "runs.csv", "w", newline="") as f:
        w = csv.DictWriter(f, keys)
        w.writeheader()
        w.writerows(d.runs)
    _plot(d, out / "diagnosis.png", trace, package, set_name)
    return out / "diagnosis.md"


def _identifiability_lines(d):
    """Per parameter: the sigma each signal of the trace gives alone, the signals that resolve
    its tolerance, and for one it does not, the measurement that would."""
    have = [n for n in sig.SIGNALS if n in next(iter(d.identifiability.values()), {}).get(
        "sigma_alone", {})]
    lines = ["| parameter | sigma from " + " | ".join(have) + " alone | identifiable from | "
             "to settle it |", "|---|" + "---|" * (len(have) + 2)]
    for n in d.names:
        e = d.identifiability.get(n)
        if e is None:
            continue
        lines.append(f"| {n} | " + " | ".join(f"{e['sigma_alone'][s]:.2g}" for s in have)
                     + f" | {', '.join(e['identifiable_from']) or 'none alone'} | "
                     f"{e['suggest'] or '-'} |")
    return lines + [""]


def _plot(d, path, trace, package, set_name):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fitted = simulate_trace(package, set_name, d.estimate, d.window[1])
    t_m, p_m = trace["pressure"]
    tc_m = sig.crossings(t_m, p_m)
    t_f, p_f = fitted["pressure"]
    tc_f = sig.crossings(t_f[t_f >= d.window[0]], p_f[t_f >= d.window[0]])
    shift = (tc_f[0] - tc_m[0]) if len(tc_f) and len(tc_m) else 0.0   # align the phase
    names = [n for n in sig.SIGNALS if n in trace]
    fig, axes = plt.subplots(len(names) + 1, 1, figsize=(8, 2.2 * (len(names) + 1)))
    for ax, n in zip(axes, names):
        ax.plot(trace[n][0], trace[n][1], lw=0.6, label="measured")
        tf, yf = fitted[n]
        sel = (tf - shift >= t_m[0]) & (tf - shift <= t_m[-1]) & (tf >= d.window[0])
        ax.plot(tf[sel] - shift, yf[sel], lw=0.9, label="fitted")
        ax.set_ylabel(f"{n} [{sig.UNITS[n]}]", fontsize=8)
    axes[0].legend(fontsize=7)
    axes[0].set_title("diagnosis: " + ", ".join(f"{n} {d.estimate[n]:.3g}" for n in d.names),
                      fontsize=8)
    costs = [r.get("cost", math.nan) for r in d.runs]
    axes[-1].semilogy(range(1, len(costs) + 1), costs, "o", ms=3)
    axes[-1].set_xlabel("run")
    axes[-1].set_ylabel("cost", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv=None, prog="python -m antenna_servo.studies.diagnose"):
    ap = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0],
                                 epilog="exit codes: 0 diagnosed, 2 usage, 3 file missing, "
                                        "4 trace not readable, 20 trace cannot decide")
    ap.add_argument("ssp", help="the system package (build/antenna_servo.ssp)")
    ap.add_argument("trace", help="CSV: time [s] and any of " + ", ".join(
        f"{n} [{u}]" for n, u in sig.UNITS.items()))
    ap.add_argument("--parameters", default=",".join(DEFAULT),
                    help="comma-separated parameters to estimate (default: %(default)s)")
    ap.add_argument("--parameter-set", default="az", help="the package's parameter set")
    ap.add_argument("--workers", type=int, default=2, help="local Dask workers (default 2)")
    ap.add_argument("--out", default="results/diagnosis", help="output folder")
    args = ap.parse_args(argv)
    for p in (args.ssp, args.trace):
        why = not_regular(p)
        if why is not None:
            say("error", f"{p}: {why}")
            return EXIT_MISSING
    names = [n.strip() for n in args.parameters.split(",") if n.strip()]
    unknown = [n for n in names if n not in PARAMETERS]
    if unknown:
        say("error", f"--parameters: unknown {', '.join(unknown)} (known: {', '.join(PARAMETERS)})")
        return EXIT_USAGE
    try:
        trace = read_trace(args.trace)
        sig.signature(trace)              # decide before starting workers
    except TraceError as exc:
        say("error", exc)
        return EXIT_BAD_TRACE
    except sig.SignatureError as exc:
        say("cannot decide", f"{args.trace}: {exc}")
        return EXIT_UNDECIDABLE
    dg = Diagnoser(args.ssp, names, args.parameter_set, workers=args.workers)
    try:
        d = dg.diagnose(trace)
    finally:
        dg.close()
    path = report(d, args.out, trace, args.ssp, args.parameter_set)
    print(path.read_text(), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
