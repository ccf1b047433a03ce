"""The diagnosis's surrogate step (studies/diagnose_fit.py, its global stage): a linear model of
the residual vector fitted to the runs nearest the best one, and the model's bounded
least-squares minimum.

Why a regression and not a derivative: the stick-slip cycle's cost is rough on the scale of a
tolerance (the encoder's counts, the DAC's steps and the friction's 5 ms sampling make every
run's signature jitter), so a difference quotient at one point reads that roughness and a
local search stops in its dents; a least-squares plane through runs spread over a neighbourhood
averages the jitter out, and its minimum is a step the roughness cannot trap.
"""
import numpy as np

MIN_RADIUS = 0.05          # of the box: the smallest trust region per coordinate


def candidates(points, vectors, best):
    """Two unit points to try next: the minimum of r(u) ~ a + B (u - best) over the box and a
    trust region (per coordinate, the neighbours' own spread around the best), and half that
    step.  points/vectors: the runs with a residual; best: the index of the best run.  The
    model is fitted to the 2p + 2 runs nearest the best (unit coordinates); [] with fewer
    than p + 2 runs."""
    from scipy.optimize import lsq_linear
    u = np.asarray(points, float)
    r = np.asarray(vectors, float)
    p = u.shape[1]
    if len(u) < p + 2:
        return []
    ub = u[best]
    near = np.argsort(np.linalg.norm(u - ub, axis=1))[:2 * p + 2]
    du = u[near] - ub
    a = np.column_stack([np.ones(len(near)), du])
    coef, *_ = np.linalg.lstsq(a, r[near], rcond=None)
    radius = np.maximum(np.max(np.abs(du), axis=0), MIN_RADIUS)
    lo = np.maximum(-ub, -radius)
    hi = np.minimum(1 - ub, radius)
    hi = np.maximum(hi, lo + 1e-12)
    step = lsq_linear(coef[1:].T, -coef[0], bounds=(lo, hi)).x
    if np.linalg.norm(step) < 1e-6:
        return []
    return [np.clip(ub + step, 0, 1), np.clip(ub + step / 2, 0, 1)]
