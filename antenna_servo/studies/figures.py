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
                exists over the run's second half), else 0
period and sustained are antenna_servo/orchestrator/limit_cycle.py's (one definition).
"""
import math

import numpy as np

from antenna_servo.orchestrator import limit_cycle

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
    """Mean spacing (s) of upward crossings of mean(y); NaN with fewer than three crossings
    (orchestrator/limit_cycle.py: the project's one definition)."""
    return limit_cycle.period(t, y)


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
        run = (t >= start) & (t <= stop)
        return 1.0 if limit_cycle.sustained(t[run], y[run]) else 0.0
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
