"""The diagnosis's fit: hardware parameters of the co-simulation from a trace's limit-cycle
signature (studies/signature.py), on the study engine's Dask cluster (studies/execute.py).
The fit asks for runs in batches (Diagnoser.signatures: one task per run, all of a batch in
parallel); simulate_trace is the one place a run is made.

1. Global search: the nominal point and a scrambled Sobol sample of the parameter box, every run
   a task; physics starts: one run at the frictions and bias the pressure levels point to
   (Hill 1988, Sec. II.E: peaks at static friction, plateaus at Coulomb friction, both shifted
   by the bias), and with them the period's change read as a flow gain, or as a deadband; a
   linear model of the residuals fitted to these runs gives one more candidate (its bounded
   least-squares minimum); then up to SURROGATE_ROUNDS surrogate steps (studies/
   diagnose_surrogate.py: a linear model fitted to the 2p + 2 runs nearest the best, its
   minimum within their spread and half that step, a batch of two), while they improve.
2. Local refinement: Levenberg-Marquardt from the best run.  The Jacobian is taken by central
   differences with a step of one tolerance (the scale the verdict is about; a smaller step
   would measure the roughness that the encoder's counts and the 5 ms friction sampling give
   the cost surface; at a bound of the box the two runs one and two steps inside it), its 2p
   runs and two trial steps (two damping values) in parallel.  It stops when the verdicts at
   two consecutive Jacobians agree and the cost fell by less than the jitter Q between them.  The estimate is then the best of every run the fit made
   (Diagnosis.local_worse says when that was not where the local stage ended).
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
   them) and q = Q per residual.  Two parts the Jacobian does not see: the model's own errors
   (the estimate run again at FINE_STEP, and with the NUISANCE change -- what the model
   assumes and the fit does not estimate, the first structural mode's frequency; the parameter shift each change of the model would
   make, added as a variance, less the square the two runs' jitter alone would give it), and the trace's cycle-to-cycle scatter by a cycle
   bootstrap (BOOTSTRAP replicates of the trace's signature, its cycles drawn with
   replacement, mapped to parameters through the Jacobian; a parameter whose bootstrap
   variance is larger takes it).  Then a profile of the misfit: runs at +-2 sigma along each
   principal axis of the covariance (so the correlated parameters move with it, as a re-fit
   would move them); where the cost rises by less than the 4 s^2 the linear model predicts,
   after the jitter's own rise Q is taken off, that axis's variance is stretched by the ratio.
   Finally the sigmas are multiplied by SIGMA_CALIBRATION (the coverage benchmark's).
4. Verdict per parameter (tol its tolerance): undetermined when sigma > tol (the trace cannot
   resolve that tolerance); out of tolerance by the deviation when |estimate - nominal| > tol +
   2 sigma (outside the band by more than 2 sigma); in tolerance when |estimate - nominal| <=
   tol; otherwise undetermined (outside the band by less than 2 sigma).  Pairs with
   |correlation| > PAIR_CORRELATION cannot be told apart.  Per parameter, which signals make
   it identifiable and which measurement would settle it: studies/diagnose_identify.py.
"""
import hashlib
import math
import os
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import diagnose_identify, diagnose_surrogate
from . import signature as sig

STIMULUS = {"position_command": "step:3counts@0"}
V12 = 1.528 / 12.0                       # ft.lbf per psi at the motor shaft [paper]
PAIR_CORRELATION = 0.9
TRANSIENT = 5.0                          # s: the step's transient, left out of every fit run
MODEL_CYCLES = 6                         # cycles in a fit run's window: its features' scatter
FINE_STEP = 1 / 800                      # s: the step-error run's step (the fit's: negotiated)
SURROGATE_ROUNDS = 3
# (deadband [mA], the period's lengthening [s]) of the nominal AZ cycle, measured (45 s runs from
# 5 s: 4.644 s nominal; 4.896, 5.319, 6.136 s)
DEADBAND_DELAY = ((0.0, 0.01, 0.05, 0.1), (0.0, 0.252, 0.675, 1.492))
# what the model assumes and the fit does not estimate, at its own uncertainty: the first
# structural mode's frequency (+-5 %), taken as one of three equally likely values (nominal,
# 5 % down, 5 % up), so its variance is 2/3 of the +5 % shift squared.  (A DAC resolution
# +-1 bit was tried as well: its 4 % on the period and 17 psi on the plateaus, pushed through
# a six-parameter gain, made sigma of the flow gain 26 in3/s/mA on a trace the fit matched to
# its noise; a mismatch that large shows in the misfit, s^2, instead.)
MODE = "structure.mode_frequency_squared[1]"
MODE_NOMINAL = 63.47                     # (rad/s)^2 [paper, AZ]
NUISANCE = ({MODE: MODE_NOMINAL * 1.05 ** 2},)
NUISANCE_WEIGHT = (2 / 3,)
BOOTSTRAP = 200                          # cycle-bootstrap replicates of the trace's signature
# sigma's calibration on the coverage benchmark (bench/diagnosis_coverage.py): the factor that
# brings 90 % of the drawn truths within 2 sigma
SIGMA_CALIBRATION = 1.0

# name: (nominal, lower, upper, tolerance, unit) -- tolerances are the diagnosis's own choice:
# 10 % on friction and flow gain, 20 psi on the bias, 0.01 mA on valve hysteresis and deadband;
# the box holds +-30 % of friction and flow gain, +-314 psi of bias and 0..0.12 mA of lost motion
PARAMETERS = {
    "motor.static_friction": (53.48, 37.0, 75.0, 5.348, "ft.lbf"),
    "motor.coulomb_friction": (44.57, 30.0, 58.0, 4.457, "ft.lbf"),
    "motor.bias_torque": (0.0, -40.0, 40.0, 20 * V12, "ft.lbf"),
    "valve.hysteresis": (0.0, 0.0, 0.12, 0.01, "mA"),
    "valve.deadband": (0.0, 0.0, 0.12, 0.01, "mA"),
    "valve.flow_gain": (38.3, 26.0, 50.0, 3.83, "in3/s/mA"),
}
DEFAULT = tuple(PARAMETERS)


_LOADED = {}          # (package path, its mtime and size, parameter set) -> System


def _loaded(package_path, set_name):
    """The package with its parameter set, read once per process: each run takes its values
    with System.with_parameters (the same System as loading with them, without reading the
    package and its FMUs again)."""
    st = os.stat(package_path)
    key = (str(package_path), st.st_mtime_ns, st.st_size, set_name)
    if key not in _LOADED:
        from antenna_servo.servo import system as servo_system  # the stimulus is in counts
        _LOADED[key] = servo_system.load(package_path, parameter_set=set_name)
    return _LOADED[key]


def simulate_trace(package_path, set_name, values, stop_time, output_interval=0.002,
                   start=0.0, step=None):
    """{signal: (t, y)} of one co-simulation of the 3-count step (the diagnosis's model run;
    the one place a run is made; the package is read once per process).  step:
    the communication step [s] (None: the package's negotiated one)."""
    system = _loaded(package_path, set_name).with_parameters(dict(values))
    res = system.run(stop_time=stop_time, inputs=dict(STIMULUS), output_interval=output_interval,
                     error_estimate=False, step=step)
    t = np.asarray(res.time)
    keep = t >= start
    return {"pressure": (t[keep], np.asarray(res["motor.pressure"])[keep]),
            "axis_rate": (t[keep], np.degrees(np.asarray(res["motor.bullgear_rate"]))[keep]),
            "valve_current": (t[keep], np.asarray(res["amplifier.valve_current"])[keep]),
            "encoder_counts": (t[keep], np.asarray(res["structure.encoder_counts"])[keep])}


def trace_task(package, digest, set_name, values, stop_time, start, output_interval, step=None):
    """Worker task: one run's trace (to make test or benchmark traces on the cluster)."""
    from .worker import package_path
    return simulate_trace(package_path(package, digest), set_name, values, stop_time,
                          output_interval, start, step)


def run_task(package, digest, set_name, values, stop_time, start, output_interval, step=None):
    """Worker task: the signature of one run over [start, stop], on every signal (the fit
    uses the trace's; the identifiability report the others)."""
    from .worker import one_line, package_path
    t0 = time.perf_counter()
    try:
        tr = simulate_trace(package_path(package, digest), set_name, values, stop_time,
                            output_interval, start, step)
        s = sig.signature(tr)
        s.pop("cycle_data")                      # only the trace's own is resampled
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
    local_worse: tuple = None                     # (local stage's cost, a better run's) or None
    sigma_parts: dict = field(default_factory=dict)   # {parameter: {part: sigma}}
    identifiability: dict = field(default_factory=dict)


@dataclass
class Run:
    """One evaluated run: unit point, cost (inf if failed), residual vector, signature."""
    u: np.ndarray
    cost: float
    r: np.ndarray = None
    signature: dict = None


class Diagnoser:
    """Fits parameters of the package's co-simulation to trace signatures on a Dask client.

    Runs are cached by their parameter values, window and step, so diagnosing several traces
    with the same settings reuses the global search's runs."""

    def __init__(self, package, names=DEFAULT, set_name="az", client=None, workers=2,
                 stop_time=None, start=TRANSIENT, samples=None, iterations=4, seed=1,
                 output_interval=0.005, surrogate_rounds=SURROGATE_ROUNDS):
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
        self.surrogate_rounds = surrogate_rounds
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

    # --- runs: the fit asks for batches of runs; each batch is one set of tasks on the cluster
    def _package(self):
        if self._shared is None:
            from .execute import share_package
            self._shared = share_package(self.client, self.data, self.digest)
        return self._shared

    def traces(self, cases):
        """Traces of runs [(values, stop [s], start [s], output interval [s][, step [s]])] on
        the cluster."""
        shared = self._package()
        futures = [self.client.submit(trace_task, shared, self.digest, self.set_name, dict(v),
                                      *case, pure=False)
                   for v, *case in cases]
        return [f.result() for f in futures]

    def signatures(self, points, stop, stage, log, step=None, values=None):
        """Signatures of the runs at unit points (cached), computed in parallel; `values`
        instead of points: runs at those parameter values."""
        shared = self._package()
        vals = [self.values(u) for u in points] if values is None else [dict(v) for v in values]
        keys = [(tuple(sorted((k, round(x, 12)) for k, x in v.items())), stop, self.start, step)
                for v in vals]
        todo = {}
        for k, v in zip(keys, vals):
            if k not in self.cache and k not in todo:
                todo[k] = v
        futures = {k: self.client.submit(run_task, shared, self.digest, self.set_name, v,
                                         stop, self.start, self.output_interval, step,
                                         pure=False)
                   for k, v in todo.items()}
        for k, fut in futures.items():
            self.cache[k] = o = fut.result()
            log.append({"stage": stage, **todo[k], "status": o["status"], "cost": math.nan,
                        "wall_time": o["wall_time"], "message": o.get("message", "")})
        return [self.cache[k] for k in keys]

    def window(self, measured):
        """[start, stop] of the fit runs: MODEL_CYCLES + 1 measured periods, +10 %, whole
        seconds (so that traces of similar periods share runs)."""
        if self.stop_time is not None:
            return self.start, float(self.stop_time)
        return self.start, float(math.ceil(self.start + 1.1 * (MODEL_CYCLES + 1)
                                           * measured["period"]))

    # --- the fit
    def diagnose(self, trace):
        """A Diagnosis of `trace` ({signal: (t, y)}); raises signature.SignatureError."""
        t0 = time.perf_counter()
        measured = sig.signature(trace)
        start, stop = self.window(measured)
        log, seen = [], []
        p = len(self.names)

        def evaluate(points, stage, step=None):
            n0 = len(log)
            outs = self.signatures(points, stop, stage, log, step)
            runs = []
            for u, o in zip(points, outs):
                if o["status"] != "ok":
                    runs.append(Run(np.asarray(u, float), math.inf))
                    continue
                r = sig.residuals(o["signature"], measured)
                c = float(r @ r)
                runs.append(Run(np.asarray(u, float), c if math.isfinite(c) else math.inf,
                                r, o["signature"]))
            for row in log[n0:]:
                u = self.unit_point(row)
                row["cost"] = next((q.cost for q in runs if np.allclose(q.u, u, atol=1e-9)),
                                   math.nan)
            if step is None:                 # the runs the estimate is chosen from
                seen.extend(runs)
            return runs

        best = self._global(measured, evaluate, seen, p, stop, log)
        if best.r is None:
            raise sig.SignatureError("no run of the global search gave a limit cycle: "
                                     + next((row["message"] for row in log if row["message"]), ""))
        best, jac = self._local(best, measured, evaluate, p)
        # the estimate is the best of every run the fit made
        local_worse = None
        top = min(seen, key=lambda q: q.cost)
        if top.cost < best.cost:
            local_worse = (best.cost, top.cost)
            best = top
        h = self.steps()
        if np.any(np.abs(best.u - jac["at"]) >= h / 2):
            jac = self._jacobian(best, h, evaluate)
        # uncertainty
        s2 = self._scale2(best.cost, jac["q"], measured, p)
        cov = self._covariance(jac["j"], jac["q"], jac["spans"], s2)
        cov, parts = self._systematic(cov, best, jac, measured, evaluate, stop, log)
        cov = self._profile(best.u, best.cost, cov, s2, jac["q"], evaluate)
        top = min(seen, key=lambda q: q.cost)    # a Jacobian's or the profile's run may be
        if top.cost < best.cost:                 # better still: within a step or 2 sigma
            local_worse = local_worse or (best.cost, top.cost)
            best = top
        cov = cov * SIGMA_CALIBRATION ** 2
        sd = np.sqrt(np.abs(np.diag(cov)))
        parts = {n: dict({k: float(v[i]) for k, v in parts.items()}, total=float(sd[i]))
                 for i, n in enumerate(self.names)}
        corr = cov / np.outer(sd, sd) if np.all(sd > 0) else np.eye(p)
        est = self.values(best.u)
        verdicts = {n: verdict(n, est[n], sd[i]) for i, n in enumerate(self.names)}
        pairs = [(self.names[i], self.names[j], float(corr[i, j]))
                 for i in range(p) for j in range(i + 1, p) if abs(corr[i, j]) > PAIR_CORRELATION]
        ident = diagnose_identify.identifiability(
            self.names, jac["triples"], measured, best.signature, s2, self.span(),
            [PARAMETERS[n][3] for n in self.names], [PARAMETERS[n][4] for n in self.names])
        return Diagnosis(self.names, est, dict(zip(self.names, sd.tolist())), corr, verdicts,
                         pairs, best.cost, log, measured, best.signature,
                         time.perf_counter() - t0, math.sqrt(s2), float(jac["q"]), (start, stop),
                         local_worse, parts, ident)

    def _global(self, measured, evaluate, seen, p, stop, log):
        """The global stage (module doc, 1.); returns the best run."""
        from scipy.optimize import lsq_linear
        from scipy.stats import qmc
        nominal = self.unit_point({n: PARAMETERS[n][0] for n in self.names})
        with warnings.catch_warnings():     # any sample size: the balance of 2^m is not needed
            warnings.simplefilter("ignore", UserWarning)
            sobol = qmc.Sobol(p, scramble=True, seed=self.seed).random(self.samples)
        runs = evaluate([nominal] + list(sobol), "global")
        starts = self._physics_starts(measured, runs[0])
        if starts:
            evaluate(starts, "global-physics")
        ok = [q for q in seen if q.r is not None]
        if len(ok) >= p + 1:       # the linear model's candidate over the whole box
            a = np.column_stack([np.ones(len(ok)), np.array([q.u for q in ok])])
            coef, *_ = np.linalg.lstsq(a, np.array([q.r for q in ok]), rcond=None)
            evaluate([lsq_linear(coef[1:].T, -coef[0], bounds=(0, 1)).x], "global-linear")
        for _ in range(self.surrogate_rounds):      # surrogate steps around the best run
            ok = [q for q in seen if q.r is not None]
            k = int(np.argmin([q.cost for q in ok]))
            cands = diagnose_surrogate.candidates([q.u for q in ok], [q.r for q in ok], k)
            if not cands or min(q.cost for q in evaluate(cands, "global-surrogate")) >= ok[k].cost:
                break
        return min(seen, key=lambda q: q.cost)

    def _local(self, best, measured, evaluate, p):
        """Levenberg-Marquardt from the best run (module doc, 2.), stopped early when the
        verdicts at two consecutive Jacobians agree and the cost fell by less than the jitter
        Q between them; (best run, last Jacobian)."""
        h = self.steps()
        lam = 1e-2
        jac, said, before = None, None, math.inf
        for _ in range(self.iterations):
            jac = self._jacobian(best, h, evaluate)
            s2 = self._scale2(best.cost, jac["q"], measured, p)
            sd = np.sqrt(np.abs(np.diag(self._covariance(jac["j"], jac["q"], jac["spans"], s2))))
            est = self.values(best.u)
            now = [verdict(n, est[n], sd[i]).split(":")[0].split(" by")[0]
                   for i, n in enumerate(self.names)]
            if now == said and before - best.cost < max(jac["q"], 1.0):
                break                  # the verdicts stand and the cost moves within jitter
            said, before = now, best.cost
            a = jac["j"].T @ jac["j"]
            g = jac["j"].T @ best.r
            trials = []
            for lm in (lam, 30 * lam):
                du = -np.linalg.solve(a + lm * np.diag(np.diag(a) + 1e-12), g)
                trials.append(np.clip(best.u + du, 0, 1))
            tres = evaluate(trials, "refine")
            j = int(np.argmin([q.cost for q in tres]))
            if tres[j].cost >= best.cost:          # no better point: damp harder, or stop
                lam *= 30
                if lam > 1e3:
                    break
                continue
            step = tres[j].u - best.u
            best = tres[j]
            lam = lam / 3 if j == 0 else lam * 3
            if np.all(np.abs(step) < h / 2):
                break
        if jac is None:
            jac = self._jacobian(best, h, evaluate)
        return best, jac

    @staticmethod
    def _scale2(cost, jitter, measured, p):
        """s^2 = max(1, chi^2/dof + Q/n) (module doc, 3.)."""
        n_eff = len(sig.residual_names(measured, measured)) + sig.WAVE_WEIGHT * sum(
            1 for k in measured if k.endswith("_wave"))
        return max(1.0, cost / max(n_eff - p, 1) + jitter / n_eff)

    def _physics_starts(self, measured, nominal_run):
        """More starts (unit points): the nominal run moved by what the pressure levels say
        (Hill 1988, Sec. II.E): static friction by the change of the peaks' half difference,
        Coulomb friction by that of the plateaus', the bias by the change of their mean, each
        psi times V12 ft.lbf/psi; and with that, the period's change read as a flow gain (the
        ramps' speed scales with it) or as a deadband (each ramp waits for the current to
        cross it: DEADBAND_DELAY).  [] when none of these parameters is fitted."""
        if nominal_run.signature is None:
            return []
        m, n = measured, nominal_run.signature

        def half(sgn, kind):
            return (m[f"pressure_{kind}_hi"] + sgn * m[f"pressure_{kind}_lo"]
                    - n[f"pressure_{kind}_hi"] - sgn * n[f"pressure_{kind}_lo"]) / 2
        shift = {"motor.static_friction": half(-1, "peak"),
                 "motor.coulomb_friction": half(-1, "level"),
                 "motor.bias_torque": (half(1, "peak") + half(1, "level")) / 2}
        base = {k: PARAMETERS[k][0] + V12 * shift.get(k, 0.0) for k in self.names}
        starts = [base] if set(shift) & set(self.names) else []
        if "valve.flow_gain" in self.names:
            starts.append(dict(base, **{"valve.flow_gain": PARAMETERS["valve.flow_gain"][0]
                                        * n["period"] / m["period"]}))
        if "valve.deadband" in self.names and m["period"] > n["period"]:
            starts.append(dict(base, **{"valve.deadband": float(np.interp(
                m["period"] - n["period"], DEADBAND_DELAY[1], DEADBAND_DELAY[0]))}))
        return [np.clip(self.unit_point(v), 0, 1) for v in starts]

    def _normal(self, jac, jitter, spans, s2):
        """(eigenvalues, eigenvectors) of J^T J - D in unit coordinates, the eigenvalues kept
        at least 12 s^2 (module doc, 3.)."""
        a = jac.T @ jac - np.diag(2.0 * jitter / np.asarray(spans) ** 2)
        w, v = np.linalg.eigh((a + a.T) / 2)
        return np.maximum(w, 12.0 * s2), v

    def _covariance(self, jac, jitter, spans, s2):
        """s^2 (J^T J - D)^-1 in parameter units (module doc, 3.)."""
        w, v = self._normal(jac, jitter, spans, s2)
        span = self.span()
        return (v / w) @ v.T * s2 * np.outer(span, span)

    def _systematic(self, cov, best, jac, measured, evaluate, stop, log):
        """The covariance with what the Jacobian's does not see (module doc, 3.): the model's
        own errors (the estimate run again at FINE_STEP, and with each NUISANCE change; the
        parameter shift each change would make, added as a variance, less what the two runs'
        jitter adds to a shift's square) and the trace's
        cycle-to-cycle scatter (a cycle bootstrap of the trace's signature mapped through the
        Jacobian; where its variance is larger, it replaces the Jacobian's).  ({part: sigma
        per parameter}.)"""
        span = self.span()
        w, v = self._normal(jac["j"], jac["q"], jac["spans"], 1.0)
        gain = (v / w) @ v.T @ jac["j"].T            # residual -> unit-parameter shift

        def shift(r):
            return -(gain @ (r - best.r)) * span if r is not None and len(r) == len(best.r) \
                else np.zeros(len(span))
        # a shift measured between two runs carries both runs' jitter, 2 Q over the residual:
        # its expected square, 2 Q / n gain gain^T, is taken off (jitter is in s^2 already)
        noise = 2.0 * jac["q"] / max(len(best.r), 1) * (gain @ gain.T) * np.outer(span, span)

        def psd(m):
            w_, v_ = np.linalg.eigh((m + m.T) / 2)
            return (v_ * np.maximum(w_, 0.0)) @ v_.T
        parts = {"jacobian": np.sqrt(np.abs(np.diag(cov)))}
        [fine] = evaluate([best.u], "step-error", step=FINE_STEP)
        d = shift(fine.r)
        step_cov = psd(np.outer(d, d) - noise)
        parts["step_error"] = np.sqrt(np.diag(step_cov))
        est = self.values(best.u)
        outs = self.signatures(None, stop, "model-error", log,
                               values=[{**est, **nz} for nz in NUISANCE])
        nuisance = np.zeros_like(cov)
        for o, weight in zip(outs, NUISANCE_WEIGHT):
            if o["status"] == "ok":
                d = shift(sig.residuals(o["signature"], measured))
                nuisance += weight * (np.outer(d, d) - noise)
        nuisance = psd(nuisance)
        parts["model_error"] = np.sqrt(np.diag(nuisance))
        model_cov = step_cov + nuisance
        # no more than the box's own spread, span / sqrt(12) (the Jacobian's bound too)
        f = np.minimum(1.0, span / math.sqrt(12) / np.sqrt(np.maximum(np.diag(model_cov), 1e-300)))
        model_cov = model_cov * np.outer(f, f)
        rng = np.random.default_rng(self.seed)
        shifts = []
        for _ in range(BOOTSTRAP):
            r = sig.residuals(best.signature, sig.replicate(measured, rng))
            if len(r) == len(best.r) and np.all(np.isfinite(r)):
                shifts.append(shift(r))
        boot = np.atleast_2d(np.cov(np.array(shifts).T)) if len(shifts) > 2 else np.zeros_like(cov)
        parts["cycle_bootstrap"] = np.sqrt(np.abs(np.diag(boot)))
        total = cov + model_cov
        old = np.sqrt(np.abs(np.diag(total)))
        new = np.sqrt(np.maximum(np.diag(total), np.diag(boot) + np.diag(model_cov)))
        f = np.where(old > 0, new / np.where(old > 0, old, 1), 1.0)
        return total * np.outer(f, f), parts

    def _profile(self, u, c, cov, s2, jitter, evaluate):
        """Check the covariance along its principal axes: runs at +-2 sigma on each axis; where
        the cost rises less than the 4 s^2 the linear model predicts (a curved or flat valley)
        once the jitter's own rise is taken off, that axis's variance is stretched by the
        ratio (the covariance, in parameter units; a profile run better than the estimate
        becomes the estimate in diagnose, as any run does)."""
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
            return cov
        res = evaluate(pts, "profile")
        ratio = {}
        for (k, t), q in zip(axes, res):
            if math.isfinite(q.cost) and t > 0.2:
                ratio.setdefault(k, []).append(max(q.cost - c - jitter, 0.0) / (t * t * s2))
        for k, rs in ratio.items():
            r = max(float(np.mean(rs)), 0.01)
            if r < 1:
                w[k] /= r
        return (v * w) @ v.T

    def _jacobian(self, best, h, evaluate):
        """{"j": d r / d u by differences, "q": Q, "spans": the differences' spans in unit
        coordinates, "triples": per parameter its three runs ((u, signature) x 3), "at": u}.

        Central differences u +- h; at a bound of the box, the two runs one and two steps
        inside it instead (the same number of runs, and a middle run).  Q, the jitter's power
        (summed over the residual) at one run: the middle run's departure m from the line
        through the ends has E|m|^2 = 1.5 Q when each run jitters independently; Q is the median
        over the parameters (a curvature adds to one parameter's m: the median keeps it out)."""
        u, r = best.u, best.r
        p = len(u)
        pts, plans = [], []
        for i in range(p):
            e = np.eye(p)[i] * h[i]
            if u[i] + e[i] > 1:               # at the upper bound: u - 2h, u - h, u
                plan = (u - 2 * e, u - e, None)
            elif u[i] - e[i] < 0:             # at the lower bound: u, u + h, u + 2h
                plan = (None, u + e, u + 2 * e)
            else:
                plan = (u - e, None, u + e)
            plans.append(plan)
            pts += [q for q in plan if q is not None]
        res = iter(evaluate(pts, "jacobian"))
        cols, dev, spans, triples = [], [], [], []
        for i, plan in enumerate(plans):
            (ql, rl), (qm, rm), (qh, rh) = trip = [(best.u, best) if q is None else (q, next(res))
                                                   for q in plan]
            if rl.r is None or rm.r is None or rh.r is None:
                cols.append(np.zeros_like(r))
                spans.append(math.inf)
                triples.append(None)
                continue
            triples.append([(q, run.signature) for q, run in trip])
            d = qh[i] - ql[i]
            cols.append((rh.r - rl.r) / d)
            spans.append(d)
            w = (qh[i] - qm[i]) / d              # the line through the ends, at the middle
            dev.append(float(np.sum((rm.r - (w * rl.r + (1 - w) * rh.r)) ** 2)))
        q = float(np.median(dev)) / 1.5 if dev else 0.0
        return {"j": np.array(cols).T, "q": q, "spans": np.array(spans), "triples": triples,
                "at": u.copy()}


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
