"""Hill's Fig. 9 from a run: the limit-cycle panels in the paper's units.

Panels (Hill 1988, Fig. 9): (a) differential pressure [psi] with the motor's break-away level
(static friction as a pressure, +-420 psi in Table 1), (b) axis rate [deg/s] (the bullgear
rate, motor rate / gear ratio: docs/model.md), (c) valve current
[mA], (d) rate command [deg/s], (e) encoder angle [deg] with the position command drawn over it,
and (f) the encoder as the controller reads it [count], with the command in counts.  Angles and
rates are shown in deg and deg/s (the paper's units); a panel whose signal was not recorded is
left out.  `draw` returns the matplotlib figure (tests read back what is drawn); `figure_9`
writes it as a PNG.
"""
import math

from antenna_servo.orchestrator.plot import panels, save

#: recorded unit -> (unit shown, factor)
DISPLAY = {"rad": ("deg", 180.0 / math.pi), "rad/s": ("deg/s", 180.0 / math.pi)}

#: (system output or variable, label) of panels (a)-(e)
SIGNALS = (("pressure", "pressure"), ("axis_rate", "axis rate"), ("valve_current", "valve current"),
           ("rate_command", "rate command"), ("encoder_angle", "encoder angle"))
COMMAND = "position_command"
COUNTS = "encoder_counts"


def display(values, unit):
    """(values, unit) converted to the unit the figure shows."""
    if unit in DISPLAY:
        name, f = DISPLAY[unit]
        return values * f, name
    return values, unit or ""


def column(result, name):
    """The recorded name of `name`: a system output, else the one column 'comp.name', else None."""
    if name in result.aliases:
        return name
    hits = [c for c in result.columns if c.endswith("." + name)]
    return hits[0] if len(hits) == 1 else None


def draw(result, title=None, breakaway_psi=None, count_angle=None):
    """The Fig. 9 matplotlib figure of `result`, or None if it recorded none of the signals.

    breakaway_psi: the break-away (static friction) pressure [psi] marked at +-its value on
    panel (a); count_angle: one encoder count [rad], to draw the command in counts on (f)."""
    rows = [(col, label) for name, label in SIGNALS if (col := column(result, name))]
    counts = column(result, COUNTS)
    command = column(result, COMMAND)
    if not rows and counts is None:
        return None
    fig, axes = panels([r[0] for r in rows] + ([counts] if counts else []), title)
    for ax, (col, label) in zip(axes, rows):
        y, unit = display(result[col], result.units.get(col))
        ax.plot(result.time, y, lw=0.8, label=label)
        ax.set_ylabel(f"{label}\n[{unit}]", fontsize=8)
        if col == column(result, "pressure") and breakaway_psi and unit == "psi":
            for level in (breakaway_psi, -breakaway_psi):
                ax.axhline(level, color="tab:red", lw=0.7, ls="--",
                           label=f"break-away \u00b1{breakaway_psi:.0f} psi" if level > 0 else None)
            ax.legend(fontsize=6, loc="lower right")
        if col == column(result, "encoder_angle") and command is not None:
            c, _ = display(result[command], result.units.get(command))
            ax.plot(result.time, c, lw=0.8, color="tab:orange", ls="--", label="position command")
            ax.legend(fontsize=6, loc="lower right")
    if counts:
        ax = axes[-1]
        ax.step(result.time, result[counts], where="post", lw=0.8, label="encoder (as read)")
        if command is not None and count_angle:
            ax.plot(result.time, result[command] / count_angle, lw=0.8, color="tab:orange",
                    ls="--", label="position command")
        ax.set_ylabel("encoder\n[count]", fontsize=8)
        ax.legend(fontsize=6, loc="lower right")
    fig.tight_layout()
    return fig


def figure_9(result, path, title=None, breakaway_psi=None, count_angle=None):
    """Write the Fig. 9 PNG of `result` to `path` (None if it recorded none of the signals)."""
    fig = draw(result, title, breakaway_psi, count_angle)
    return None if fig is None else save(fig, path)
