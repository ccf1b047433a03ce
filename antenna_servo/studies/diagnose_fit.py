"""The diagnosis's fit: hardware parameters of the co-simulation from a trace's limit-cycle
signature (studies/signature.py), on the study engine's Dask cluster (studies/execute.py).

1. Global search: the nominal point and a scrambled Sobol sample of the parameter box, every run
   a task; one run at the frictions and bias the pressure levels point to (Hill 1988, Sec.
   II.E: peaks at static friction, plateaus at Coulomb friction, both shifted by the bias); a
   linear model of the residuals fitted to these runs gives one more candidate (its bounded
   least-squares minimum).
2. Local refinement: Levenberg-Marquardt from the best run.  The Jacobian is taken by central
   differences with a step of one tolerance (the scale the verdict is about; a smaller step
   would measure the roughness that the encoder's counts and the 5 ms friction sampling give
   the cost surface; at a bound of the box the two runs one and two steps inside it), its 2p
   runs and two trial steps (two damping values) in parallel.
3. Uncertainty: cov = s^2 (J^T J - D)^-1 in parameter units, with the Jacobian at (or within
   half a step of) the estimate.  The runs' signatures jitter from one parameter point to the
   next (the encoder's counts, DAC steps and the 5 ms friction sampling make the cycle not
   strictly periodic): Q, the jitter's power in the residual, is measured from how far each
   difference's middle run departs from the line through its ends.  That jitter enters
   every difference quotient, so J^T J overstates the slope of a parameter the trace hardly sees
   (the valve hysteresis from pressure) by D = diag(2 Q / step_i^2), which is taken off (an
   errors-in-variables correction); a direction whose corrected curvature is not above the
   jitter gets the box's own spread (span / sqrt(12)).  s^2 = max(1, chi^2/dof + q): the misfit
   left at the estimate (the trace's own noise and the model's mismatch, as the residual shows
   them) and q = Q per residual.  Then a profile of the misfit: runs at +-2 sigma along each
   principal axis of the covariance (so the correlated parameters move with it, as a re-fit
   would move them); where the cost rises by less than the 4 s^2 the linear model predicts,
   after the jitter's own rise Q is taken off, that axis's variance is stretched by the ratio.
4. Verdict per parameter (tol its tolerance): undetermined when sigma > tol (the trace cannot
   resolve that tolerance); out of tolerance by the deviation when |estimate - nominal| > tol +
   2 sigma (outside the band by more than 2 sigma); in tolerance when |estimate - nominal| <=
   tol; otherwise undetermined (outside the band by less than 2 sigma).  Pairs with
   |correlation| > PAIR_CORRELATION cannot be told apart.
"""
import hashlib
import math
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import signature as sig

STIMULUS = {"position_command": "step:3counts@0"}
V12 = 1.528 / 12.0                       # ft.lbf per psi at the motor shaft [paper]
PAIR_CORRELATION = 0.9
TRANSIENT = 5.0                          # s: the step's transient, left out of every fit run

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


def simulate_trace(package_path, set_name, values, stop_time, output_interval=0.002,
                   start=0.0):
    """{signal: (t, y)} of one co-simulation of the 3-count step (the diagnosis's model run)."""
    from antenna_servo.servo import system as servo_system     # the stimulus is in counts
    system = servo_system.load(package_path, parameter_set=set_name, parameters=dict(values))
    res = system.run(stop_time=stop_time, inputs=dict(STIMULUS), output_interval=output_interval,
                     error_estimate=False)
    t = np.asarray(res.time)
    keep = t >= start
    return {"pressure": (t[keep], np.asarray(res["motor.pressure"])[keep]),
            "axis_rate": (t[keep], np.degrees(np.asarray(res["motor.bullgear_rate"]))[keep]),
            "valve_current": (t[keep], np.asarray(res["amplifier.valve_current"])[keep]),
            "encoder_counts": (t[keep], np.asarray(res["structure.encoder_counts"])[keep])}


def trace_task(package, digest, set_name, values, stop_time, start, output_interval):
    """Worker task: one run's trace (to make test or benchmark traces on the cluster)."""
    from .worker import package_path
    return simulate_trace(package_path(package, digest), set_name, values, stop_time,
                          output_interval, start)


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


@dataclass
class Diagnosis:
    names: list
    estimate: dict
    sigma: dict
    correlation: np.ndarray
    verdicts: dict
    pairs: list                                   # (a, b, correlation) not separable
    cost: float
    runs: list = field(default_factory=list)      # one row per run: stage, values, cost, ...
    measured: dict = None
    fitted: dict = None
    elapsed: float = 0.0
    scale: float = 1.0                            # s: the factor on the sigmas
    jitter: float = 0.0                           # Q: the runs' jitter power in the residual
    window: tuple = (0.0, 0.0)                    # the fit runs' [start, stop] [s]


class Diagnoser:
    """Fits parameters of the package's co-simulation to trace signatures on a Dask client.

    Runs are cached by their parameter values and window, so diagnosing several traces with the
    same settings reuses the global search's runs."""

    def __init__(self, package, names=DEFAULT, set_name="az", client=None, workers=2,
                 stop_time=None, start=TRANSIENT, samples=None, iterations=4, seed=1,
                 output_interval=0.005):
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
        self.samples = 4 * len(self.names) + 4 if samples is None else samples
        self.iterations = iterations
        self.seed = seed
        self._own = client is None
        self.client, self.cluster = (client, None) if client else start_client(workers=workers)
        self._shared = None
        self.cache = {}

    def close(self):
        if self._own:
            from .execute import close_client
            close_client(self.client, self.cluster)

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

    def steps(self):
        """The Jacobian's step in unit coordinates: one tolerance, within 2 % .. 10 % of the box."""
        return np.clip([PARAMETERS[n][3] / (PARAMETERS[n][2] - PARAMETERS[n][1])
                        for n in self.names], 0.02, 0.1)

    # --- runs
    def _package(self):
        if self._shared is None:
            from .execute import share_package
            self._shared = share_package(self.client, self.data, self.digest)
        return self._shared

    def traces(self, cases):
        """Traces of runs [(values, stop [s], start [s], output interval [s])] on the cluster."""
        shared = self._package()
        futures = [self.client.submit(trace_task, shared, self.digest, self.set_name, dict(v),
                                      stop, start, dt, pure=False)
                   for v, stop, start, dt in cases]
        return [f.result() for f in futures]

    def signatures(self, points, signals, stop, stage, log):
        """Signatures of the runs at unit points (cached), computed in parallel."""
        shared = self._package()
        keys = [(tuple(round(x, 12) for x in self.values(u).values()), tuple(sorted(signals)),
                 stop, self.start) for u in points]
        todo = {}
        for k, u in zip(keys, points):
            if k not in self.cache and k not in todo:
                todo[k] = u
        futures = {k: self.client.submit(run_task, shared, self.digest, self.set_name,
                                         self.values(u), stop, self.start, sorted(signals),
                                         self.output_interval, pure=False)
                   for k, u in todo.items()}
        for k, fut in futures.items():
            self.cache[k] = o = fut.result()
            log.append({"stage": stage, **self.values(todo[k]), "status": o["status"],
                        "wall_time": o["wall_time"], "message": o.get("message", "")})
        return [self.cache[k] for k in keys]

    def window(self, measured):
        """[start, stop] of the fit runs: MIN_CYCLES + 1 measured periods, +10 %, whole seconds
        (so that traces of similar periods share runs)."""
        if self.stop_time is not None:
            return self.start, float(self.stop_time)
        return self.start, float(math.ceil(self.start + 1.1 * (sig.MIN_CYCLES + 1)
                                           * measured["period"]))

    # --- the fit
    def diagnose(self, trace):
        """A Diagnosis of `trace` ({signal: (t, y)}); raises signature.SignatureError."""
        from scipy.optimize import lsq_linear
        from scipy.stats import qmc
        t0 = time.perf_counter()
        measured = sig.signature(trace)
        signals = set(trace)
        start, stop = self.window(measured)
        log = []
        p = len(self.names)

        def evaluate(points, stage):
            n0 = len(log)
            outs = self.signatures(points, signals, stop, stage, log)
            res = []
            for o in outs:
                if o["status"] != "ok":
                    res.append((math.inf, None))
                    continue
                r = sig.residuals(o["signature"], measured)
                res.append((float(r @ r), r))
            for row in log[n0:]:
                u = self.unit_point(row)
                row["cost"] = next((c for q, (c, _) in zip(points, res)
                                    if np.allclose(q, u, atol=1e-9)), math.nan)
            return res

        # 1. global search
        nominal = self.unit_point({n: PARAMETERS[n][0] for n in self.names})
        with warnings.catch_warnings():     # any sample size: the balance of 2^m is not needed
            warnings.simplefilter("ignore", UserWarning)
            sobol = qmc.Sobol(p, scramble=True, seed=self.seed).random(self.samples)
        pts = [nominal] + list(sobol)
        res = evaluate(pts, "global")
        friction = self._friction_candidate(measured, signals, stop, log)
        if friction is not None:
            pts.append(friction)
            res += evaluate([friction], "global-friction")
        ok = [(u, r) for u, (c, r) in zip(pts, res) if r is not None]
        if len(ok) >= p + 1:       # the linear model's candidate
            a = np.column_stack([np.ones(len(ok)), np.array([u for u, _ in ok])])
            coef, *_ = np.linalg.lstsq(a, np.array([r for _, r in ok]), rcond=None)
            lin = lsq_linear(coef[1:].T, -coef[0], bounds=(0, 1)).x
            pts.append(lin)
            res += evaluate([lin], "global-linear")
        k = int(np.argmin([c for c, _ in res]))
        u, (c, r) = np.asarray(pts[k], float), res[k]
        if r is None:
            raise sig.SignatureError("no run of the global search gave a limit cycle: "
                                     + next((row["message"] for row in log if row["message"]), ""))
        # 2. local refinement
        h = self.steps()
        lam = 1e-2
        jac = jitter = spans = None
        jac_at = None
        for _ in range(self.iterations):
            jac, jitter, spans = self._jacobian(u, r, h, evaluate)
            jac_at = u.copy()
            a = jac.T @ jac
            g = jac.T @ r
            trials = []
            for lm in (lam, 30 * lam):
                du = -np.linalg.solve(a + lm * np.diag(np.diag(a) + 1e-12), g)
                trials.append(np.clip(u + du, 0, 1))
            tres = evaluate(trials, "refine")
            j = int(np.argmin([tc for tc, _ in tres]))
            if tres[j][0] >= c:          # no better point: damp harder, or stop
                lam *= 30
                if lam > 1e3:
                    break
                continue
            step = trials[j] - u
            u, (c, r) = trials[j], tres[j]
            lam = lam / 3 if j == 0 else lam * 3
            if np.all(np.abs(step) < h / 2):
                break
        if jac is None or np.any(np.abs(u - jac_at) >= h / 2):
            jac, jitter, spans = self._jacobian(u, r, h, evaluate)
        # 3. uncertainty
        n_eff = len(sig.residual_names(measured, measured)) + sig.WAVE_WEIGHT * sum(
            1 for k in measured if k.endswith("_wave"))
        dof = max(n_eff - p, 1)
        s2 = max(1.0, c / dof + jitter / n_eff)
        cov = self._covariance(jac, jitter, spans, s2)
        u, c, cov = self._profile(u, c, cov, s2, jitter, evaluate)
        sd = np.sqrt(np.abs(np.diag(cov)))
        corr = cov / np.outer(sd, sd) if np.all(sd > 0) else np.eye(p)
        est = self.values(u)
        verdicts = {n: verdict(n, est[n], sd[i]) for i, n in enumerate(self.names)}
        pairs = [(self.names[i], self.names[j], float(corr[i, j]))
                 for i in range(p) for j in range(i + 1, p) if abs(corr[i, j]) > PAIR_CORRELATION]
        [best] = self.signatures([u], signals, stop, "estimate", log)
        return Diagnosis(self.names, est, dict(zip(self.names, sd.tolist())), corr, verdicts,
                         pairs, c, log, measured, best.get("signature"),
                         time.perf_counter() - t0, math.sqrt(s2), float(jitter), (start, stop))

    def _friction_candidate(self, measured, signals, stop, log):
        """One more start (unit point): the nominal run moved by what the pressure levels say
        (Hill 1988, Sec. II.E): static friction by the change of the peaks' half difference,
        Coulomb friction by that of the plateaus', the bias by the change of their mean, each
        psi times V12 ft.lbf/psi.  None when none of the three is fitted."""
        if not {"motor.static_friction", "motor.coulomb_friction",
                "motor.bias_torque"} & set(self.names):
            return None
        nominal = {n: PARAMETERS[n][0] for n in self.names}
        [o] = self.signatures([self.unit_point(nominal)], signals, stop, "global", log)
        if o["status"] != "ok":
            return None
        m, n = measured, o["signature"]

        def half(sgn, kind):
            return (m[f"pressure_{kind}_hi"] + sgn * m[f"pressure_{kind}_lo"]
                    - n[f"pressure_{kind}_hi"] - sgn * n[f"pressure_{kind}_lo"]) / 2
        shift = {"motor.static_friction": half(-1, "peak"),
                 "motor.coulomb_friction": half(-1, "level"),
                 "motor.bias_torque": (half(1, "peak") + half(1, "level")) / 2}
        v = {k: x + V12 * shift.get(k, 0.0) for k, x in nominal.items()}
        return np.clip(self.unit_point(v), 0, 1)

    def _covariance(self, jac, jitter, spans, s2):
        """s^2 (J^T J - D)^-1 in parameter units (module doc, 3.): D = diag(2 Q / step_i^2) is
        what the jitter Q adds to J^T J through the difference quotients; eigenvalues are kept
        at least 12 s^2 (sigma at most the box's span / sqrt(12))."""
        a = jac.T @ jac - np.diag(2.0 * jitter / np.asarray(spans) ** 2)
        w, v = np.linalg.eigh((a + a.T) / 2)
        w = np.maximum(w, 12.0 * s2)
        cov_u = (v / w) @ v.T * s2
        span = self.span()
        return cov_u * np.outer(span, span)

    def _profile(self, u, c, cov, s2, jitter, evaluate):
        """Check the covariance along its principal axes: runs at +-2 sigma on each axis; where
        the cost rises less than the 4 s^2 the linear model predicts (a curved or flat valley)
        once the jitter's own rise is taken off, that axis's variance is stretched by the
        ratio.  A profile run better than the estimate becomes the estimate.  (u, cost,
        covariance in parameter units.)"""
        span = self.span()
        w, v = np.linalg.eigh(cov)
        pts, axes = [], []
        for k in range(len(w)):
            d = 2 * math.sqrt(max(w[k], 0.0)) * v[:, k] / span        # 2 sigma, unit coordinates
            for sgn in (1, -1):
                q = np.clip(u + sgn * d, 0, 1)
                if np.linalg.norm(q - u) > 1e-9:
                    pts.append(q)
                    axes.append((k, np.linalg.norm(q - u) / max(np.linalg.norm(d), 1e-300) * 2))
        if not pts:
            return u, c, cov
        res = evaluate(pts, "profile")
        ratio = {}
        for (k, t), (cq, _) in zip(axes, res):
            if math.isfinite(cq) and t > 0.2:
                ratio.setdefault(k, []).append(max(cq - c - jitter, 0.0) / (t * t * s2))
        for k, rs in ratio.items():
            r = max(float(np.mean(rs)), 0.01)
            if r < 1:
                w[k] /= r
        best = int(np.argmin([cq for cq, _ in res]))
        if res[best][0] < c:
            u, c = pts[best], res[best][0]
        return u, c, (v * w) @ v.T

    def _jacobian(self, u, r, h, evaluate):
        """(d r / d u by differences, Q, the differences' spans in unit coordinates).

        Central differences u +- h; at a bound of the box, the two runs one and two steps
        inside it instead (the same number of runs, and a middle run).  Q, the jitter's power
        (summed over the residual) at one run: the middle run's departure m from the line
        through the ends has E|m|^2 = 1.5 Q when each run jitters independently; Q is the median
        over the parameters (a curvature adds to one parameter's m: the median keeps it out)."""
        p = len(u)
        pts, triples = [], []
        for i in range(p):
            e = np.eye(p)[i] * h[i]
            if u[i] + e[i] > 1:               # at the upper bound: u - 2h, u - h, u
                trip = (u - 2 * e, u - e, None)
            elif u[i] - e[i] < 0:             # at the lower bound: u, u + h, u + 2h
                trip = (None, u + e, u + 2 * e)
            else:
                trip = (u - e, None, u + e)
            triples.append(trip)
            pts += [q for q in trip if q is not None]
        res = iter(evaluate(pts, "jacobian"))
        cols, dev, spans = [], [], []
        for i, trip in enumerate(triples):
            rs = [(q, r) if q is None else (q, next(res)[1]) for q in trip]
            rs = [(u if q is None else q, rr) for q, rr in rs]
            (ql, rl), (qm, rm), (qh, rh) = rs
            if rl is None or rm is None or rh is None:
                cols.append(np.zeros_like(r))
                spans.append(math.inf)
                continue
            d = qh[i] - ql[i]
            cols.append((rh - rl) / d)
            spans.append(d)
            w = (qh[i] - qm[i]) / d              # the line through the ends, at the middle
            dev.append(float(np.sum((rm - (w * rl + (1 - w) * rh)) ** 2)))
        q = float(np.median(dev)) / 1.5 if dev else 0.0
        return np.array(cols).T, q, np.array(spans)


def verdict(name, estimate, sigma):
    """'in tolerance', 'out of tolerance by ...' or 'undetermined: ...' (module doc, 4.)."""
    nom, _, _, tol, unit = PARAMETERS[name]
    dev = estimate - nom
    rel = f" ({dev / nom * 100:+.0f} %)" if nom else ""
    if sigma > tol:
        return (f"undetermined: +-{sigma:.2g} {unit} against a tolerance of +-{tol:.2g} {unit}"
                " (the trace cannot resolve it)")
    if abs(dev) > tol + 2 * sigma:
        return f"out of tolerance by {dev:+.3g} {unit}{rel}"
    if abs(dev) <= tol:
        return "in tolerance"
    return (f"undetermined: {dev:+.3g} {unit}, outside the tolerance of +-{tol:.2g} {unit} "
            f"by less than 2 sigma ({sigma:.2g} {unit})")
