"""Scalar figures extracted from one run's recorded signals.

Each figure is METRIC(SIGNAL) over a window of the run; the window defaults to
the second half (start + (stop - start)/2 .. stop), where a friction limit
cycle has settled.  Signals are system outputs (pressure [psi], axis_rate
[rad/s], valve_current [mA], rate_command [deg/s], encoder_angle [rad]) or any
recorded "component.variable" (e.g. structure.encoder_counts [counts]); a
figure is in its signal's unit, except `period` (s) and `sustained` (1 or 0).

Metrics:
  peak_to_peak  max - min over the window
  amplitude     half the peak-to-peak
  max, min, mean, rms, max_abs
  final         the last recorded value
  period        mean spacing of upward crossings of the window mean of the
                reference signal (default: the signal itself), linearly
                interpolated; NaN when fewer than three crossings
  sustained     1 if the oscillation persists (peak-to-peak of the last quarter
                of the run >= half that of the third quarter, and a period
                exists), else 0
"""
import math

import numpy as np

METRICS = ("peak_to_peak", "amplitude", "max", "min", "mean", "rms", "max_abs", "final",
           "period", "sustained")

#: the limit-cycle figures of Hill's Fig. 9 (used when a study names none)
DEFAULT_FIGURES = [
    {"name": "pressure_p2p", "metric": "peak_to_peak", "signal": "pressure"},
    {"name": "axis_rate_p2p", "metric": "peak_to_peak", "signal": "axis_rate"},
    {"name": "valve_current_p2p", "metric": "peak_to_peak", "signal": "valve_current"},
    {"name": "valve_current_peak", "metric": "max_abs", "signal": "valve_current"},
    {"name": "encoder_counts_p2p", "metric": "peak_to_peak", "signal": "structure.encoder_counts"},
    {"name": "period", "metric": "period", "signal": "pressure"},
    {"name": "sustained", "metric": "sustained", "signal": "pressure"},
]


def crossing_period(t, y):
    """Mean spacing (s) of upward crossings of mean(y); NaN with fewer than three crossings."""
    t, y = np.asarray(t, float), np.asarray(y, float)
    if len(y) < 2 or not np.ptp(y) > 0:
        return math.nan
    m = y.mean()
    up = np.nonzero((y[:-1] < m) & (y[1:] >= m))[0]
    if len(up) < 3:
        return math.nan
    tc = t[up] + (m - y[up]) * (t[up + 1] - t[up]) / (y[up + 1] - y[up])
    return float(np.mean(np.diff(tc)))


def window(t, start, stop, t0=None, t1=None):
    """Boolean mask of samples with t0 <= t <= t1 (defaults: the run's second half)."""
    t = np.asarray(t, float)
    lo = start + (stop - start) / 2 if t0 is None else t0
    hi = math.inf if t1 is None else t1
    return (t >= lo) & (t <= hi)


def metric(name, t, y, start, stop, t0=None, t1=None, ref=None):
    """Value of metric `name` for samples (t [s], y) of a run over [start, stop] s."""
    t, y = np.asarray(t, float), np.asarray(y, float)
    w = window(t, start, stop, t0, t1)
    yw, tw = y[w], t[w]
    if not len(yw):
        return math.nan
    if name == "peak_to_peak":
        return float(np.ptp(yw))
    if name == "amplitude":
        return float(np.ptp(yw)) / 2
    if name == "max":
        return float(yw.max())
    if name == "min":
        return float(yw.min())
    if name == "mean":
        return float(yw.mean())
    if name == "rms":
        return float(np.sqrt(np.mean(yw * yw)))
    if name == "max_abs":
        return float(np.abs(yw).max())
    if name == "final":
        return float(yw[-1])
    if name == "period":
        r = y if ref is None else np.asarray(ref, float)
        return crossing_period(tw, r[w])
    if name == "sustained":
        mid = start + (stop - start) / 2
        q = mid + (stop - mid) / 2
        p3 = y[(t >= mid) & (t < q)]
        p4 = y[t >= q]
        if not len(p3) or not len(p4):
            return 0.0
        ok = np.ptp(p4) > 0 and np.ptp(p4) >= 0.5 * np.ptp(p3) and \
            not math.isnan(crossing_period(t[t >= mid], y[t >= mid]))
        return 1.0 if ok else 0.0
    raise ValueError(f"unknown metric {name!r}")


def extract(result, figures):
    """{figure name: float} from an orchestrator Result; figures: list of spec.Figure."""
    out = {}
    start, stop = float(result.start_time), float(result.stop_time)
    for f in figures:
        y = result[f.signal]
        ref = result[f.reference] if f.reference else None
        out[f.name] = metric(f.metric, result.time, y, start, stop, f.start, f.stop, ref)
    return out
