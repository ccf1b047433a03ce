"""A PNG figure of the system outputs, one panel each, mirroring Hill's Fig. 9.

For the antenna servo the system outputs are (a) differential pressure,
(b) axis rate, (c) valve current, (d) rate command, (e) encoder angle over
the run.  Angles are shown in deg and rates in deg/s (as in the paper);
other units as recorded.
"""
import math

from .outputs import replace_with

DISPLAY = {"rad": ("deg", 180.0 / math.pi), "rad/s": ("deg/s", 180.0 / math.pi)}


def display(values, unit):
    """(values, unit) converted to the unit the figure shows."""
    if unit in DISPLAY:
        name, f = DISPLAY[unit]
        return values * f, name
    return values, unit or ""


def figure_9(result, path, signals=None, title=None):
    """Write a stacked-panel PNG of `signals` (default: every system output) to `path`."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from pathlib import Path
    names = list(signals or result.aliases or result.columns)
    if not names:
        return None
    fig, axes = plt.subplots(len(names), 1, sharex=True, figsize=(8, 1.9 * len(names) + 0.6))
    axes = [axes] if len(names) == 1 else list(axes)
    for i, (ax, name) in enumerate(zip(axes, names)):
        y, unit = display(result[name], result.units.get(name))
        ax.plot(result.time, y, lw=0.8)
        ax.set_ylabel(f"{name.replace('_', ' ')}\n[{unit}]", fontsize=8)
        ax.text(0.005, 0.92, f"({chr(ord('a') + i)})", transform=ax.transAxes, fontsize=9, va="top")
        ax.grid(True, lw=0.3)
        ax.tick_params(labelsize=7)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(title or "Co-simulated response", fontsize=10)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    replace_with(path, lambda tmp: fig.savefig(tmp, dpi=120, format="png"))
    plt.close(fig)
    return path
