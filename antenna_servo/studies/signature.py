"""The limit-cycle signature of a trace: what `diagnose` fits.

A trace is {signal: (t [s], values)} in the model's units: pressure [psi], axis_rate [deg/s],
valve_current [mA], encoder_counts [count] (any subset; pressure is required: it times the
cycles).  The trace is cut into cycles at the pressure's upward crossings of its mid level
(orchestrator/limit_cycle.py on a 100 ms moving average); every feature is measured on each cycle and
averaged, with its standard error over the cycles (`<feature>_se`), so the start phase and the
length drop out and noise averages down.  Pressure features (Hill 1988, Fig. 10; in psi unless
said):

  period                 the cycle's length [s]
  period_spread          the standard deviation of the cycles' lengths [s]: the cycle's
                         irregularity (a valve hysteresis makes it large: 0.03 s nominal,
                         0.3 s with 0.095 mA), with its own standard error sd/sqrt(2(n-1))
  pressure_peak_hi/lo    the break-away peaks (max/min of the 50 ms moving average): the static
                         friction level, shifted by the bias
  pressure_level_hi/lo   the friction plateaus (median of the upper/lower half of the cycle):
                         where the shaft slid to a stop, the Coulomb level shifted by the bias;
                         hi and lo differ by twice the friction, their mean is the asymmetry
                         the bias torque makes (+594/-281 psi for DSS-14's 150 psi)
  pressure_dwell_hi/lo   the fraction of the cycle spent within 10 % of the peak-to-peak of the
                         plateau: the dwell at the friction levels (the ramps between them are
                         set by the valve: flow gain, deadband, hysteresis)
  pressure_wave          the mean cycle, phase-aligned at the crossing, at PHASES points (the
                         waveform distance)

Each other signal gives <signal>_max/min (its cycles' extremes) and <signal>_wave; the axis
rate also `dwell` (the fraction of the cycle at rest, |rate| < 10 % of its typical peak).  The
per-cycle values stay with the signature ("cycle_data"), so that `replicate` can draw its cycles
with replacement: a cycle bootstrap of the trace's own cycle-to-cycle scatter.

Refused (SignatureError): fewer than MIN_CYCLES cycles; pressure noise (about its moving
average) above a quarter of the cycle's peak-to-peak, or above NOISE_FRACTION of it once
averaged over the cycles (the levels would then be uncertain by more than a friction tolerance).
"""
import math

import numpy as np

from antenna_servo.orchestrator import limit_cycle as lc

SIGNALS = ("pressure", "axis_rate", "valve_current", "encoder_counts")
UNITS = {"pressure": "psi", "axis_rate": "deg/s", "valve_current": "mA", "encoder_counts": "count"}
PHASES = 32
MIN_CYCLES = 3
NOISE_FRACTION = 0.05          # the features must be known to 5 % of the cycle
SMOOTH = 0.025                 # s: moving average that separates noise from the signal
SMOOTH_PEAK = 0.05             # s: moving average the peaks and plateaus are read on
SMOOTH_CROSSING = 0.1          # s: moving average the crossings are timed on
BAND = 0.10                    # plateau band, fraction of the peak-to-peak
PRESSURE_FEATURES = ("period", "pressure_peak_hi", "pressure_peak_lo", "pressure_level_hi",
                     "pressure_level_lo", "pressure_dwell_hi", "pressure_dwell_lo")


class SignatureError(ValueError):
    """The trace cannot give a signature (too short, too noisy): the message says why."""


def _smooth(t, y, width=SMOOTH):
    """Centred moving average of `width` seconds (the ends padded with the end values)."""
    dt = float(np.median(np.diff(t)))
    n = max(1, int(round(width / dt)))
    if n == 1:
        return np.asarray(y, float)
    y = np.asarray(y, float)
    pad = np.concatenate([np.full(n, y[0]), y, np.full(n, y[-1])])
    return np.convolve(pad, np.ones(n) / n, mode="same")[n:-n]


def crossings(t, p):
    """Times [s] of the pressure's upward crossings of its mid level: orchestrator/limit_cycle.py's
    crossings of the 100 ms moving average at the middle of its 2 %..98 % range."""
    ps = _smooth(t, p, SMOOTH_CROSSING)
    lo, hi = np.percentile(ps, [2, 98])
    return lc.crossings(t, ps, level=(lo + hi) / 2)


def noise_level(t, y):
    """Std of the signal about its 25 ms moving average (an estimate of measurement noise)."""
    r = np.asarray(y, float) - _smooth(t, y)
    n = len(r) // 20
    return float(np.std(r[n:len(r) - n])) if len(r) > 40 else 0.0


def _per_cycle(t, y, tc):
    """Index arrays of the samples of each cycle between consecutive crossings (None where a
    cycle has too few samples to measure)."""
    out = []
    for a, b in zip(tc[:-1], tc[1:]):
        k = np.nonzero((t >= a) & (t < b))[0]
        out.append(k if len(k) > 4 else None)
    return out


def cycle_shapes(t, y, tc):
    """The signal folded on the crossings tc: one row of PHASES values per cycle."""
    return np.array([np.interp(a + (b - a) * np.arange(PHASES) / PHASES, t, y)
                     for a, b in zip(tc[:-1], tc[1:])])


def mean_cycle(t, y, tc):
    """The signal folded on the crossings tc and averaged: PHASES values over one cycle."""
    return np.mean(cycle_shapes(t, y, tc), axis=0)


def cycle_features(trace):
    """(whole-trace figures, {feature: one value per cycle, NaN where a cycle cannot give it},
    {signal: per-cycle shapes}): what `signature` averages, kept per cycle so that a cycle
    bootstrap (`replicate`) can resample the trace's own cycle-to-cycle scatter."""
    if "pressure" not in trace:
        raise SignatureError("the trace has no pressure column: it times the cycles")
    t, p = (np.asarray(x, float) for x in trace["pressure"])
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
    n = len(tc) - 1
    if noise / math.sqrt(n) > NOISE_FRACTION * (hi - lo):
        raise SignatureError(too_noisy + f" over {n} cycles")
    whole = {"cycles": n, "pressure_p2p": float(hi - lo), "pressure_noise": noise}
    feats = {k: np.full(n, np.nan) for k in PRESSURE_FEATURES}
    feats["period"] = np.diff(tc)
    band = BAND * (hi - lo)
    mid = (lo + hi) / 2
    ps = _smooth(t, p, SMOOTH_PEAK)
    for c, k in enumerate(_per_cycle(t, ps, tc)):
        if k is None:
            continue
        y = ps[k]
        up, dn = y[y >= mid], y[y < mid]
        if not len(up) or not len(dn):
            continue
        lh, ll = float(np.median(up)), float(np.median(dn))
        feats["pressure_peak_hi"][c] = y.max()
        feats["pressure_peak_lo"][c] = y.min()
        feats["pressure_level_hi"][c] = lh
        feats["pressure_level_lo"][c] = ll
        feats["pressure_dwell_hi"][c] = np.mean(np.abs(y - lh) < band)
        feats["pressure_dwell_lo"][c] = np.mean(np.abs(y - ll) < band)
    shapes = {"pressure": cycle_shapes(t, ps, tc)}
    for name, (ts, y) in trace.items():
        if name == "pressure":
            continue
        ts, y = np.asarray(ts, float), np.asarray(y, float)
        ys = y if name == "encoder_counts" else _smooth(ts, y, SMOOTH_PEAK)
        idx = _per_cycle(ts, ys, tc)
        if sum(k is not None for k in idx) < 2:
            continue
        hi_c = np.array([ys[k].max() if k is not None else np.nan for k in idx])
        lo_c = np.array([ys[k].min() if k is not None else np.nan for k in idx])
        feats[f"{name}_max"], feats[f"{name}_min"] = hi_c, lo_c
        whole[f"{name}_p2p"] = float(np.ptp(ys))
        shapes[name] = cycle_shapes(ts, ys, tc)
        if name == "axis_rate":      # at rest: below 10 % of the typical peak rate
            peak = max(abs(float(np.nanmedian(hi_c))), abs(float(np.nanmedian(lo_c))), 1e-12)
            feats["dwell"] = np.array([np.mean(np.abs(ys[k]) < 0.1 * peak) if k is not None
                                       else np.nan for k in idx])
    return whole, feats, shapes


def _put(out, name, per_cycle):
    v = np.asarray(per_cycle, float)
    v = v[np.isfinite(v)]
    out[name] = float(np.mean(v)) if len(v) else math.nan
    out[name + "_se"] = float(np.std(v, ddof=1) / math.sqrt(len(v))) if len(v) > 1 else 0.0


def aggregate(whole, feats, shapes, cycles=None):
    """The signature of the cycles `cycles` (indices, repeats allowed; default all): each
    feature's mean and standard error, the period's spread (the cycle's irregularity: valve
    hysteresis makes it large) with its own standard error, and each signal's mean cycle."""
    k = np.arange(whole["cycles"]) if cycles is None else np.asarray(cycles)
    out = dict(whole)
    for name, v in feats.items():
        _put(out, name, v[k])
    per = feats["period"][k]
    if len(per) > 1:
        sd = float(np.std(per, ddof=1))
        out["period_spread"], out["period_spread_se"] = sd, sd / math.sqrt(2 * (len(per) - 1))
    for name, s in shapes.items():
        out[f"{name}_wave"] = np.mean(s[k], axis=0)
    return out


def signature(trace):
    """{feature: value, feature_se: its standard error, <signal>_wave: mean cycle, ...,
    "cycle_data": what `replicate` resamples}."""
    whole, feats, shapes = cycle_features(trace)
    out = aggregate(whole, feats, shapes)
    out["cycle_data"] = (whole, feats, shapes)
    return out


def replicate(measured, rng):
    """A cycle-bootstrap replicate of a signature: its cycles drawn with replacement, the
    features averaged again; the standard errors stay the original's (the residuals' weights
    do not move with the replicate)."""
    whole, feats, shapes = measured["cycle_data"]
    rep = aggregate(whole, feats, shapes, rng.integers(0, whole["cycles"], whole["cycles"]))
    for k in measured:
        if k.endswith("_se"):
            rep[k] = measured[k]
    return rep


# residual floors: how far the signature of one parameter set moves from one window of the
# cycle to another (the cycle is not strictly periodic: 1-count encoder, DAC steps, 5 ms
# friction sampling): measured 0.6 % on the period, 5..10 psi (~1 %) on the plateaus
FLOOR = {"period": 0.0075, "peak": 0.015, "dwell": 0.015, "wave": 0.04}
WAVE_WEIGHT = 4            # the waveform weighs like this many scalar features


def feature_signal(name):
    """The signal a feature is measured on (the period and its spread: the pressure's)."""
    if name.startswith("period"):
        return "pressure"
    if name == "dwell":
        return "axis_rate"
    return next(n for n in SIGNALS if name.startswith(n))


def _floor(name, measured):
    if name.startswith("period"):
        return FLOOR["period"] * measured["period"]
    if "dwell" in name:
        return FLOOR["dwell"]
    return FLOOR["peak"] * max(measured.get(f"{feature_signal(name)}_p2p", 0.0), 1e-12)


def residual_names(model, measured):
    """The scalar features both signatures have, in a fixed order."""
    names = [k[:-3] for k in measured if k.endswith("_se")]
    return [k for k in names if k in model and math.isfinite(measured[k])]


def keyed_residuals(model, measured):
    """[(signal, row key, weighted residual)]: residuals() in order, each row named."""
    rows = []
    for k in residual_names(model, measured):
        s = math.sqrt(measured[k + "_se"] ** 2 + model[k + "_se"] ** 2 + _floor(k, measured) ** 2)
        rows.append((feature_signal(k), k, (model[k] - measured[k]) / s))
    for name in SIGNALS:
        key = f"{name}_wave"
        if key not in measured or key not in model:
            continue
        s = max(FLOOR["wave"] * measured[f"{name}_p2p"], 1e-12)
        d = (np.asarray(model[key]) - np.asarray(measured[key])) / s
        rows += [(name, f"{key}[{j}]", float(x))
                 for j, x in enumerate(d * math.sqrt(WAVE_WEIGHT / PHASES))]
    return rows


def residuals(model, measured):
    """Weighted residual vector between two signatures (dimensionless; ~N(0, 1) per feature
    when the model fits): each scalar feature's difference over sqrt(se_measured^2 +
    se_model^2 + floor^2); each signal's mean-cycle points over the same for the waveform
    (floor: 4 % of the measured peak-to-peak), weighted so the waveform counts like
    WAVE_WEIGHT features."""
    return np.array([x for _, _, x in keyed_residuals(model, measured)])


def waveform_distance(model, measured, name="pressure"):
    """RMS difference of the phase-aligned mean cycles [the signal's unit]."""
    a, b = np.asarray(model[f"{name}_wave"]), np.asarray(measured[f"{name}_wave"])
    return float(np.sqrt(np.mean((a - b) ** 2)))
