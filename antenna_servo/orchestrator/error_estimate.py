"""The master's own estimate of its coupling error, made on every run that can afford it.

A co-simulation can be wrong by a factor and say nothing: a stiff bidirectional coupling
(effort one way, flow the other) under Gauss-Seidel or Jacobi at a step its dynamics do not
resolve gives a smooth, plausible, unconverged trajectory.  The coupling monitor's per-step
defect does not show it (each step's change can be small while the error accumulates), so the
estimate is the one that does: step doubling over a window at the start of the run.

  - The run's first `window` s are run as usual, at the plan's steps (these are the run's
    own rows: nothing is run twice at the plan's steps).
  - The FMUs' state at the window's end is saved, the state at the start restored, and the
    window run again at half every continuous step (sample periods kept: steps.halve), into
    rows of its own.  Then the saved state, buffers, holds' history and observers' state are
    put back and the run goes on: its results are bit-identical with and without the estimate.
  - Each connection's estimated error is C |u(h) - u(h/2)|, the largest over the window's
    rows, with C = 2^p / (2^p - 1) for a coupling of order p (1 with a zero-order hold on
    it, 2 with foh or soh): Richardson's estimate of the error of the h run.  Relative to the
    signal's range over the window, above `tolerance` it is one warning naming the connection.

Cost: the half-step window, twice the window's FMU calls, plus two state saves per FMU.  The
default window is a fortieth of the run, at most 1 s, so the estimate costs about 5 % of a run.
A run whose FMUs cannot save their state gets no estimate (a note says so).  The default
tolerance, 5 %, is above what the servo's default runs show (3.7 % at most, on valve.flow just
after a DAC step: docs/orchestrator.md) and below what an unresolved coupling shows.
"""
import dataclasses

import numpy as np

from ..fmi import steps
from .observers import CouplingMonitor, Recording, RowList

#: the relative error (of the signal's range over the window) above which a connection warns
DEFAULT_TOLERANCE = 0.05
#: the window: this fraction of the run, at most WINDOW_MAX s, at least one schedule period
WINDOW_FRACTION, WINDOW_MAX = 1 / 40, 1.0


@dataclasses.dataclass
class Estimate:
    """What the estimate found (Result.error_estimate)."""
    window: float                    # s
    step: float                      # the run's base step, s
    half_step: float
    order: int                       # 1 or 2
    tolerance: float
    links: dict                      # label -> (error in the destination's unit, relative, unit)
    columns: dict = dataclasses.field(default_factory=dict)   # column -> (error, range)

    def step_check(self):
        """The --check-step report: {"window", "step", "half_step", "error": {column: error},
        "range": {column: its range over the window}}."""
        return {"window": self.window, "step": self.step, "half_step": self.half_step,
                "error": {k: e for k, (e, _) in self.columns.items()},
                "range": {k: r for k, (_, r) in self.columns.items()}}

    def worst(self):
        """(label, error, relative, unit) of the connection with the largest relative error."""
        label, (e, r, u) = max(self.links.items(), key=lambda kv: kv[1][1])
        return label, e, r, u

    def above(self):
        return [(label, e, r, u) for label, (e, r, u) in self.links.items() if r > self.tolerance]

    def as_dict(self):
        return {"window_s": self.window, "step_s": self.step, "half_step_s": self.half_step,
                "order": self.order, "tolerance": self.tolerance,
                "connections": {k: {"error": e, "relative": r, "unit": u}
                                for k, (e, r, u) in self.links.items()}}


def window_ticks(plan, n_ticks, window=None):
    """Ticks of the estimate's window (whole schedule periods, ending before the run does), or
    0 when the run is too short for one.  window: s (None: the default fraction)."""
    L = plan.hyperperiod
    span = float(plan.base) * n_ticks
    w = min(WINDOW_MAX, WINDOW_FRACTION * span) if window is None else window
    n = max(L, int(round(w / float(plan.base))) // L * L)
    n = min(n, (n_ticks - 1) // L * L)
    return n if n > 0 else 0


class ErrorProbe:
    """Step doubling over the run's first window (module docstring).  `recording` is the
    observer the main engine carries (the window's rows at the plan's steps)."""

    def __init__(self, system, plan, links, classes, every, n_window, tolerance, columns=()):
        """columns: recorded columns to estimate too (--check-step reports them)."""
        self.system, self.plan, self.n_window, self.every = system, plan, n_window, every
        self.tolerance = tolerance
        # the connections the estimate judges: Real, between two approximating blocks
        self.checked = [l for l, (_, _, checked) in zip((l for l in links if l.type == "Real"),
                                                        classes) if checked and l.src is not None]
        self.units = {l.label: u for l, (_, u, _) in zip(
            (l for l in links if l.type == "Real"), classes)}
        self.columns = list(dict.fromkeys([f"{l.src}.{l.src_var}" for l in self.checked]
                                          + list(columns)))
        # the coupling's order: 1 with a zero-order hold anywhere on it (or nothing to judge)
        self.order = 1 if not self.checked or any(l.hold == 0 for l in self.checked) else 2
        self.rows_h = RowList()
        self.recording = Recording(self.columns, every, [self.rows_h], name="record_estimate")
        self.classes = classes

    def run(self, engine, stimuli_half):
        """The whole run with the estimate: window, half-step window, the rest. Returns the
        Estimate."""
        states0 = {c: inst.get_state() for c, inst in engine.instances.items()}
        bufs0 = ({c: list(engine.O[c]) for c in engine.names},
                 {c: list(engine.I[c]) for c in engine.names})
        engine.run(0, self.n_window)
        self.recording.sinks = []                 # the rest of the run is not the estimate's
        states1 = {c: inst.get_state() for c, inst in engine.instances.items()}
        saved1 = engine.save_inputs()
        half = steps.halve(self.plan)
        rows_half = RowList()
        try:
            for c, inst in engine.instances.items():
                inst.set_state(states0[c])
            from .algorithm import Engine
            eng2 = Engine(engine.instances, dataclasses.replace(
                engine.config, plan=half, n_ticks=2 * self.n_window, stimuli=stimuli_half),
                [Recording(self.columns, 2 * self.every, [rows_half]), CouplingMonitor(self.classes)])
            eng2.load_buffers(*bufs0)
            eng2.run(0, 2 * self.n_window)
        finally:
            for c, inst in engine.instances.items():
                inst.set_state(states1[c])
                inst.free_state(states0[c])
                inst.free_state(states1[c])
            engine.load_inputs(saved1)
        estimate = self._estimate(rows_half, half)
        engine.run(self.n_window)
        return estimate

    def _estimate(self, rows_half, half):
        a = np.array([r for _, _, r in self.rows_h.rows], dtype=float)
        b = np.array([r for _, _, r in rows_half.rows], dtype=float)
        m = min(len(a), len(b))
        c = 2 ** self.order / (2 ** self.order - 1)
        links, columns = {}, {}
        if m:
            diff = c * np.abs(a[:m] - b[:m]).max(axis=0)
            span = np.ptp(b[:m], axis=0)
            col = {name: i for i, name in enumerate(self.columns)}
            columns = {name: (float(diff[i]), float(span[i])) for name, i in col.items()}
            for l in self.checked:
                i = col[f"{l.src}.{l.src_var}"]
                rel = float(diff[i] / span[i]) if span[i] > 0 else 0.0
                links[l.label] = (float(diff[i]), rel, self.units.get(l.label, ""))
        return Estimate(self.n_window * float(self.plan.base), float(self.plan.base),
                        float(half.base), self.order, self.tolerance, links, columns)


def warnings(estimate):
    """One line per connection whose estimated error is above the tolerance."""
    return [f"coupling error estimate of {label}: {e:.3g}{' ' + u if u else ''} ({100 * r:.2g}% of its range over "
            f"the first {estimate.window:g} s, step doubling {estimate.step * 1e3:g} ms against "
            f"{estimate.half_step * 1e3:g} ms), above the tolerance {100 * estimate.tolerance:.2g}%"
            f": the result is not converged at this step"
            for label, e, r, u in estimate.above()]
