"""Random fault cases that judge the diagnosis (bench/diagnosis_coverage.py, and a few of them in
tests/test_diagnose_coverage.py): the truth drawn from a seed, never chosen, the traces the
co-simulation makes of it, and the score of a diagnosis against it.

A case: one or two hardware parameters off nominal, each uniform over +-30 % (frictions, flow
gain), 0..0.1 mA (hysteresis, deadband) or +-200 psi (bias, x 1.528/12 ft.lbf per psi), with
static friction kept at least 5 % above Coulomb friction (the motor refuses less; such draws are
drawn again); a random pressure noise (1..15 psi, the other signals' in proportion), length,
start phase (the first 6..12 s dropped), sampling (1..10 ms, not aligned with the model's step)
and set of signals (pressure alone, or with valve current, axis rate, encoder counts); the trace
made at a finer step than the fit's (1.25, 1 or 0.5 ms against the negotiated 2.5 ms); and in a
third of the cases a model mismatch the fit cannot represent: the first structural mode's
frequency 2..6 % off, or a DAC of 11 or 13 bits instead of 12.
"""
import math
from dataclasses import dataclass, field

import numpy as np

from .diagnose_fit import MODE, MODE_NOMINAL, PARAMETERS, V12

NOMINAL = {n: v[0] for n, v in PARAMETERS.items()}
RANGES = {
    "motor.static_friction": (0.7 * NOMINAL["motor.static_friction"],
                              1.3 * NOMINAL["motor.static_friction"]),
    "motor.coulomb_friction": (0.7 * NOMINAL["motor.coulomb_friction"],
                               1.3 * NOMINAL["motor.coulomb_friction"]),
    "motor.bias_torque": (-200 * V12, 200 * V12),
    "valve.hysteresis": (0.0, 0.1),
    "valve.deadband": (0.0, 0.1),
    "valve.flow_gain": (0.7 * NOMINAL["valve.flow_gain"], 1.3 * NOMINAL["valve.flow_gain"]),
}
STATIC_OVER_COULOMB = 1.05
NOISE_PSI = (1.0, 15.0)
# the other signals' noise per psi of pressure noise (bench/diagnosis.py's 5 psi set, /5)
NOISE_PER_PSI = {"pressure": 1.0, "axis_rate": 4e-6, "valve_current": 4e-4, "encoder_counts": 0.0}
LENGTH_S = (24.0, 40.0)
START_S = (6.0, 12.0)
SAMPLING_S = (0.001, 0.010)
TRACE_STEPS = (1 / 800, 1 / 1000, 1 / 2000)
SIGNAL_SETS = (("pressure",), ("pressure", "valve_current"),
               ("pressure", "axis_rate", "valve_current"), ("pressure", "encoder_counts"))
MISMATCH_SHARE = 1 / 3
CLEAR = 1.5                              # a clear fault: this many tolerances outside the band


@dataclass
class Case:
    index: int
    faults: dict                         # the fitted parameters' drawn values
    mismatch: dict                       # parameters the fit does not represent
    noise: float                         # psi
    start: float                         # s: the trace's first sample
    length: float                        # s
    sampling: float                      # s
    step: float                          # s: the trace's communication step
    signals: tuple
    noise_seed: int = 0
    extra: dict = field(default_factory=dict)

    def values(self):
        return {**self.faults, **self.mismatch}

    def truth(self, names):
        return {n: self.faults.get(n, NOMINAL[n]) for n in names}

    def describe(self):
        f = ", ".join(f"{n.split('.')[1]} {_dev(n, v)}" for n, v in self.faults.items())
        m = ", ".join(f"{n} {v:.4g}" for n, v in self.mismatch.items())
        return (f"{f}{'; mismatch ' + m if m else ''}; {self.noise:.1f} psi, "
                f"{self.start:.1f}+{self.length:.0f} s at {self.sampling * 1e3:.1f} ms, "
                f"step {self.step * 1e3:g} ms, {'+'.join(self.signals)}")


def _dev(name, value):
    nom = NOMINAL[name]
    return f"{value - nom:+.3g}" + (f" ({(value - nom) / nom * 100:+.0f} %)" if nom else "")


def _faults(rng, names):
    """One or two parameters of `names` off nominal, drawn until the frictions are valid."""
    while True:
        k = int(rng.integers(1, 3)) if len(names) > 1 else 1
        picked = [names[i] for i in sorted(rng.choice(len(names), size=k, replace=False))]
        faults = {n: float(rng.uniform(*RANGES[n])) for n in picked}
        full = {**NOMINAL, **faults}
        if full["motor.static_friction"] >= STATIC_OVER_COULOMB * full["motor.coulomb_friction"]:
            return faults


def draw(seed, count, names=tuple(PARAMETERS), length=LENGTH_S, signal_sets=SIGNAL_SETS,
         steps=TRACE_STEPS, mismatch_share=MISMATCH_SHARE):
    """`count` cases, case i from the generator seeded (seed, i) (so a case does not depend
    on how many are drawn); faults among `names`."""
    out = []
    for i in range(count):
        rng = np.random.default_rng([seed, i])
        faults = _faults(rng, list(names))
        mismatch = {}
        if rng.uniform() < mismatch_share:
            if rng.uniform() < 0.5:
                off = rng.choice([-1, 1]) * rng.uniform(0.02, 0.06)
                mismatch[MODE] = float(MODE_NOMINAL * (1 + off) ** 2)
            else:
                mismatch["dac.bits"] = int(rng.choice([11, 13]))
        out.append(Case(i, faults, mismatch, float(rng.uniform(*NOISE_PSI)),
                        float(rng.uniform(*START_S)), float(rng.uniform(*length)),
                        round(float(rng.uniform(*SAMPLING_S)), 4),
                        float(steps[int(rng.integers(len(steps)))]),
                        signal_sets[int(rng.integers(len(signal_sets)))],
                        int(rng.integers(2 ** 31))))
    return out


def traces(diagnoser, cases):
    """The cases' noisy traces {signal: (t, y)}, made in parallel on the diagnoser's cluster."""
    # the run ends on a whole 0.1 s: a whole number of any trace step's
    raw = diagnoser.traces([(c.values(), math.ceil((c.start + c.length) * 10) / 10, c.start,
                             c.sampling, c.step) for c in cases])
    out = []
    for c, tr in zip(cases, raw):
        rng = np.random.default_rng(c.noise_seed)
        out.append({k: (t, y + rng.normal(0.0, c.noise * NOISE_PER_PSI[k], len(y))
                        if NOISE_PER_PSI[k] else y)
                    for k, (t, y) in tr.items() if k in c.signals})
    return out


def cost_at(diagnoser, diagnosis, values):
    """The fit's cost of a run at `values` (the truth) against the diagnosed trace."""
    from . import signature as sig
    [o] = diagnoser.signatures(None, diagnosis.window[1], "truth", [], values=[values])
    if o["status"] != "ok":
        return math.inf
    r = sig.residuals(o["signature"], diagnosis.measured)
    return float(r @ r)


def score(case, diagnosis):
    """Per fitted parameter: truth, estimate, sigma, and whether the truth is within 2 sigma,
    the fault is clear (CLEAR tolerances outside the band), it is named out of tolerance
    (on the right side), and whether an 'out' is false (the truth within its tolerance, or on
    the other side of nominal)."""
    rows = []
    for n, truth in case.truth(diagnosis.names).items():
        nom, _, _, tol, _ = PARAMETERS[n]
        est, sd = diagnosis.estimate[n], diagnosis.sigma[n]
        out = diagnosis.verdicts[n].startswith("out of tolerance")
        right_side = bool(np.sign(est - nom) == np.sign(truth - nom))
        rows.append({"case": case.index, "parameter": n, "truth": truth, "estimate": est,
                     "sigma": sd, "within_2sigma": abs(est - truth) <= 2 * sd,
                     "clear": abs(truth - nom) >= (1 + CLEAR) * tol,
                     "named_out": out and right_side,
                     "false_out": out and (abs(truth - nom) <= tol or not right_side),
                     "verdict": diagnosis.verdicts[n]})
    return rows


def table(rows, diagnoses):
    """The coverage table's figures: {figure: value} over all cases' score rows and
    [(diagnosis, cost at the truth, wall time [s])]."""
    clear = [r for r in rows if r["clear"]]
    ratio = [d.cost / max(ct, 1e-12) for d, ct, _ in diagnoses if math.isfinite(ct)]
    return {"cases": len(diagnoses), "parameters": len(rows),
            "within_2sigma": float(np.mean([r["within_2sigma"] for r in rows])) if rows else math.nan,
            "clear_faults": len(clear),
            "clear_named_out": float(np.mean([r["named_out"] for r in clear])) if clear else math.nan,
            "false_out": sum(r["false_out"] for r in rows),
            "median_cost_estimate": float(np.median([d.cost for d, _, _ in diagnoses])),
            "median_cost_truth": float(np.median([ct for _, ct, _ in diagnoses])),
            "median_cost_ratio": float(np.median(ratio)) if ratio else math.nan,
            # beyond noise: by more than the runs' own jitter Q (one point's cost moves by
            # that much from one window of the cycle to another)
            "worse_than_truth": sum(d.cost > ct + max(d.jitter, 1.0) for d, ct, _ in diagnoses),
            "median_runs": float(np.median([len(d.runs) for d, _, _ in diagnoses])),
            "median_wall_s": float(np.median([w for _, _, w in diagnoses])),
            "max_wall_s": float(max(w for _, _, w in diagnoses))}
