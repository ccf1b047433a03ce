"""The one definition of a limit cycle's crossings, period and persistence.

Used by the studies' figures (`period`, `sustained`), the validation's limit-cycle metrics, the
run summary and `compare` (the orchestrator), and the diagnosis's signature, so that "the period"
means the same thing everywhere (Hill 1988, Figs. 9-10: the AZ friction limit cycle, ~4.6 s).

  crossings(t, y)   times [s] of the upward crossings of a level (default: the mean of y), each
                    linearly interpolated between samples; after a crossing the signal must fall
                    below level - HYSTERESIS x (level - min y) before the next one counts, so
                    ripple or noise at the level does not add cycles
  period(t, y)      mean spacing of the crossings [s]; NaN with fewer than MIN_CROSSINGS
  sustained(t, y)   the oscillation persists: a period exists and the last quarter's
                    peak-to-peak is at least half the third quarter's (of the span given)
  oscillation(t, y) the peak-to-peak, period and persistence over the last half of a run
"""
import math

import numpy as np

HYSTERESIS = 0.5          # fraction of the level's distance to the minimum the signal must drop
MIN_CROSSINGS = 3         # two full cycles


def crossings(t, y, level=None, hysteresis=HYSTERESIS):
    """Times [s] of the upward crossings of `level` (default mean(y)) by the samples (t, y)."""
    t, y = np.asarray(t, float), np.asarray(y, float)
    if len(y) < 2 or not np.ptp(y) > 0:
        return np.empty(0)
    m = float(np.mean(y)) if level is None else float(level)
    arm = m - hysteresis * max(m - float(y.min()), 0.0)
    below = y < arm if hysteresis > 0 else y < m
    up = np.nonzero((y[:-1] < m) & (y[1:] >= m))[0]
    if not len(up):
        return np.empty(0)
    # a crossing counts only if the signal was below the arming level since the previous one
    last_below = np.maximum.accumulate(np.where(below, np.arange(len(y)), -1))
    keep, prev = [], -1
    for k in up:
        if last_below[k] > prev:
            keep.append(k)
            prev = k
    k = np.array(keep, dtype=int)
    if not len(k):
        return np.empty(0)
    return t[k] + (m - y[k]) * (t[k + 1] - t[k]) / (y[k + 1] - y[k])


def period(t, y, level=None):
    """Mean spacing [s] of the upward crossings; NaN with fewer than MIN_CROSSINGS."""
    tc = crossings(t, y, level)
    return float(np.mean(np.diff(tc))) if len(tc) >= MIN_CROSSINGS else math.nan


def sustained(t, y, reference=None):
    """True if the oscillation of y over the span (t) persists: a period of the reference
    (default y) exists and the last quarter's peak-to-peak is >= half the third quarter's,
    the span being read as its second half."""
    t, y = np.asarray(t, float), np.asarray(y, float)
    if len(t) < 8:
        return False
    ref = y if reference is None else np.asarray(reference, float)
    mid = t[0] + (t[-1] - t[0]) / 2
    q = mid + (t[-1] - mid) / 2
    p3, p4 = y[(t >= mid) & (t < q)], y[t >= q]
    if not len(p3) or not len(p4):
        return False
    half = t >= mid
    return bool(np.ptp(p4) > 0 and np.ptp(p4) >= 0.5 * np.ptp(p3)
                and not math.isnan(period(t[half], ref[half])))


def oscillation(t, y, reference=None):
    """{peak_to_peak, period (s or None), sustained} of y over the last half of the run; the
    period is the reference's (default y's)."""
    t, y = np.asarray(t, float), np.asarray(y, float)
    if len(t) < 8:
        return {"peak_to_peak": float("nan"), "period": None, "sustained": False}
    ref = y if reference is None else np.asarray(reference, float)
    half = t >= t[0] + (t[-1] - t[0]) / 2
    per = period(t[half], ref[half])
    p2p = float(np.ptp(y[half]))
    return {"peak_to_peak": p2p, "period": None if math.isnan(per) else per,
            "sustained": bool(p2p > 0 and sustained(t, y, ref))}
