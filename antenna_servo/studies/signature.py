"""The limit-cycle signature of a trace: what `diagnose` fits.

A trace is {signal: (t [s], values)} in the model's units: pressure [psi], axis_rate [deg/s],
valve_current [mA], encoder_counts [count] (any subset; pressure is required: it times the
cycles).  The signature, computed the same way on a measured trace and on a simulated one:

  period           mean spacing of the pressure's upward crossings of its mid level [s]
  <signal>_max/min extremes of the signal's mean cycle (the cycles folded on the pressure's
                   crossings and averaged: noise averages out, phase and length drop out)
  dwell            fraction of the cycle the axis is at rest (|axis rate| < 10 % of its peak
                   on the mean cycle), when the axis rate is in the trace
  <signal>_wave    the mean cycle itself at PHASES points, phase-aligned at the crossing,
                   for the waveform distance

Refused (SignatureError): fewer than MIN_CYCLES cycles; pressure noise (about its moving
average) above a quarter of the cycle's peak-to-peak, or above NOISE_FRACTION of it once
averaged over the cycles (the extremes would then be uncertain by more than a friction
tolerance).

Crossings are found on a 100 ms (centred) moving average with hysteresis (the pressure must
drop below mid - 50 % of its half range between two upward crossings), so noise does not add
cycles.
"""
import math

import numpy as np

SIGNALS = ("pressure", "axis_rate", "valve_current", "encoder_counts")
UNITS = {"pressure": "psi", "axis_rate": "deg/s", "valve_current": "mA", "encoder_counts": "count"}
PHASES = 24
MIN_CYCLES = 3
NOISE_FRACTION = 0.05          # the mean cycle's extremes must be known to 5 % of the cycle
SMOOTH = 0.025                 # s: moving average that separates noise from the signal
SMOOTH_CROSSING = 0.1          # s: moving average the crossings are timed on


class SignatureError(ValueError):
    """The trace cannot give a signature (too short, too noisy): the message says why."""


def _smooth(t, y, width=SMOOTH):
    dt = float(np.median(np.diff(t)))
    n = max(1, int(round(width / dt)))
    if n == 1:
        return y
    k = np.ones(n) / n
    return np.convolve(y, k, mode="same")


def crossings(t, p):
    """Times [s] of the pressure's upward crossings of its mid level (with hysteresis)."""
    ps = _smooth(t, p, SMOOTH_CROSSING)
    core = slice(len(ps) // 50, len(ps) - len(ps) // 50 or None)   # edges of the moving average
    lo, hi = np.percentile(ps[core], [2, 98])
    mid, arm = (lo + hi) / 2, 0.5 * (hi - lo) / 2
    out, armed = [], False
    for k in range(1, len(ps)):
        if ps[k] < mid - arm:
            armed = True
        elif armed and ps[k - 1] < mid <= ps[k]:
            out.append(t[k - 1] + (mid - ps[k - 1]) * (t[k] - t[k - 1]) / (ps[k] - ps[k - 1]))
            armed = False
    return np.array(out)


def noise_level(t, y):
    """Std of the signal about its 25 ms moving average (an estimate of measurement noise)."""
    r = y - _smooth(t, y)
    n = len(r) // 20
    return float(np.std(r[n:len(r) - n])) if len(r) > 40 else 0.0


def mean_cycle(t, y, tc):
    """The signal folded on the crossings tc and averaged: PHASES values over one cycle."""
    shapes = []
    for a, b in zip(tc[:-1], tc[1:]):
        ph = a + (b - a) * np.arange(PHASES) / PHASES
        shapes.append(np.interp(ph, t, y))
    return np.mean(shapes, axis=0)


def signature(trace):
    """{feature: value} of a trace (see the module doc); raises SignatureError."""
    if "pressure" not in trace:
        raise SignatureError("the trace has no pressure column: it times the cycles")
    t, p = trace["pressure"]
    if len(t) < 50:
        raise SignatureError(f"too short to decide: {len(t)} samples")
    lo, hi = np.percentile(_smooth(t, p), [2, 98])
    noise = noise_level(t, p)
    too_noisy = (f"too noisy to decide: pressure noise {noise:.0f} psi against a "
                 f"{hi - lo:.0f} psi peak-to-peak cycle")
    if noise > 0.25 * (hi - lo):
        raise SignatureError(too_noisy)
    tc = crossings(t, p)
    if len(tc) < MIN_CYCLES + 1:
        raise SignatureError(f"too short to decide: {max(len(tc) - 1, 0)} full limit cycles "
                             f"in {t[-1] - t[0]:.1f} s; at least {MIN_CYCLES} are needed")
    if noise / math.sqrt(len(tc) - 1) > NOISE_FRACTION * (hi - lo):
        raise SignatureError(too_noisy + f" over {len(tc) - 1} cycles")
    out = {"period": float(np.mean(np.diff(tc))), "cycles": len(tc) - 1,
           "period_spread": float(np.std(np.diff(tc)))}
    for name, (ts, y) in trace.items():
        shape = mean_cycle(ts, y, tc)
        cyc = [(y[(ts >= a) & (ts < b)].max(), y[(ts >= a) & (ts < b)].min())
               for a, b in zip(tc[:-1], tc[1:]) if np.any((ts >= a) & (ts < b))]
        out[f"{name}_spread"] = float(np.max(np.std(cyc, axis=0))) if len(cyc) > 1 else 0.0
        out[f"{name}_max"], out[f"{name}_min"] = float(shape.max()), float(shape.min())
        out[f"{name}_wave"] = shape
        out[f"{name}_noise"] = noise_level(ts, y) if len(ts) > 40 else 0.0
    if "axis_rate" in trace:
        shape = out["axis_rate_wave"]
        out["dwell"] = float(np.mean(np.abs(shape) < 0.1 * np.max(np.abs(shape))))
    return out


def residuals(model, measured):
    """Weighted residual vector between two signatures (dimensionless, ~1 per tolerance).

    Scales: period 1 % (or its cycle-to-cycle spread over sqrt(cycles), if larger); extremes and
    waveform points 2 % of the measured signal's peak-to-peak, or the noise they average, or
    the cycle-to-cycle spread of the signal's extremes, whichever is largest (a signal whose
    cycles differ from one another says little); dwell 0.02."""
    r = []
    per = measured["period"]
    s = max(0.01 * per, measured["period_spread"] / math.sqrt(measured["cycles"]))
    r.append((model["period"] - per) / s)
    for name in SIGNALS:
        if f"{name}_max" not in measured or f"{name}_max" not in model:
            continue
        p2p = measured[f"{name}_max"] - measured[f"{name}_min"]
        scale = max(0.02 * p2p, measured[f"{name}_noise"] / math.sqrt(measured["cycles"]),
                    measured[f"{name}_spread"], 1e-12)
        r.append((model[f"{name}_max"] - measured[f"{name}_max"]) / scale)
        r.append((model[f"{name}_min"] - measured[f"{name}_min"]) / scale)
        wave = (np.asarray(model[f"{name}_wave"]) - np.asarray(measured[f"{name}_wave"])) / scale
        r.extend((wave / math.sqrt(PHASES)).tolist())   # the waveform weighs like one feature
    if "dwell" in measured and "dwell" in model:
        r.append((model["dwell"] - measured["dwell"]) / 0.02)
    return np.array(r)


def waveform_distance(model, measured, name="pressure"):
    """RMS difference of the phase-aligned mean cycles [the signal's unit]."""
    a, b = np.asarray(model[f"{name}_wave"]), np.asarray(measured[f"{name}_wave"])
    return float(np.sqrt(np.mean((a - b) ** 2)))
