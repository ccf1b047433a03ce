"""Which signals of a trace make each parameter identifiable, and which measurement would settle
an undetermined one (studies/diagnose_fit.py, after the fit).

The fit's model runs give the signature of every signal (pressure, axis rate, valve current,
encoder counts), whatever the trace holds, so the last Jacobian's runs also give each signal's
own sensitivity to each parameter.  Per set of signals the covariance is the fit's (the
Jacobian's rows of those signals, the jitter measured on those rows and taken off their
curvature, the misfit's scale s^2); for a signal the trace lacks, its "measurement" is the
estimate's own run, with the standard errors the trace's length would give (the run's, times
sqrt(run cycles / trace cycles)).  So, per parameter: sigma from each signal of the trace alone,
and sigma if one more signal were measured.
"""
import math

import numpy as np

from . import signature as sig


def virtual_measurement(measured, model):
    """measured, with each signal it lacks taken from the run `model` (its features, waves and
    peak-to-peak; standard errors scaled to the trace's number of cycles)."""
    out = dict(measured)
    have = {sig.feature_signal(k[:-3]) for k in measured if k.endswith("_se")}
    scale = math.sqrt(model["cycles"] / max(measured["cycles"], 1))
    for k, v in model.items():
        if not k.endswith("_se") or sig.feature_signal(k[:-3]) in have:
            continue
        out[k[:-3]], out[k] = model[k[:-3]], v * scale
    for name in sig.SIGNALS:
        if name not in have and f"{name}_wave" in model:
            out[f"{name}_wave"] = model[f"{name}_wave"]
            out[f"{name}_p2p"] = model[f"{name}_p2p"]
    return out


def _sigmas(rows, signals, spans, s2, span):
    """Per parameter sigma [parameter units] from the rows of `signals` (module doc)."""
    p = len(rows)
    keys = sorted({k for r in rows if r for k, (s, _, _) in r.items() if s in signals})
    if not keys:
        return np.full(p, math.inf)
    jac = np.zeros((len(keys), p))
    dev = []
    for i, r in enumerate(rows):
        if not r:
            continue
        jac[:, i] = [r[k][1] if k in r else 0.0 for k in keys]
        dev.append(sum(r[k][2] for k in keys if k in r))
    q = float(np.median(dev)) / 1.5 if dev else 0.0
    a = jac.T @ jac - np.diag(2.0 * q / np.asarray(spans) ** 2)
    w, v = np.linalg.eigh((a + a.T) / 2)
    w = np.maximum(w, 12.0 * s2)
    cov = (v / w) @ v.T * s2 * np.outer(span, span)
    return np.sqrt(np.abs(np.diag(cov)))


def identifiability(names, triples, measured, model, s2, span, tolerances, units):
    """{parameter: {"sigma_alone": {signal: sigma}, "sigma_with": {signal: sigma},
    "identifiable_from": [signals], "suggest": text}}.

    triples: per parameter the last Jacobian's ((u, signature) low, middle, high) in unit
    coordinates, or None where a run failed; model: the estimate's run's signature."""
    virtual = virtual_measurement(measured, model)
    have = [n for n in sig.SIGNALS if f"{n}_wave" in measured]
    missing = [n for n in sig.SIGNALS if n not in have and f"{n}_wave" in virtual]
    rows, spans = [], []
    for i, trip in enumerate(triples):
        if trip is None or any(s is None for _, s in trip):
            rows.append(None)
            spans.append(math.inf)
            continue
        (ul, sl), (um, sm), (uh, sh) = trip
        d = uh[i] - ul[i]
        w = (uh[i] - um[i]) / d
        rl, rm, rh = ({k: (s, x) for s, k, x in sig.keyed_residuals(q, virtual)}
                      for q in (sl, sm, sh))
        keys = rl.keys() & rm.keys() & rh.keys()
        rows.append({k: (rl[k][0], (rh[k][1] - rl[k][1]) / d,
                         (rm[k][1] - (w * rl[k][1] + (1 - w) * rh[k][1])) ** 2) for k in keys})
        spans.append(d)
    alone = {n: _sigmas(rows, {n}, spans, s2, span) for n in have}
    now = _sigmas(rows, set(have), spans, s2, span)
    more = {n: _sigmas(rows, set(have) | {n}, spans, s2, span) for n in missing}
    out = {}
    for i, name in enumerate(names):
        tol, unit = tolerances[i], units[i]
        entry = {"sigma_alone": {n: float(s[i]) for n, s in alone.items()},
                 "sigma_with": {n: float(s[i]) for n, s in more.items()},
                 "identifiable_from": [n for n in have if alone[n][i] <= tol]}
        entry["suggest"] = _suggest(now[i], tol, unit, entry["sigma_with"], measured["cycles"])
        out[name] = entry
    return out


def _suggest(sigma, tol, unit, with_more, cycles):
    """The measurement that would bring sigma within the tolerance, in words ('' if it is)."""
    if sigma <= tol:
        return ""
    if with_more:
        best = min(with_more, key=with_more.get)
        if with_more[best] <= tol:
            return (f"record {best.replace('_', ' ')} as well: sigma would be about "
                    f"{with_more[best]:.2g} {unit}")
    need = math.ceil(cycles * (sigma / tol) ** 2)
    return (f"no one more signal resolves it; a trace of about {need} cycles would "
            f"(sigma falls as 1/sqrt(cycles))")
