"""Measurements on recorded trajectories (dicts of arrays as reference_model.RECORDED)."""
import math

import numpy as np

from antenna_servo.orchestrator import limit_cycle as lc

from .cases import COUNT_DEG


def limit_cycle(r, start=15.0):
    """Amplitudes and period of a sustained oscillation after `start` [s].

    Period [s]: mean spacing of the upward crossings of the differential pressure's mean
    (orchestrator/limit_cycle.py, the project's one definition); cycles: the full cycles between them.
    Amplitudes: max and min of pressure [psi], axis rate [deg/s], valve current [mA],
    encoder counts (relative to the final command) and their half peak-to-peak.
    """
    t = r["time"]
    sel = t >= start
    p = r["pressure"][sel]
    ts = t[sel]
    tc = lc.crossings(ts, p)
    period = lc.period(ts, p)
    target = round(math.degrees(r["position_command"][-1]) / COUNT_DEG)
    out = {"period": period, "cycles": max(len(tc) - 1, 0),
           "period_spread": float(np.std(np.diff(tc))) if len(tc) > 2 else math.nan}
    for name, key, scale in (("pressure", "pressure", 1.0), ("axis_rate", "axis_rate", 1.0),
                             ("valve_current", "valve_current", 1.0),
                             ("counts", "encoder_counts", 1.0)):
        x = r[key][sel] * scale
        if name == "counts":
            x = x - target
        out[name + "_max"] = float(x.max())
        out[name + "_min"] = float(x.min())
        out[name + "_amplitude"] = float((x.max() - x.min()) / 2)
    return out


def step(r, step_deg, band=0.02, start=0.0):
    """Overshoot [%], settling [s] of the encoder angle to a step of step_deg [deg].

    Settling: time after which |theta_E - step| stays within band*step (continuous encoder angle).
    """
    t = r["time"] - start
    y = np.degrees(r["encoder_angle"])
    keep = t >= 0
    t, y = t[keep], y[keep]
    overshoot = max(0.0, (y.max() - step_deg) / step_deg * 100.0)
    outside = np.where(np.abs(y - step_deg) > band * abs(step_deg))[0]
    settle = 0.0 if len(outside) == 0 else (float(t[outside[-1] + 1]) if outside[-1] + 1 < len(t)
                                            else math.inf)
    return {"overshoot_pct": overshoot, "settling_time": settle}


def tracking(r, start):
    """Tracking error R - theta_E [deg] after `start` [s]: max |e| and mean e."""
    sel = r["time"] >= start
    e = np.degrees(r["position_command"][sel] - r["encoder_angle"][sel])
    return {"max_abs_error_deg": float(np.abs(e).max()), "mean_error_deg": float(e.mean())}
