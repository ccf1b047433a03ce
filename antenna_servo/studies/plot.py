"""The summary plot of a study: one figure against one or two varied parameters.

One parameter: the figure's value per run against it (ok runs as dots, the mean
over the other varied parameters as a line, failed runs as red crosses on the
axis).  Two parameters: a colour map over a grid, or a scatter coloured by the
figure for Monte Carlo samples.  Axis labels carry the units.
"""
import math

import numpy as np


def summary_plot(rows, figure, x, y=None, path="summary.png", units=None, title=None):
    """Write the summary plot of `figure` against parameter `x` (and `y`) to `path`.

    rows: the study's rows (dicts); units: {column: unit text}.
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    units = units or {}

    def label(c):
        u = units.get(c)
        return f"{c} [{u}]" if u else c

    ok = [r for r in rows if r.get("status") == "ok" and r.get(figure) is not None
          and not (isinstance(r.get(figure), float) and math.isnan(r[figure]))]
    bad = [r for r in rows if r.get("status") != "ok"]
    fig, ax = plt.subplots(figsize=(7, 4.5), constrained_layout=True)
    if y is None:
        xs = np.array([float(r[x]) for r in ok])
        vs = np.array([float(r[figure]) for r in ok])
        ax.plot(xs, vs, "o", ms=4, alpha=0.5, label="runs")
        if len(xs):
            ux = np.unique(xs)
            if len(ux) < len(xs) or len(ux) <= 50:
                means = [vs[xs == u].mean() for u in ux]
                ax.plot(ux, means, "-", lw=1.5, label="mean")
        if bad:
            ax.plot([float(r[x]) for r in bad], [np.nanmin(vs) if len(vs) else 0.0] * len(bad),
                    "rx", ms=8, label="failed")
        ax.set_xlabel(label(x))
        ax.set_ylabel(label(figure))
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    else:
        xs = np.array([float(r[x]) for r in ok])
        ys = np.array([float(r[y]) for r in ok])
        vs = np.array([float(r[figure]) for r in ok])
        ux, uy = np.unique(xs), np.unique(ys)
        if len(ux) * len(uy) <= len(xs) and len(ux) > 1 and len(uy) > 1:   # a grid
            grid = np.full((len(uy), len(ux)), np.nan)
            for i, yv in enumerate(uy):
                for j, xv in enumerate(ux):
                    sel = (xs == xv) & (ys == yv)
                    if sel.any():
                        grid[i, j] = vs[sel].mean()
            mesh = ax.pcolormesh(_edges(ux), _edges(uy), grid, shading="flat")
            fig.colorbar(mesh, ax=ax, label=label(figure))
        else:
            sc = ax.scatter(xs, ys, c=vs, s=18)
            fig.colorbar(sc, ax=ax, label=label(figure))
        if bad:
            ax.plot([float(r[x]) for r in bad], [float(r[y]) for r in bad], "rx", ms=8,
                    label="failed")
            ax.legend(loc="best", fontsize=8)
        ax.set_xlabel(label(x))
        ax.set_ylabel(label(y))
    ax.set_title(title or f"{figure}: {len(ok)} runs" + (f", {len(bad)} failed" if bad else ""),
                 fontsize=10)
    from ..orchestrator.outputs import replace_with
    try:
        replace_with(path, lambda f: fig.savefig(f, dpi=110, format="png"), "study output")
    finally:
        plt.close(fig)
    return path


def _edges(u):
    u = np.asarray(u, float)
    if len(u) == 1:
        return np.array([u[0] - 0.5, u[0] + 0.5])
    mid = (u[:-1] + u[1:]) / 2
    return np.concatenate([[u[0] - (mid[0] - u[0])], mid, [u[-1] + (u[-1] - mid[-1])]])
