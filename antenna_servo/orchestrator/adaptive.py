"""Error-controlled communication step: the master picks each step of the continuous blocks
from a local error estimate, and redoes a step that misses its tolerance.

Time stays on integer ticks (a quarter of the negotiated base step); every step is a power of
two of ticks and never crosses a sample instant of the sampled blocks or a recorded row,
so the controller keeps its own grid exactly.

Error estimate (units of each controlled connection's destination input).  A block took the
constant value w over its step [t_k, t_k + h]; the input it should have had averages, to
second order, (u_k + u_{k+1}) / 2 over that step, and u_{k+1} is read right after the step.
The estimate is e = |(u_k + u_{k+1}) / 2 - w|: |u_{k+1} - u_k| / 2 for a zero-order hold
(O(h)), the second difference / 4 for a first-order hold (O(h^2)).  A step is accepted when
e <= tolerance on every controlled connection; otherwise every FMU that stepped is set back to
its state saved before the step (fmi2SetFMUstate), the master's buffers, hold history and
coupling monitor are restored, and the step is redone shorter.  The next step is
h * min(2, max(0.2, 0.9 (tol / e)^(1/p))), p = 1 for zoh, 2 for foh.

Cost: each step saves the state of every FMU that steps (fmi2GetFMUstate, about half a
doStep for these FMUs), on top of the doStep calls.
"""
import ctypes
import math
from dataclasses import dataclass, field

from .observers import RowList


@dataclass
class StepStats:
    """What the step control did over a run (steps in s)."""
    taken: int = 0
    rejected: int = 0
    smallest: float = math.inf
    largest: float = 0.0
    fmu_steps: int = 0               # doStep calls, rejected ones included
    tolerances: dict = field(default_factory=dict)   # connection label -> tolerance (its unit)

    def describe(self):
        return (f"error-controlled step: {self.taken} steps taken, {self.rejected} rejected, "
                f"smallest {self.smallest * 1e3:.4g} ms, largest {self.largest * 1e3:.4g} ms, "
                f"{self.fmu_steps} FMU steps")


def _pow2(m):
    """The largest power of two <= m (ticks): few distinct step lengths, so the FMUs' cached
    exact discretizations (one per step length) are reused."""
    return 1 << (int(m).bit_length() - 1)


class StepController:
    """Runs an Engine (built on the tick plan) with a variable step for `variable` components."""

    def __init__(self, engine, recording, variable, tolerances, frame, boundary, min_ticks=1,
                 max_ticks=None, first_ticks=4):
        """
        engine: algorithm.Engine on a plan whose base step is the tick.
        recording: the engine's observers.Recording (its rows are held until a step is accepted).
        variable: names of the components stepped at the variable step (the continuous ones).
        tolerances: {link index: tolerance in the link destination's unit}.
        frame: ticks between sample instants of the other components (they step then).
        boundary: ticks; no step crosses a multiple of it (sample instants, recorded rows).
        """
        self.e = engine
        self.recording = recording
        self.variable = [c for c in engine.names if c in set(variable)]
        self.frame, self.boundary = int(frame), int(boundary)
        self.min_ticks, self.max_ticks = int(min_ticks), int(max_ticks or boundary)
        self.first = int(first_ticks)
        #: observe(event, tick, component names): 'saved' before a step, 'restored' after a
        #: rejected one was undone (inspection and tests)
        self.observe = None
        self.afull, self.apart = engine.compile_adaptive(self.variable, recording.point_code("rec"))
        self.checks = []
        order = 2
        for l in engine.links:
            if l.index in tolerances:
                buf = engine.O[l.src]
                self.checks.append((l.index, buf, engine.out_vars[l.src].index(l.src_var),
                                    float(l.factor), float(l.offset), l.hold,
                                    1.0 / float(tolerances[l.index])))
                order = min(order, l.hold)
        self.p = 1 + min(order, 1)
        self.stats = StepStats(tolerances={l.label: tolerances[l.index] for l in engine.links
                                           if l.index in tolerances})

    def ratio(self):
        """Largest estimated error / tolerance over the controlled connections."""
        used, prev = self.e.used, self.e.hist[0]
        worst = 0.0
        for li, buf, j, f, o, hold, inv in self.checks:
            v1 = buf[j] * f + o
            v0 = prev[li] if hold else used[li]
            r = abs(0.5 * (v0 + v1) - used[li]) * inv
            if not r <= worst:
                worst = r if r == r else math.inf
        return worst

    def run(self):
        e = self.e
        num, den = e.plan.base.numerator, e.plan.base.denominator
        insts_all = [(e.idx[c], e.instances[c].raw) for c in e.names]
        insts_var = [(e.idx[c], e.instances[c].raw) for c in self.variable]
        fail = e._fail
        # a row at a communication point is delivered only once its step is accepted
        pending = RowList()
        deliver = self.recording.sinks
        self.recording.sinks = [pending]
        k, m, m_prev = 0, self.first, self.first
        st = self.stats
        try:
            while k < e.n_ticks:
                full = k % self.frame == 0
                if full and e.poll is not None:      # a stop request (timeout) between frames
                    e.poll(e.start + (k * num) / den)
                fn, insts = (self.afull, insts_all) if full else (self.apart, insts_var)
                room = min(e.n_ticks, (k // self.boundary + 1) * self.boundary) - k
                m = _pow2(max(1, min(m, room, self.max_ticks)))
                rec = k % self.recording.every == 0
                states = []
                for n, raw in insts:
                    state = ctypes.c_void_p()
                    if raw.get_state(raw.c, ctypes.byref(state)) > 1:
                        fail(n, "fmi2GetFMUstate", 3, (k * num) / den)
                    states.append(state)
                saved = e.save_inputs()
                if self.observe:
                    self.observe("saved", k, [e.names[n] for n, _ in insts])
                while True:
                    pending.rows.clear()
                    fn(k, ctypes.c_double((m * num) / den), m / (2.0 * m_prev), rec)
                    st.fmu_steps += len(insts)
                    r = self.ratio()
                    if r <= 1.0 or m <= self.min_ticks:
                        break
                    for (n, raw), state in zip(insts, states):   # back to where every FMU was
                        if raw.set_state(raw.c, state) > 1:
                            fail(n, "fmi2SetFMUstate", 3, (k * num) / den)
                    if self.observe:
                        self.observe("restored", k, [e.names[n] for n, _ in insts])
                    e.load_inputs(saved)
                    st.rejected += 1
                    m = _pow2(max(self.min_ticks, min(m - 1, int(m * max(0.2, 0.9 * r ** (-1.0 / self.p))))))
                for (n, raw), state in zip(insts, states):
                    raw.free_state(raw.c, ctypes.byref(state))
                for row in pending.rows:
                    for sink in deliver:
                        sink.row(*row)
                pending.rows.clear()
                h = (m * num) / den
                st.taken += 1
                st.smallest = min(st.smallest, h)
                st.largest = max(st.largest, h)
                k += m
                m_prev = m
                grow = 2.0 if r == 0 else min(2.0, max(0.2, 0.9 * r ** (-1.0 / self.p)))
                m = max(self.min_ticks, int(m * grow))
            self.recording.sinks = deliver
            e._final(k)
        finally:
            self.recording.sinks = deliver
        return st
