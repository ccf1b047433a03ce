"""Compare two or more results: overlays with the difference to the first, per-signal
differences, and the oscillation figures of each run side by side.

Results are the CSVs a run writes (`time [s],comp.var [unit],...`); their JSON sidecars, when
present, label each run (parameter set, swaps, stimuli).  The first file is the baseline: the
others are interpolated onto its time grid over the span they share, and each signal's
difference is reported as the largest and the RMS absolute difference, and relative to the
baseline's peak-to-peak.  By default the signals shown are the system's outputs in their
declared order (pressure, axis rate, valve current, ... as the sidecars name them), then the
other columns that differ most (relative RMS), never a 0/1 flag.
"""
import json
import math
from pathlib import Path

import numpy as np

from antenna_servo.orchestrator.limit_cycle import oscillation

from ..fmi.tables import read_csv_columns
from .errors import StimulusError, UnknownReferenceError
from .outputs import replace_with


class Run:
    """One result file: time, columns {name: values}, units, and a label."""

    def __init__(self, path):
        self.path = Path(path)
        names, units, data = read_csv_columns(self.path)
        self.time = data[:, 0]
        self.columns = {n: data[:, j] for j, n in enumerate(names) if j}
        self.units = {n: u or "" for n, u in zip(names, units)}
        self.label = self.path.stem
        self.system_outputs = []          # columns that carry the system's outputs (sidecar)
        meta = self.path.with_suffix(".json")
        if meta.is_file():
            try:
                m = json.loads(meta.read_text(encoding="utf-8"))
                self.system_outputs = [c for c in (m.get("system_outputs") or {}).values()
                                       if c in self.columns]
                extra = [m.get("parameter_set") or ""]
                extra += [f"{k}={Path(v).name}" for k, v in (m.get("swaps") or {}).items()]
                self.label += " (" + ", ".join(e for e in extra if e) + ")" if any(extra) else ""
            except (OSError, ValueError):
                pass


def _on(base, run, name):
    """run's `name` on the baseline's time grid, NaN outside the span run covers."""
    y = np.interp(base.time, run.time, run.columns[name])
    y[(base.time < run.time[0]) | (base.time > run.time[-1])] = np.nan
    return y


def differences(runs, names):
    """[(signal, run label, max |diff|, rms |diff|, relative rms)] against runs[0]."""
    base = runs[0]
    out = []
    for name in names:
        ref = base.columns[name]
        span = float(np.ptp(ref)) if len(ref) else 0.0
        for r in runs[1:]:
            d = _on(base, r, name) - ref
            d = d[np.isfinite(d)]
            mx = float(np.max(np.abs(d))) if len(d) else math.nan
            rms = float(np.sqrt(np.mean(d * d))) if len(d) else math.nan
            out.append((name, r.label, mx, rms, rms / span if span > 0 else math.nan))
    return out


def choose_signals(runs, signals=None, count=4):
    common = [n for n in runs[0].columns if all(n in r.columns for r in runs[1:])]
    if signals:
        missing = [s for s in signals if s not in common]
        if missing:
            raise UnknownReferenceError(f"--signal {missing[0]}: not a column of every file "
                                        f"(common: {', '.join(common)})")
        return list(signals)
    if not common:
        raise StimulusError("the files have no column in common")
    outputs = [n for n in runs[0].system_outputs if n in common]
    others = [n for n in common if n not in outputs and not _is_flag(runs, n)] or common
    if len(outputs) >= count:
        return outputs[:count]
    rel = {n: max((d[4] for d in differences(runs, [n]) if not math.isnan(d[4])), default=0.0)
           for n in others}
    return list(dict.fromkeys(outputs + sorted(others, key=lambda n: -rel[n])))[:count]


def _is_flag(runs, name):
    """A column that only ever holds 0 and 1 (a Boolean such as motor.stuck)."""
    return all(np.isin(r.columns[name], (0.0, 1.0)).all() for r in runs)


def table(runs, names):
    """Lines: the differences, then each run's oscillation figures side by side."""
    lines = [f"baseline: {runs[0].label} ({runs[0].path})"]
    lines.append(f"  {'signal':<28} {'run':<28} {'max |diff|':>12} {'rms':>12} {'rms/p2p':>9}")
    for name, label, mx, rms, rel in differences(runs, names):
        unit = runs[0].units.get(name, "")
        lines.append(f"  {name:<28} {label[:28]:<28} {mx:>12.4g} {rms:>12.4g} {rel:>9.3g}  {unit}")
    lines.append("oscillation over the last half (peak-to-peak; period from mean crossings):")
    lines.append("  " + f"{'signal':<28}" + "".join(f"{r.label[:24]:>26}" for r in runs))
    for name in names:
        cells = []
        for r in runs:
            o = oscillation(r.time, r.columns[name])
            per = f", {o['period']:.4g} s" if o["period"] else ""
            cells.append(f"{o['peak_to_peak']:.4g}{per}")
        lines.append("  " + f"{name:<28}" + "".join(f"{c:>26}" for c in cells))
    return lines


def figure(runs, names, path, title=None):
    """PNG: per signal, the runs overlaid, and below it each run minus the baseline."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    base = runs[0]
    fig, axes = plt.subplots(2 * len(names), 1, sharex=True,
                             figsize=(8, 2.6 * len(names) + 0.8),
                             gridspec_kw={"height_ratios": [2, 1] * len(names)})
    for i, name in enumerate(names):
        ax, dx = axes[2 * i], axes[2 * i + 1]
        unit = base.units.get(name, "")
        for r in runs:
            ax.plot(r.time, r.columns[name], lw=0.8, label=r.label)
        ax.set_ylabel(f"{name}\n[{unit}]" if unit else name, fontsize=7)
        for r in runs[1:]:
            dx.plot(base.time, _on(base, r, name) - base.columns[name], lw=0.7,
                    label=f"{r.label} - {base.label}")
        dx.set_ylabel(f"difference\n[{unit}]" if unit else "difference", fontsize=7)
        for a in (ax, dx):
            a.grid(True, lw=0.3)
            a.tick_params(labelsize=7)
        if i == 0:
            ax.legend(fontsize=7, loc="upper right")
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(title or "comparison: " + " vs ".join(r.label for r in runs), fontsize=9)
    fig.tight_layout()
    replace_with(path, lambda f: fig.savefig(f, dpi=110, format="png"), "--plot")
    plt.close(fig)
    return Path(path)
