"""Observers of a run: what watches the schedule without being part of the algorithm.

As in libcosim's split of execution, algorithm, observers and manipulators, the master
algorithm (algorithm.Engine) only steps the FMUs and exchanges values; what a run records,
checks, measures or paces is an observer that the execution (execution.py) attaches to the
Engine.  The protocol (every method optional; `Observer` gives no-ops):

* `attach(engine) -> Code | None`: once, when the Engine has made its buffers (engine.O,
  engine.I, engine.out_vars, engine.in_vars, engine.links, engine.instances) and before it
  compiles its schedule.  The returned `Code` holds the fragments the Engine places in its
  generated loop (see Code): the decision of what runs is the observer's, the Engine only
  puts the lines where the fragment's kind says.
* `compiled(engine)`: once, after the Engine compiled its schedule (engine.call_sites).
* `reset(engine)`: the inputs in the buffers are the ones used over the next step (after
  initialization, after a step check, after a restored state).
* `resume(k)`: the schedule is about to run from tick k (engine.run).
* `row(k, t, values)`: a recorded row at tick k, time t (s), values in column order in each
  variable's FMU unit (called by the Recording for its sinks).
* `row_block(k, t, values)`: a block of recorded rows (arrays: ticks, times, one row of values
  each), as a supervised run's rows arrive (default: `row` for each).
* `save() -> state`, `load(state)`: an undone step (adaptive.py) restores the observer.
* `end(result)`: the run is over (also one that failed): contribute to the Result.

Observers here: Recording (samples the rows, hands them to its sinks), RowBuffer (the rows a
Result keeps), CsvRecorder (the CSV), Progress (the progress bar, progress.py), Timing (time
inside FMU calls), Pacing (real time), CouplingMonitor (the 1949 thesis's third test).

The CSV has a header `time [s],<component>.<variable> [<unit>],...` (values in
each variable's FMU unit; no brackets for a variable without one) and is flushed after every row
(every block of rows the compiled loop hands over), so a run
that dies leaves a readable file with everything recorded up to then (as
`<file>.partial` if the process was killed; see outputs.py).
"""
import ctypes
import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..fmi.tables import csv_line
from .errors import NonFiniteError
from .outputs import PartialFile, check_path
from .results import CouplingDefect


@dataclass
class Code:
    """Generated source an observer contributes to the Engine's compiled functions.

    names: {identifier: object} added to the functions' namespace.
    prologue / epilogue: lines that load the observer's state into fast locals at the entry
        of each generated function / store it back in its `finally` (once per call, not per tick).
    exchange: f(li) -> lines placed where link li's new value `v` is given to its
        destination (u<li>: the value used over the last step; t: the time, s).
    before_call / after_call: lines around every FMU call (`s` holds its status after it).
    point: lines at each communication point of the fixed-step loop, after the inputs were
        exchanged and before the steps (k: tick, t: time in s).
    tick: lines at the end of every tick of the fixed-step loop.
    final: lines at the end of the last evaluation at t_end.
    """
    names: dict = field(default_factory=dict)
    prologue: list = field(default_factory=list)
    epilogue: list = field(default_factory=list)
    exchange: object = None
    before_call: list = field(default_factory=list)
    after_call: list = field(default_factory=list)
    point: list = field(default_factory=list)
    tick: list = field(default_factory=list)
    final: list = field(default_factory=list)


class Observer:
    """The protocol (module docstring), every method a no-op.

    native: what the C loop (native_loop.py) does for an observer that contributes code:
    'recording', 'monitor' or 'timing'; None: its code needs the Python loop."""
    native = None

    def attach(self, engine):
        return None

    def compiled(self, engine):
        pass

    def reset(self, engine):
        pass

    def resume(self, k):
        pass

    def row(self, k, t, values):
        pass

    def row_block(self, k, t, values):
        for i in range(len(t)):
            self.row(int(k[i]), float(t[i]), values[i].tolist())

    def save(self):
        return None

    def load(self, state):
        pass

    def end(self, result):
        pass


class Recording(Observer):
    """Samples `columns` ('comp.var') every `every` ticks and at t_end, and hands each row to
    its `sinks` (observers' `row`).  Values come from the Engine's buffers where the variable
    is exchanged anyway, else are read at the row; a non-finite value is an error.  The C
    loop records the rows itself and hands them to the sinks a chunk at a time (row_block)."""
    native = "recording"

    def __init__(self, columns, every, sinks=(), name="record"):
        """name: of its function in the generated loop (two recordings on one engine need
        two names)."""
        self.columns, self.every = list(columns), max(1, int(every))
        self.sinks = list(sinks)
        self.name = name

    def point_code(self, condition=None):
        """The line that records a row, under `condition` (source text of generated names)."""
        call = f"{self.name}(k, t)"
        return [call] if condition is None else [f"if {condition}: {call}"]

    def attach(self, engine):
        self.engine = engine
        outs, ins, vrs = engine.out_vars, engine.in_vars, engine.vrs
        names = engine.names
        self.R, self.RV = {}, {}
        extra = {n: [] for n in names}
        cols = []
        self.typed = []        # (position, component, variable) of non-Real columns
        for col in self.columns:
            comp, var = col.split(".", 1)
            if vrs[comp][var].type != "Real":
                self.typed.append((len(cols), comp, var))
                cols.append((None, 0))
                continue
            if var in outs[comp]:
                cols.append((engine.O[comp], outs[comp].index(var)))
            elif var in ins[comp]:
                cols.append((engine.I[comp], ins[comp].index(var)))
            else:
                extra[comp].append(var)
                cols.append((comp, len(extra[comp]) - 1))
        for n in names:
            self.RV[n] = (ctypes.c_uint * len(extra[n]))(*[vrs[n][v].vr for v in extra[n]])
            self.R[n] = (ctypes.c_double * len(extra[n]))()
        self.cols = [(self.R[c], i) if isinstance(c, str) else ((0.0,), 0) if c is None else
                     (c, i) for c, i in cols]
        self.reads = [n for n in names if extra[n]]
        every = f"{self.name}_every"
        return Code(names={self.name: self.sample, every: self.every},
                    point=self.point_code(f"k % {every} == 0"), final=self.point_code())

    def sample(self, k, t):
        """Read the row at tick k, time t (s) and give it to the sinks (none: nothing to do,
        e.g. the error estimate's recording after its window)."""
        if not self.sinks:
            return
        e = self.engine
        for c in self.reads:
            raw = e.instances[c].raw
            s = raw.get_real(raw.c, self.RV[c], ctypes.c_size_t(len(self.RV[c])), self.R[c])
            if s > 1:
                e._fail(e.idx[c], "fmi2GetReal", s, t)
        row = [a[i] for a, i in self.cols]
        for pos, comp, var in self.typed:
            row[pos] = float(e.instances[comp].get_value(var))
        total = sum(row)
        if total != total or total - total != 0.0:
            for name, v in zip(self.columns, row):
                if not math.isfinite(v):
                    comp, var = name.split(".", 1)
                    raise NonFiniteError(f"{comp} ({e.instances[comp].info.path.name}): output "
                                         f"'{var}' became {v} at or before t={t:.6g} s")
        for sink in self.sinks:
            sink.row(k, t, row)


class RowList(Observer):
    """Rows as a list of (t, values): a step check's or an undone step's rows."""

    def __init__(self):
        self.rows = []

    def row(self, k, t, values):
        self.rows.append((k, t, values))


class CsvRecorder(Observer):
    """Streams rows to a CSV file as they are recorded."""

    def __init__(self, path, columns, units=None):
        self.path = check_path(path, "--csv")
        self._out = PartialFile(self.path, "--csv")
        units = units or {}
        header = ["time [s]"] + [f"{c} [{units[c]}]" if units.get(c) else c for c in columns]
        self._out.write(csv_line(header))
        self.rows = 0

    def write(self, t, row):
        self._out.write(",".join([repr(t), *map(repr, row)]) + "\n")
        self.rows += 1

    def row(self, k, t, values):
        self.write(t, values)

    def row_block(self, k, t, values):
        if len(t):
            self._out.write("".join(",".join(map(repr, line)) + "\n"
                                    for line in np.column_stack((t, values)).tolist()))
            self.rows += len(t)

    def close(self):
        self._out.close()

    def end(self, result):
        self.close()


class RowBuffer(Observer):
    """The recorded rows a Result keeps in memory: all of them, or the last `capacity` (a
    ring).  Storage grows a block of rows at a time, so memory follows what was recorded,
    not what the run might record."""

    BLOCK = 4096

    def __init__(self, n_columns, capacity=None):
        self.n_columns, self.capacity = n_columns, capacity
        self.blocks, self.times = [], []
        self.count = 0

    def append(self, t, row):
        i = self.count if self.capacity is None else self.count % self.capacity
        b, j = divmod(i, self.BLOCK)
        if b == len(self.blocks):
            size = self.BLOCK if self.capacity is None else min(self.BLOCK, self.capacity - b * self.BLOCK)
            self.blocks.append(np.empty((size, self.n_columns)))
            self.times.append(np.empty(size))
        self.blocks[b][j] = row
        self.times[b][j] = t
        self.count += 1

    def row(self, k, t, values):
        self.append(t, values)

    def row_block(self, k, t, values):
        done = 0
        while done < len(t):              # block by block, as append places them
            i = self.count if self.capacity is None else self.count % self.capacity
            b, j = divmod(i, self.BLOCK)
            if b == len(self.blocks):
                self.append(t[done], values[done])
                done += 1
                continue
            n = min(len(t) - done, len(self.times[b]) - j)
            self.blocks[b][j:j + n] = values[done:done + n]
            self.times[b][j:j + n] = t[done:done + n]
            self.count += n
            done += n

    def arrays(self):
        """(time, data) of the kept rows, oldest first."""
        if not self.blocks:
            return np.empty(0), np.empty((0, self.n_columns))
        times, data = np.concatenate(self.times), np.concatenate(self.blocks)
        n = min(self.count, len(times))
        if self.capacity is not None and self.count > self.capacity:
            order = np.arange(self.count - self.capacity, self.count) % self.capacity
            return times[order], data[order]
        return times[:n], data[:n]

    def end(self, result):
        result.time, result.data = self.arrays()


class Progress(Observer):
    """The progress bar (progress.ProgressBar) over simulated time, redrawn at the rows."""

    def __init__(self, bar):
        self.bar = bar

    def row(self, k, t, values):
        self.bar.update(t)

    def row_block(self, k, t, values):
        if len(t):
            self.bar.update(float(t[-1]))

    def end(self, result):
        self.bar.close()


class Timing(Observer):
    """Wall time spent inside FMU calls (s), from the last reset; costs two clock reads per
    call, which count as master time.  Result.fmu_time.  The C loop reads the clock around
    its calls into the same total."""
    native = "timing"

    def __init__(self):
        self.total = (ctypes.c_double * 1)()

    def attach(self, engine):
        return Code(names={"FT": self.total, "clock": time.perf_counter},
                    prologue=["ft = FT[0]"], epilogue=["FT[0] = ft"],
                    before_call=["a0 = clock()"], after_call=["ft += clock() - a0"])

    def reset(self, engine):
        self.total[0] = 0.0

    def end(self, result):
        result.fmu_time = self.total[0]


class Pacing(Observer):
    """Real-time pacing at `factor` x wall clock (1 = real time), checked after every base
    step: sleeps when ahead; a tick more than one base step late is an overrun (counted, with
    the worst lateness in s).  Result.overruns, Result.max_lateness."""

    def __init__(self, factor):
        self.factor = float(factor)
        self.W = [0.0]            # wall clock (perf_counter, s) at simulated tick 0
        self.overruns, self.max_lateness = 0, 0.0

    def attach(self, engine):
        self.base = engine.plan.base
        offset = "" if engine.start == 0.0 else "-T0 + "
        return Code(names={"clock": time.perf_counter, "sleep": time.sleep, "W": self.W,
                           "RT": self.factor, "SLACK": float(self.base) / self.factor,
                           "late": self._late},
                    tick=["w = clock() - W[0]",
                          f"g = {offset}(((k + 1) * NUM) / DEN) / RT",
                          "if w < g: sleep(g - w)",
                          "elif w - g > SLACK: late(w - g)"])

    def resume(self, k):
        self.W[0] = time.perf_counter() - float(k * self.base) / self.factor

    def _late(self, lateness):
        self.overruns += 1
        if lateness > self.max_lateness:
            self.max_lateness = lateness

    def end(self, result):
        result.overruns, result.max_lateness = self.overruns, self.max_lateness
        if self.overruns:
            result.warnings.append(f"real-time pacing: {self.overruns} overruns, worst "
                                   f"{self.max_lateness * 1e3:.3g} ms late")


class CouplingMonitor(Observer):
    """The coupling-error monitor (the 1949 thesis's third test): when an input is renewed,
    |new value - value the component used over its last step| is the defect of that
    connection for that step; the run keeps the largest and the largest |value| (to express
    it relative to the signal), in the destination's unit.  It also stops the run when an
    exchanged value is NaN or infinite (engine's `nan`), in the same comparison.

    classes: per Real link (in the Engine's order) (destination kind, unit, checked): see
    execution.coupling_classes.  Result.coupling; a checked link above the tolerance warns.
    The C loop makes the same comparison on the same accumulators.
    """
    native = "monitor"

    def __init__(self, classes, warn=True):
        """warn: put the connections above the run's tolerance in its warnings."""
        self.classes = list(classes)
        self.warn = warn

    def attach(self, engine):
        self.links = engine.links
        n = len(self.links)
        self.defect, self.peak = (ctypes.c_double * n)(), (ctypes.c_double * n)()
        return Code(names={"MX": self.defect, "PK": self.peak, "INF": math.inf},
                    prologue=[f"m{i} = MX[{i}]; p{i} = PK[{i}]" for i in range(n)],
                    epilogue=[f"MX[{i}] = m{i}; PK[{i}] = p{i}" for i in range(n)],
                    exchange=self._exchange)

    @staticmethod
    def _exchange(li):
        # fast locals: m = largest defect, p = peak |value|; one comparison also catches NaN
        return [f"d = v - u{li}",
                "if d < 0.0: d = -d",
                f"if not d <= m{li}:",
                f"    if d != d or d == INF: nan({li}, t)",
                f"    m{li} = d",
                f"if v > p{li}: p{li} = v",
                f"elif -v > p{li}: p{li} = -v"]

    def reset(self, engine):
        for i in range(len(self.defect)):      # the current input is the first step's value
            self.defect[i] = 0.0
            self.peak[i] = abs(engine.used[i])

    def save(self):
        return list(self.defect), list(self.peak)

    def load(self, state):
        self.defect[:], self.peak[:] = state

    def end(self, result):
        result.coupling = [CouplingDefect(l.label, kind, self.defect[l.index], self.peak[l.index],
                                          unit, checked)
                           for l, (kind, unit, checked) in zip(self.links, self.classes)]
        for c in (result.coupling_warnings() if self.warn else ()):
            result.warnings.append(f"coupling defect of {c.label} reached {c.max_defect:.3g} "
                                   f"{c.unit} ({100 * c.relative:.2g}% of its peak), above the "
                                   f"tolerance {100 * result.coupling_tolerance:.2g}%")
