"""A PNG figure of a run: one panel per recorded system output, in its recorded unit.

The master's generic figure; a domain layer may draw its own instead (reports.py; the antenna
servo's Fig. 9 is antenna_servo.servo.figure).
"""
from .outputs import replace_with


def save(fig, path):
    """Write `fig` as a PNG at `path` (atomically) and close it."""
    import matplotlib.pyplot as plt
    from pathlib import Path
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    replace_with(path, lambda f: fig.savefig(f, dpi=120, format="png"), "--plot")
    plt.close(fig)
    return path


def panels(names, title=None):
    """(figure, [axes]) of len(names) stacked panels sharing the time axis, each lettered."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(len(names), 1, sharex=True, figsize=(8, 1.9 * len(names) + 0.6))
    axes = [axes] if len(names) == 1 else list(axes)
    for i, ax in enumerate(axes):
        ax.text(0.005, 0.92, f"({chr(ord('a') + i)})", transform=ax.transAxes, fontsize=9, va="top")
        ax.grid(True, lw=0.3)
        ax.tick_params(labelsize=7)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(title or "Co-simulated response", fontsize=10)
    return fig, axes


def figure(result, path, signals=None, title=None):
    """Write a stacked-panel PNG of `signals` (default: every system output) to `path`."""
    names = list(signals or result.aliases or result.columns)
    if not names:
        return None
    fig, axes = panels(names, title)
    for ax, name in zip(axes, names):
        ax.plot(result.time, result[name], lw=0.8)
        unit = result.units.get(name) or ""
        ax.set_ylabel(f"{name.replace('_', ' ')}\n[{unit}]", fontsize=8)
    fig.tight_layout()
    return save(fig, path)
