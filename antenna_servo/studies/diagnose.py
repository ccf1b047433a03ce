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

Method: the signature (studies/signature.py) of runs of the co-simulation is fitted to the
trace's: a global search over the parameter box (a scrambled Sobol sample plus the nominal
point, every run a task on the Dask cluster of studies/execute.py), then Levenberg-Marquardt
from the best point with forward-difference Jacobians (the p runs of a Jacobian in parallel).
Uncertainty: the covariance s^2 (J^T J)^-1 of the weighted residuals at the estimate
(s^2 = max(1, reduced chi-square)); pairs with |correlation| > 0.9 are reported as not
separable by this trace.  Verdict per parameter: in tolerance when |estimate - nominal| is
within the tolerance; out of tolerance by the deviation when it exceeds both the tolerance and
two standard deviations; otherwise undetermined.

Exit codes: 0 diagnosed (whatever the verdicts), 2 usage, 3 file missing, 4 the trace is not
readable (column, unit, values), 20 the trace cannot decide (too short, too noisy).
"""
import argparse
import csv
import hashlib
import json
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import signature as sig

STIMULUS = {"position_command": "step:3counts@0"}
V12 = 1.528 / 12.0                       # ft.lbf per psi at the motor shaft [paper]

# name: (nominal, lower, upper, tolerance, unit) -- tolerances are the diagnosis's own choice:
# 10 % on friction and flow gain, 20 psi on the bias, 0.01 mA on valve hysteresis and deadband.
PARAMETERS = {
    "motor.static_friction": (53.48, 45.0, 75.0, 5.348, "ft.lbf"),
    "motor.coulomb_friction": (44.57, 30.0, 53.0, 4.457, "ft.lbf"),
    "motor.bias_torque": (0.0, -40.0, 40.0, 20 * V12, "ft.lbf"),
    "valve.hysteresis": (0.0, 0.0, 0.1, 0.01, "mA"),
    "valve.deadband": (0.0, 0.0, 0.1, 0.01, "mA"),
    "valve.flow_gain": (38.3, 30.0, 46.0, 3.83, "in3/s/mA"),
}
DEFAULT = tuple(PARAMETERS)
EXIT_USAGE, EXIT_MISSING, EXIT_BAD_TRACE, EXIT_UNDECIDABLE = 2, 3, 4, 20


class TraceError(ValueError):
    """The trace file cannot be read: one line naming the file, column and what is wrong."""


# ---------------------------------------------------------------- reading the trace
_TIME_UNITS = {"s": 1.0, "ms": 1e-3}
_COUNTS = {"count", "counts", "1"}


def read_trace(path):
    """{signal: (t [s], values in the model's unit)} from a CSV with 'name [unit]' headers."""
    from antenna_servo.fmi.units import KNOWN
    path = Path(path)
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if len(rows) < 3:
        raise TraceError(f"{path}: fewer than two data rows")
    heads = [h.strip() for h in rows[0]]
    parsed = []
    for h in heads:
        name, _, unit = h.partition("[")
        parsed.append((name.strip(), unit.rstrip("]").strip()))
    try:
        data = np.array([[float(x) for x in r] for r in rows[1:] if r], dtype=float)
    except ValueError as exc:
        raise TraceError(f"{path}: a value is not a number ({exc})") from None
    if data.shape[1] != len(heads):
        raise TraceError(f"{path}: rows have {data.shape[1]} values, the header {len(heads)}")
    if not np.all(np.isfinite(data)):
        raise TraceError(f"{path}: non-finite values")
    names = [n for n, _ in parsed]
    if "time" not in names:
        raise TraceError(f"{path}: no 'time [s]' column (columns: {', '.join(heads)})")
    k = names.index("time")
    tu = parsed[k][1] or "s"
    if tu not in _TIME_UNITS:
        raise TraceError(f"{path}: column 'time': unit '{tu}' (use s or ms)")
    t = data[:, k] * _TIME_UNITS[tu]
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


# ---------------------------------------------------------------- one run (a Dask task)
def simulate_trace(package_path, set_name, values, stop_time, output_interval=0.002,
                   start=0.0):
    """{signal: (t, y)} of one co-simulation of the 3-count step (the diagnosis's model run)."""
    from antenna_servo import orchestrator
    from antenna_servo.servo import system as servo_system
    system = servo_system.load(package_path, parameter_set=set_name, parameters=dict(values))
    res = system.run(stop_time=stop_time, inputs=dict(STIMULUS), output_interval=output_interval)
    t = np.asarray(res.time)
    keep = t >= start
    return {"pressure": (t[keep], np.asarray(res["motor.pressure"])[keep]),
            "axis_rate": (t[keep], np.degrees(np.asarray(res["motor.bullgear_rate"]))[keep]),
            "valve_current": (t[keep], np.asarray(res["amplifier.valve_current"])[keep]),
            "encoder_counts": (t[keep], np.asarray(res["structure.encoder_counts"])[keep])}


def run_task(package, digest, set_name, values, stop_time, start, signals, output_interval):
    """Worker task: the signature of one run over [start, stop] on the trace's signals."""
    from .worker import one_line, package_path
    t0 = time.perf_counter()
    try:
        tr = simulate_trace(package_path(package, digest), set_name, values, stop_time,
                            output_interval, start)
        s = sig.signature({k: v for k, v in tr.items() if k in signals})
        return {"status": "ok", "signature": s, "wall_time": time.perf_counter() - t0}
    except Exception as exc:        # one failed run is a row, never a crash of the diagnosis
        return {"status": "failed", "message": one_line(exc), "wall_time": time.perf_counter() - t0}


# ---------------------------------------------------------------- the fit
@dataclass
class Diagnosis:
    names: list
    estimate: dict
    sigma: dict
    correlation: np.ndarray
    verdicts: dict
    pairs: list                                   # (a, b, correlation) not separable
    cost: float
    runs: list = field(default_factory=list)      # (stage, values, cost, status, wall_time)
    measured: dict = None
    fitted: dict = None
    elapsed: float = 0.0


class Diagnoser:
    """Fits parameters of the package's co-simulation to trace signatures on a Dask client.

    Runs are cached by their parameter values, so diagnosing several traces with the same
    settings reuses the global search's runs."""

    def __init__(self, package, names=DEFAULT, set_name="az", client=None, workers=2,
                 stop_time=30.0, start=8.0, samples=None, iterations=4, seed=1,
                 output_interval=0.002):
        from .execute import start_client
        unknown = [n for n in names if n not in PARAMETERS]
        if unknown:
            raise ValueError(f"--parameters: unknown {', '.join(unknown)} "
                             f"(known: {', '.join(PARAMETERS)})")
        self.package = Path(package)
        self.data = self.package.read_bytes()
        self.digest = hashlib.sha256(self.data).hexdigest()
        self.names = list(names)
        self.set_name = set_name
        self.stop_time, self.start = stop_time, start
        self.output_interval = output_interval
        self.samples = samples or 4 * len(self.names) + 4
        self.iterations = iterations
        self.seed = seed
        self._own = client is None
        self.client, self.cluster = (client, None) if client else start_client(workers=workers)
        self._shared = None
        self.cache = {}

    def close(self):
        if self._own:
            self.client.close()
            if self.cluster is not None:
                self.cluster.close()

    # --- parameter space: u in [0, 1]^p <-> values
    def values(self, u):
        v = {}
        for n, x in zip(self.names, u):
            _, lo, hi, _, _ = PARAMETERS[n]
            v[n] = float(lo + (hi - lo) * min(max(x, 0.0), 1.0))
        cf = v.get("motor.coulomb_friction", PARAMETERS["motor.coulomb_friction"][0])
        if "motor.static_friction" in v and v["motor.static_friction"] < cf:
            v["motor.static_friction"] = cf     # the motor refuses static below Coulomb
        elif "motor.coulomb_friction" in v and "motor.static_friction" not in v:
            v["motor.coulomb_friction"] = min(cf, PARAMETERS["motor.static_friction"][0])
        return v

    def unit_point(self, values):
        return np.array([(values[n] - PARAMETERS[n][1]) / (PARAMETERS[n][2] - PARAMETERS[n][1])
                         for n in self.names])

    def span(self):
        return np.array([PARAMETERS[n][2] - PARAMETERS[n][1] for n in self.names])

    # --- runs
    def signatures(self, points, signals, stage, log):
        """Signatures of the runs at unit points (cached), computed in parallel."""
        if self._shared is None:
            [self._shared] = self.client.scatter([self.data], broadcast=True, hash=False)
        keys = [(tuple(round(x, 12) for x in self.values(u).values()), tuple(sorted(signals)))
                for u in points]
        todo = {k: u for k, u in zip(keys, points) if k not in self.cache}
        futures = {k: self.client.submit(run_task, self._shared, self.digest, self.set_name,
                                         self.values(u), self.stop_time, self.start,
                                         sorted(signals), self.output_interval, pure=False)
                   for k, u in todo.items()}
        for k, fut in futures.items():
            self.cache[k] = fut.result()
            o = self.cache[k]
            log.append({"stage": stage, **self.values(todo[k]), "status": o["status"],
                        "wall_time": o["wall_time"], "message": o.get("message", "")})
        return [self.cache[k] for k in keys]

    def diagnose(self, trace):
        """A Diagnosis of `trace` ({signal: (t, y)}); raises signature.SignatureError."""
        t0 = time.perf_counter()
        measured = sig.signature(trace)
        signals = set(trace)
        log = []
        cost_of = {}

        def cost(outcome):
            if outcome["status"] != "ok":
                return math.inf, None
            r = sig.residuals(outcome["signature"], measured)
            return float(r @ r), r

        from scipy.stats import qmc
        p = len(self.names)
        nominal = self.unit_point({n: PARAMETERS[n][0] for n in self.names})
        pts = [nominal] + list(qmc.Sobol(p, scramble=True, seed=self.seed).random(self.samples))
        outs = self.signatures(pts, signals, "global", log)
        costs = [cost(o)[0] for o in outs]
        for entry, c in zip(log, costs):
            entry["cost"] = c
        k = int(np.argmin(costs))
        u, (c, r) = pts[k], cost(outs[k])
        lam, h = 1e-2, 0.02
        jac = None
        for _ in range(self.iterations):
            steps = [np.clip(u + h * e, 0, 1) for e in np.eye(p)]
            steps = [s if not np.allclose(s, u) else np.clip(u - h * e, 0, 1)
                     for s, e in zip(steps, np.eye(p))]
            outs = self.signatures(steps, signals, "jacobian", log)
            cols = []
            for s, o in zip(steps, outs):
                cs, rs = cost(o)
                d = (s - u) @ np.ones(p)
                cols.append((rs - r) / d if rs is not None else np.zeros_like(r))
            jac = np.array(cols).T                              # d r / d u
            improved = False
            for _ in range(4):
                a = jac.T @ jac
                du = -np.linalg.solve(a + lam * np.diag(np.diag(a) + 1e-12), jac.T @ r)
                trial = np.clip(u + du, 0, 1)
                [o] = self.signatures([trial], signals, "refine", log)
                ct, rt = cost(o)
                log[-1]["cost"] = ct
                if ct < c:
                    u, c, r, lam, improved = trial, ct, rt, lam / 3, True
                    break
                lam *= 10
            if not improved or np.max(np.abs(du)) < 1e-3:
                break
        dof = max(len(r) - p, 1)
        s2 = max(1.0, c / dof)
        span = self.span()
        jv = jac / span                                           # d r / d value
        try:
            cov = np.linalg.inv(jv.T @ jv) * s2
        except np.linalg.LinAlgError:
            cov = np.linalg.pinv(jv.T @ jv) * s2
        sd = np.sqrt(np.abs(np.diag(cov)))
        corr = cov / np.outer(sd, sd) if np.all(sd > 0) else np.eye(p)
        est = self.values(u)
        verdicts = {}
        for i, n in enumerate(self.names):
            nom, _, _, tol, unit = PARAMETERS[n]
            dev = est[n] - nom
            rel = f" ({dev / nom * 100:+.0f} %)" if nom else ""
            if abs(dev) <= tol and sd[i] <= 2 * tol:
                verdicts[n] = "in tolerance"
            elif abs(dev) > tol and abs(dev) > 2 * sd[i]:
                verdicts[n] = f"out of tolerance by {dev:+.3g} {unit}{rel}"
            else:
                verdicts[n] = (f"undetermined: +-{sd[i]:.2g} {unit} against a tolerance of "
                               f"+-{tol:.2g} {unit}")
        pairs = [(self.names[i], self.names[j], float(corr[i, j]))
                 for i in range(p) for j in range(i + 1, p) if abs(corr[i, j]) > 0.9]
        [best] = [self.cache[k] for k in self.cache
                  if k[0] == tuple(round(x, 12) for x in est.values())][:1]
        return Diagnosis(self.names, est, dict(zip(self.names, sd.tolist())), corr, verdicts,
                         pairs, c, log, measured, best.get("signature"),
                         time.perf_counter() - t0)


# ---------------------------------------------------------------- reporting
def report(d, out_dir, trace, package, set_name="az"):
    """Write diagnosis.md, diagnosis.json, runs.csv and diagnosis.png into out_dir."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    lines = ["# Diagnosis", "", f"{len(d.runs)} runs, {d.elapsed:.0f} s; weighted cost "
             f"{d.cost:.2f} over the signature ({d.measured['cycles']} cycles, period "
             f"{d.measured['period']:.3f} s measured).", "",
             "| parameter | estimate | +- 1 sigma | nominal | verdict |", "|---|---|---|---|---|"]
    for n in d.names:
        unit = PARAMETERS[n][4]
        lines.append(f"| {n} | {d.estimate[n]:.4g} {unit} | {d.sigma[n]:.2g} | "
                     f"{PARAMETERS[n][0]:g} | {d.verdicts[n]} |")
    lines += ["", "Not separable by this trace (|correlation| > 0.9): " +
              (", ".join(f"{a} / {b} ({c:+.2f})" for a, b, c in d.pairs) or "none") + ".", ""]
    (out / "diagnosis.md").write_text("\n".join(lines) + "\n")
    (out / "diagnosis.json").write_text(json.dumps(
        {"estimate": d.estimate, "sigma": d.sigma, "verdicts": d.verdicts,
         "not_separable": d.pairs, "cost": d.cost, "runs": len(d.runs),
         "correlation": d.correlation.tolist(), "elapsed_s": d.elapsed}, indent=1))
    keys = sorted({k for row in d.runs for k in row})
    with open(out / "runs.csv", "w", newline="") as f:
        w = csv.DictWriter(f, keys)
        w.writeheader()
        w.writerows(d.runs)
    _plot(d, out / "diagnosis.png", trace, package, set_name)
    return out / "diagnosis.md"


def _plot(d, path, trace, package, set_name):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fitted = simulate_trace(package, set_name, d.estimate, 30.0)
    t_m, p_m = trace["pressure"]
    tc_m = sig.crossings(t_m, p_m)
    t_f, p_f = fitted["pressure"]
    tc_f = sig.crossings(t_f, p_f)
    shift = (tc_f[1] - tc_m[0]) if len(tc_f) > 1 and len(tc_m) else 0.0   # align the phase
    names = [n for n in sig.SIGNALS if n in trace]
    fig, axes = plt.subplots(len(names) + 1, 1, figsize=(8, 2.2 * (len(names) + 1)))
    for ax, n in zip(axes, names):
        ax.plot(trace[n][0], trace[n][1], lw=0.6, label="measured")
        tf, yf = fitted[n]
        sel = (tf - shift >= t_m[0]) & (tf - shift <= t_m[-1])
        ax.plot(tf[sel] - shift, yf[sel], lw=0.9, label="fitted")
        ax.set_ylabel(f"{n} [{sig.UNITS[n]}]", fontsize=8)
    axes[0].legend(fontsize=7)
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
        if not Path(p).is_file():
            print(f"error: {p}: no such file", file=sys.stderr)
            return EXIT_MISSING
    names = [n.strip() for n in args.parameters.split(",") if n.strip()]
    unknown = [n for n in names if n not in PARAMETERS]
    if unknown:
        print(f"error: --parameters: unknown {', '.join(unknown)} (known: {', '.join(PARAMETERS)})",
              file=sys.stderr)
        return EXIT_USAGE
    try:
        trace = read_trace(args.trace)
        sig.signature(trace)              # decide before starting workers
    except TraceError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_TRACE
    except sig.SignatureError as exc:
        print(f"cannot decide: {args.trace}: {exc}", file=sys.stderr)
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
