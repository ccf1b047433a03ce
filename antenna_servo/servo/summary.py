"""The limit-cycle lines of a run summary: the oscillation of Hill's Fig. 9 signals.

Peak-to-peak of pressure [psi], axis rate [deg/s] (Fig. 9(b): the bullgear rate, motor rate /
gear ratio; docs/model.md), encoder rate [deg/s] (the structure's rate at the encoder, named
apart from it), valve current [mA] and encoder counts [count] over the last half of the run, and the period of the pressure (mean spacing of its
upward crossings of the mean; orchestrator.limit_cycle.oscillation).  Angles and rates in deg
(the paper's units).
"""
from antenna_servo.orchestrator.limit_cycle import oscillation

from .figure import DISPLAY, column

#: (label, system output or variable) in the order shown; the first is the period's reference
SIGNALS = (("pressure", "pressure"), ("axis rate", "axis_rate"), ("encoder rate", "encoder_rate"),
           ("valve current", "valve_current"), ("encoder counts", "encoder_counts"))


def limit_cycle_summary(result, signals):
    """Lines describing the oscillation of `signals` [(label, column or system output, unit)]."""
    lines = []
    ref_name = signals[0][1] if signals else None
    ref = result[ref_name] if ref_name else None
    any_sustained = False
    rows = []
    for label, name, unit in signals:
        try:
            y = result[name]
        except KeyError:
            continue
        osc = oscillation(result.time, y, ref)
        any_sustained |= osc["sustained"]
        rows.append((label, name, unit, osc))
    period = oscillation(result.time, ref)["period"] if ref is not None else None
    for label, name, unit, osc in rows:
        lines.append(f"  {label:<16} peak-to-peak {osc['peak_to_peak']:.6g} {unit}")
    if any_sustained and period:
        lines.append(f"  period (mean crossings of {signals[0][0]}): {period:.4g} s "
                     f"({1 / period:.4g} Hz)")
    else:
        lines.append("  no sustained oscillation (the response decays over the last half)")
    return lines, any_sustained, period


class _Shown:
    """A result whose angles and rates read in deg (the paper's units)."""

    def __init__(self, result):
        self.r, self.time = result, result.time

    def __getitem__(self, name):
        u = self.r.units.get(name)
        return self.r[name] * (DISPLAY[u][1] if u in DISPLAY else 1.0)


def lines(result):
    """The summary's limit-cycle lines for `result` ([] if it recorded none of SIGNALS)."""
    signals = []
    for label, name in SIGNALS:
        col = column(result, name)
        if col is not None:
            u = result.units.get(col) or ""
            signals.append((label, col, DISPLAY[u][0] if u in DISPLAY else u))
    if not signals:
        return []
    t0, t1 = result.start_time, result.time[-1] if len(result.time) else result.stop_time
    out = [f"limit cycle over the last half ({(t0 + t1) / 2:g}-{t1:g} s):"]
    return out + limit_cycle_summary(_Shown(result), signals)[0]
