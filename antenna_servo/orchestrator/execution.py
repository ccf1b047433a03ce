"""Executing a resolved system: one run's life cycle.

`execute(system, RunOptions(...))` takes a System (system.py: links, parameters, units, plan,
holds, stimuli checks) and one options object, and does what a run does, in order: checks the
options against the system, fixes the run length in ticks and the rows kept in memory,
instantiates the FMUs, builds the Engine (algorithm.py) with its observers (observers.py:
recording, CSV, progress, coupling monitor, timing, pacing), initializes, optionally checks
the step by step doubling, runs (fixed steps, or the step controller of adaptive.py),
assembles the Result (results.py) and frees everything, whether the run succeeds or not.
`System.run(**options)` is this with keywords.
"""
import dataclasses
import math
import time
from dataclasses import dataclass

import numpy as np

from ..fmi import steps
from ..fmi.slaves import instantiate as new_slave
from ..fmi.tables import read_csv_columns
from .algorithm import Engine, EngineConfig, Link, SimulationEnded
from .errors import (AlgebraicLoopError, LimitError, MismatchError, OptionError,
                     OrchestratorError, StepError, StimulusError, UnknownReferenceError,
                     UnsupportedError)
from .error_estimate import DEFAULT_TOLERANCE, ErrorProbe, window_ticks
from .error_estimate import warnings as estimate_warnings
from .guard import RunGuard
from .observers import (CouplingMonitor, CsvRecorder, Pacing, Progress, Recording, RowBuffer,
                        Timing)
from .progress import ProgressBar, simulated_time
from .results import Result

ALGORITHMS = ("gauss-seidel", "jacobi")
LOOPS = ("auto", "c", "python")

#: the coupling monitor's default tolerance (a fraction of each signal's peak)
COUPLING_TOLERANCE = 0.2
#: bytes the rows a Result keeps in memory may take, unless a run says otherwise
MAX_MEMORY = 1 << 30
#: base steps a run may take without --timeout (the 40 s AZ case takes 40,000)
MAX_TICKS = 10 ** 8
#: the order of base steps per second of wall time on the servo (for the estimate only)
TICKS_PER_S = 10_000

#: option: (lowest, lowest allowed?, highest); every value must be a number, not NaN
_RANGES = {"output_interval": (0.0, True, steps.MAX_SECONDS), "keep": (0.0, False, steps.MAX_SECONDS),
           "check_step": (0.0, False, steps.MAX_SECONDS), "real_time": (1e-6, True, 1e6),
           "coupling_tolerance": (0.0, True, math.inf), "timeout": (0.0, False, steps.MAX_SECONDS),
           "error_tolerance": (0.0, False, math.inf),
           "max_memory": (0.0, False, math.inf), "fmu_memory": (0.0, False, math.inf)}


@dataclass(frozen=True)
class RunOptions:
    """What one run does (times in s; values in each connector's unit).

    stop_time, start_time: s (default: the SSD's DefaultExperiment, else 0..stop).
    inputs: {system input (or 'comp.input'): stimulus text (see stimuli.py), a
        callable f(t array in s) -> values in the connector's unit, or a list of those}.
    input_file: CSV with a time column and columns named after system inputs.
    step: force the base step (s); uniform: every block at the base step.
    algorithm: 'gauss-seidel' or 'jacobi'.
    output_interval: s between recorded rows (rounded to a multiple of the base step).
    csv: path of a CSV file to stream the rows to.
    record: glob patterns of 'comp.var' to record (default: all Real outputs).
    coupling_tolerance: relative defect above which a connection into a continuous
        block is reported in Result.warnings (None: COUPLING_TOLERANCE, and then only on a
        run without an error estimate: the estimate judges the run's error, the per-step
        defect is local and reaches 23 % of its peak on the servo's converged default).
    check_step: window (s) for a step-doubling check at the start (None: off).
    error_estimate: estimate the coupling error by step doubling over the run's first window
        (error_estimate.py; Result.error_estimate) and warn per connection above
        error_tolerance (relative to the signal's range over the window).  Off with
        check_step, error_control or real-time pacing, and for FMUs that cannot save state.
    real_time: pace the run at `real_time` x wall clock (None: as fast as possible).
    progress: show a progress bar (True: on a terminal only).
    timing: measure the time spent inside FMU calls (Result.fmu_time, s).
    keep: s of the most recent rows to keep in the Result (None: all).  With a bound, memory
        does not grow with the run's length; the CSV, if any, still gets every row.
    timeout: wall-clock limit in s (RunTimeoutError when reached; None: none).
    max_memory: bytes the kept rows may take (default MAX_MEMORY).  A run whose rows would
        not fit keeps the last rows that fit if it writes a CSV, else is refused before it
        starts (LimitError, with the estimate).
    on_hang: called from a timer thread if the run is stuck in one FMU call well past
        `timeout` (see guard.py).
    hold: 'zoh', 'foh' or 'soh' on every continuous-to-continuous connection, or
        {destination 'comp.input' or '*': hold} (see holds.py; the plan allows the step
        the hold keeps accurate); None: holds.DEFAULT (soh) between blocks that declare their
        max_step, zoh elsewhere and with error_control.
    error_control: {destination 'comp.input': tolerance (number in the input's unit, or
        text with a unit)} of continuous-to-continuous connections: the master chooses the
        continuous blocks' step (adaptive.py), from a quarter of the negotiated base step up
        to the output interval, within the sample grid; None: fixed steps.
    observe_steps: with error_control, f(event, tick, {component: Instance}) called with
        'saved' before each step and 'restored' after a rejected step was undone.
    isolate: run the FMUs in a child process under a supervisor (supervisor.py), so that a
        crash, exit(), hang or runaway memory in an FMU call ends the run with a named error
        and the rows so far (it costs some wall time: `make bench`, part isolation); not with
        observe_steps (its callback needs the instances in this process).
    fmu_memory: bytes the FMUs' child process may take (default supervisor.FMU_MEMORY).
    loop: what runs the ticks: 'c' (the compiled loop, native_loop.py; UnsupportedError
        where it cannot), 'python' (the generated Python functions), 'auto' (C where it can,
        else Python; Result.loop says which and why).  Both give the same bits.

    Made, it is checked: an unknown algorithm is UnknownReferenceError, a numeric option
    that is not a number or out of range OptionError (naming its command-line flag).
    """
    stop_time: object = None
    inputs: object = None
    step: object = None
    algorithm: str = "gauss-seidel"
    output_interval: object = 0.01
    csv: object = None
    record: object = None
    coupling_tolerance: object = None
    check_step: object = None
    error_estimate: bool = True
    error_tolerance: object = DEFAULT_TOLERANCE
    real_time: object = None
    uniform: bool = False
    progress: object = False
    start_time: object = None
    input_file: object = None
    timing: bool = False
    keep: object = None
    timeout: object = None
    max_memory: object = None
    on_hang: object = None
    hold: object = None
    error_control: object = None
    observe_steps: object = None
    isolate: bool = False
    fmu_memory: object = None
    loop: str = "auto"

    def __post_init__(self):
        if self.algorithm not in ALGORITHMS:
            raise UnknownReferenceError(f"algorithm '{self.algorithm}': choose one of "
                                        f"{', '.join(ALGORITHMS)}")
        if self.loop not in LOOPS:
            raise UnknownReferenceError(f"loop '{self.loop}': choose one of {', '.join(LOOPS)}")
        for name, (low, low_ok, high) in _RANGES.items():
            value = getattr(self, name)
            if value is None:
                continue
            flag = "--" + name.replace("_", "-")
            try:
                x = float(value)
            except (TypeError, ValueError):
                raise OptionError(f"{flag} {value!r}: not a number") from None
            if x != x:
                raise OptionError(f"{flag} {value!r}: not a number")
            if x < low or (x == low and not low_ok) or x > high:
                raise OptionError(f"{flag} {value!r}: must be {'>=' if low_ok else '>'} {low:g}"
                                  + ("" if high == math.inf else f" and <= {high:g}"))


def _bytes(n):
    return f"{n / (1 << 30):.3g} GiB" if n >= 1 << 30 else f"{n / (1 << 20):.3g} MiB"


def _run_length(system, o, plan):
    """(start s, stop s, ticks) of the run: a whole number of base steps."""
    start = o.start_time if o.start_time is not None else (system.spec.start_time or 0.0)
    start_f = steps.to_fraction(start, "start time")
    start = float(start_f)
    stop = o.stop_time if o.stop_time is not None else system.spec.stop_time
    if stop is None:
        raise StepError("no stop time: give --stop-time (the SSD has no DefaultExperiment stopTime)")
    span = steps.to_fraction(stop, "stop time") - start_f
    stop = float(stop)
    if span <= 0:
        raise StepError(f"stop time {stop} s is not after the start time {start} s")
    n_float = span / plan.base
    if n_float.denominator != 1:
        raise StepError(f"the run length {float(span)} s is not a whole number of base steps "
                        f"({steps.fmt_time(plan.base)})")
    return start, stop, int(n_float)


def _inputs(o):
    """The run's stimuli: `inputs`, and a stimulus per column of `input_file` not given."""
    inputs = dict(o.inputs or {})
    if o.input_file:
        names, _, _ = read_csv_columns(o.input_file)
        for col in names[1:]:
            if col not in inputs:
                inputs[col] = f"csv:{o.input_file}:{col}"
    return inputs


def _links(system, plan, stimuli, extra):
    """The run's links: the system's and those of stimulated component inputs, each with its
    hold; Real links first (the compiled schedule and its monitor index them 0..n-1)."""
    links = list(system.links)
    for key, comp, var in extra:
        links.append(Link(len(links), f"{key} -> {comp}.{var}", None, key, comp, var))
    # system-input links without a stimulus keep the FMU start values
    links = [l for l in links if l.src is not None or l.src_var in stimuli]
    links = [dataclasses.replace(l, hold=plan.holds.get(l.index, 0) if l.src is not None else 0)
             for l in links]
    links = sorted(links, key=lambda l: l.type != "Real")
    return [dataclasses.replace(l, index=i) for i, l in enumerate(links)]


def _bound_length(o, plan, n_ticks):
    """LimitError, with the estimate, for a run of more than MAX_TICKS base steps without a
    wall-clock limit: a mistyped sample period (1e-9 s) must not start a run of days."""
    if n_ticks <= MAX_TICKS or o.timeout is not None:
        return
    calls = sum(n_ticks // max(1, b.factor) for b in plan.blocks.values())
    raise LimitError(f"the run would take {n_ticks:.3g} base steps of "
                     f"{steps.fmt_time(plan.base)} ({calls:.3g} FMU steps; at about "
                     f"{TICKS_PER_S:g} base steps/s, {n_ticks / TICKS_PER_S / 3600:.3g} h); at most "
                     f"{MAX_TICKS:.0e} without a wall-clock limit: give --timeout S to run it anyway")


def _row_capacity(o, n_rows, row_dt, n_columns, notes):
    """Rows kept in memory (None: all), within the memory budget (LimitError if the rows
    would not fit and no CSV gets them)."""
    capacity = None
    if o.keep is not None and o.keep / row_dt + 2 < n_rows:     # a ring of the last `keep` s
        capacity = int(math.ceil(o.keep / row_dt)) + 2
    budget = MAX_MEMORY if o.max_memory is None else o.max_memory
    row_bytes = 8 * (n_columns + 1)
    if (capacity or n_rows) * row_bytes > budget:
        fits = max(2, int(budget // row_bytes))
        if not o.csv:
            raise LimitError(
                f"the run would keep {n_rows} rows x {n_columns + 1} columns "
                f"({_bytes(n_rows * row_bytes)}) in memory, above the limit of "
                f"{_bytes(budget)}: write the rows to a file (--csv; memory then keeps the "
                f"last {fits * row_dt:g} s), give --keep S, or a longer --output-interval")
        capacity = fits
        notes.append(f"only the last {fits * row_dt:g} s of rows are kept in memory (the "
                     f"memory limit is {_bytes(budget)}); {o.csv} has every row")
    return capacity


def coupling_classes(system, links):
    """(destination kind, unit, checked) of each Real link, for the coupling monitor.

    Only a hold between two continuous blocks approximates: a sampled or memoryless source is
    piecewise constant on its own schedule and a sampled destination reads its input at the
    instant, so there the hold is the model, not an error (reported, not checked)."""
    out = []
    for l in links:
        if l.type != "Real":
            continue
        kind = system.constraints[l.dst][0]
        src_kind = system.constraints[l.src][0] if l.src is not None else "stimulus"
        unit = system.infos[l.dst].variables[l.dst_var].unit or ""
        out.append((kind, unit, kind in ("continuous", "none") and src_kind in ("continuous", "none")))
    return out


def _sinks(o, columns, units, capacity, start, stop):
    """The observers of the recorded rows: the kept rows, the CSV, the progress bar."""
    sinks = [RowBuffer(len(columns), capacity)]
    if o.csv:
        sinks.append(CsvRecorder(o.csv, columns, units))
    if o.progress:
        sinks.append(Progress(ProgressBar(start, stop, simulated_time(start),
                                          enabled=None if o.progress is True else bool(o.progress))))
    return sinks


def _new_result(system, o, plan, columns, units, start, stop, notes):
    """The Result before the run: what it will record, in which units, and the notes so far."""
    result = Result(np.empty(0), columns, np.empty((0, len(columns))), plan, o.algorithm, start,
                    stop, aliases=dict(system.output_aliases), csv_path=o.csv,
                    coupling_tolerance=COUPLING_TOLERANCE if o.coupling_tolerance is None
                    else o.coupling_tolerance)
    result.units = dict(units)
    for name, (comp, var, f, off, unit) in system.system_outputs.items():
        result.units[name] = unit
    result.warnings += system.load_notes + notes
    return result


def isolated(o):
    """Whether the run's FMUs execute in a supervised child process (RunOptions.isolate)."""
    if o.isolate and o.observe_steps is not None:
        raise UnsupportedError("isolate: not with observe_steps (its callback needs the FMU "
                               "instances in this process)")
    return bool(o.isolate)


def execute(system, o, pool=None):
    """Run `system` (system.System) with RunOptions `o`; returns a Result.  A run that fails
    mid-way raises with the partial Result attached (error.result).  With `isolate` the FMUs
    execute in a supervised child process (supervisor.py), on copies of the instances of
    `pool` (supervisor.InstancePool) where one is given."""
    if isolated(o):
        from .supervisor import supervise
        return supervise(system, o, pool)
    if pool is not None:
        raise UnsupportedError("an instance pool serves supervised runs only (isolate): an "
                               "in-process run would leave its state in the pool's instances")
    return execute_here(system, o)


def execute_here(system, o, instantiate=new_slave, sinks=None, watchers=()):
    """The run in this process.  instantiate(info, name) makes each component's slave (the
    default: the binding of its FMI version, fmi/slaves.py);
    sinks(options, columns, units, capacity, start, stop) -> the observers of the recorded
    rows (default: kept rows, CSV, progress bar); watchers: more observers of the Engine.
    The supervisor's child gives its own three (supervisor.py)."""
    if o.algorithm == "gauss-seidel" and system.algebraic_loop:
        raise AlgebraicLoopError("algebraic loop (direct feedthrough all the way round): "
                                 + system.algebraic_loop
                                 + "; Gauss-Seidel cannot order it (use --algorithm jacobi)")
    # the step controller varies the step itself: its default hold is the zero-order one
    hold = "zoh" if o.hold is None and o.error_control else o.hold
    plan = system.plan(o.step, o.uniform, hold)
    if o.error_control:
        if o.real_time or o.check_step or o.uniform:
            raise UnsupportedError("error_control: not with real-time pacing, --check-step or "
                                   "--uniform")
        # ticks from the zero-order plan: a higher-order hold's larger step is no floor
        plan = system.tick_plan(plan, system.plan(o.step, o.uniform, "zoh").base)
    start, stop, n_ticks = _run_length(system, o, plan)
    every = max(1, min(n_ticks, round(o.output_interval / float(plan.base)))) \
        if o.output_interval else 1
    notes = []
    if o.output_interval and abs(every * float(plan.base) - o.output_interval) > 1e-12:
        notes.append(f"output interval {o.output_interval} s rounded to "
                     f"{every * float(plan.base):g} s (a whole number of base steps)")
    columns = system.columns(o.record)
    inputs = _inputs(o)
    stimuli, extra = system.stimuli(inputs, start, plan.base)
    links = _links(system, plan, stimuli, extra)
    parameters = system.step_parameters(plan)

    n_rows = n_ticks // every + 1 + (0 if n_ticks % every == 0 else 1)
    capacity = _row_capacity(o, n_rows, every * float(plan.base), len(columns), notes)
    _bound_length(o, plan, n_ticks)
    units = {c: system.infos[c.split(".")[0]].variables[c.split(".", 1)[1]].unit for c in columns}
    sinks = (sinks or _sinks)(o, columns, units, capacity, start, stop)
    recording = Recording(columns, every, sinks)
    classes = coupling_classes(system, links)
    probe, probe_note = _error_probe(system, o, plan, links, classes, every, n_ticks, columns)
    monitor = CouplingMonitor(classes, warn=o.coupling_tolerance is not None or probe is None)
    observers = [recording, monitor, *watchers]
    if probe is not None:
        observers.append(probe.recording)
    if o.timing:
        observers.append(Timing())
    if o.real_time:
        observers.append(Pacing(o.real_time))
    result = _new_result(system, o, plan, columns, units, start, stop, notes)
    result.error_estimate_note = probe_note
    instances = {}
    wall0 = time.perf_counter()
    engine = None
    guard = RunGuard(o.timeout, o.on_hang)
    try:
        guard.__enter__()
        for n in system.components:
            guard.check(start)
            instances[n] = instantiate(system.infos[n], n)
            instances[n].setup(start, stop, parameters[n])
        extra_out = [(c, v) for c, v, _, _, _ in system.system_outputs.values()]
        engine = Engine(instances, EngineConfig(system.order, plan, links, system.feedthrough,
                                                o.algorithm, start, n_ticks, stimuli, extra_out,
                                                o.loop), observers)
        result.loop = engine.loop
        engine.initialize()
        engine.poll = guard.check
        guard.check(start)
        wall0 = time.perf_counter()
        controller = _step_controller(system, engine, recording, plan, links, o.error_control,
                                      every) if o.error_control else None
        if controller is not None and o.observe_steps is not None:
            controller.observe = lambda ev, k, names: o.observe_steps(
                ev, k, {n: instances[n] for n in names})
        try:
            if controller is None and probe is not None:
                half_stimuli, _ = system.stimuli(inputs, start, steps.halve(plan).base)
                result.error_estimate = probe.run(engine, half_stimuli)
                result.warnings += estimate_warnings(result.error_estimate)
                if o.check_step:
                    result.step_check = result.error_estimate.step_check()
            elif controller is None:
                engine.run()
            else:
                result.step_stats = controller.run()
        except SimulationEnded as end:
            result.warnings.append(f"{end.component} ended the simulation at "
                                   f"t={end.time:.6g} s ({end.signal})")
            result.ended_by = end.component
        result.complete = True
    except OrchestratorError as exc:
        exc.result = result
        raise
    except KeyboardInterrupt:
        result.warnings.append("interrupted")
        raise
    finally:
        guard.__exit__(None, None, None)
        result.wall_time = time.perf_counter() - wall0
        for sink in sinks:                    # the kept rows; the CSV and the bar closed
            sink.end(result)
        for n, inst in instances.items():
            result.messages[n] = list(inst.messages)
            inst.close()
        for n, msgs in result.messages.items():
            for status, m in msgs:
                if status == "warning":
                    result.warnings.append(f"{n}: {m}")
        if engine is not None:                # coupling, FMU time, pacing (and their warnings)
            for obs in observers:
                obs.end(result)
    return result


def _step_controller(system, engine, recording, plan, links, error_control, every):
    """The adaptive.StepController for `error_control` {destination: tolerance}."""
    from .adaptive import StepController
    by_dst = {f"{l.dst}.{l.dst_var}": l for l in links}
    by_src = {}
    for l in links:
        if l.src is not None:
            by_src.setdefault(f"{l.src}.{l.src_var}", []).append(l)
    tolerances = {}
    conv = system.converter()
    for dst, tol in error_control.items():
        # either end names the connection: its destination input, or a source output that
        # feeds exactly one connection
        l = by_dst.get(dst)
        if l is None and len(by_src.get(dst, ())) > 1:
            raise UnknownReferenceError(
                f"--error-control {dst}: that output feeds {len(by_src[dst])} connections ("
                + ", ".join(x.label for x in by_src[dst]) + "); name one by its destination")
        if l is None and by_src.get(dst):
            l = by_src[dst][0]
        if l is None:
            raise UnknownReferenceError(f"--error-control {dst}: no connection into or out of "
                                        f"'{dst}' (connected inputs: {', '.join(by_dst)})")
        if l.src is None or system.hold_eligible(l) is not None:
            raise MismatchError(f"--error-control {dst}: connection {l.label} is not between "
                                "two continuous blocks (its hold is exact)")
        v = system.infos[l.dst].variables[l.dst_var]
        value = tol if isinstance(tol, (int, float)) else conv.quantity(
            str(tol), system.unit(l.dst, v.unit), f"--error-control {dst}={tol}")
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise StimulusError(f"--error-control {dst}={tol}: the tolerance must be a "
                                "positive finite number")
        tolerances[l.index] = float(value)
    if any(l.hold > 1 for l in links):
        raise UnsupportedError("error_control: soh is not supported with a variable step "
                               "(use zoh or foh)")
    frames = [b.factor for b in plan.blocks.values() if b.kind != "continuous"]
    frame = math.lcm(*frames) if frames else engine.n_ticks or 1
    boundary = math.gcd(frame, every)
    variable = [n for n, b in plan.blocks.items() if b.kind == "continuous"]
    fixed = [n for n in variable if not system.infos[n].can_handle_variable_step]
    if fixed:
        raise UnsupportedError(f"error_control: {', '.join(fixed)} cannot take a variable "
                               "communication step (canHandleVariableCommunicationStepSize "
                               "is false)")
    return StepController(engine, recording, variable, tolerances, frame, boundary, min_ticks=1,
                          first_ticks=system.TICKS_PER_BASE)


def _error_probe(system, o, plan, links, classes, every, n_ticks, columns):
    """(ErrorProbe or None, why none) for the run's own coupling-error estimate; with
    check_step, over that window and on the recorded columns too."""
    cannot = [n for n in system.components if not system.infos[n].can_get_set_state]
    if o.check_step:
        if cannot:
            raise UnsupportedError("--check-step needs FMUs that can get and set their state "
                                   f"({', '.join(cannot)} cannot)")
        n_window = window_ticks(plan, n_ticks, float(o.check_step))
        if not n_window:
            raise UnsupportedError("--check-step: the run is shorter than two schedule periods")
        return ErrorProbe(system, plan, links, classes, every, n_window,
                          float(o.error_tolerance), columns), ""
    if not o.error_estimate:
        return None, "not asked for"
    if o.error_control or o.real_time:
        return None, "not with --error-control or --real-time"
    if cannot:
        return None, f"{', '.join(cannot)} cannot save and restore its state"
    n_window = window_ticks(plan, n_ticks)
    if not n_window:
        return None, "the run is shorter than two schedule periods"
    probe = ErrorProbe(system, plan, links, classes, every, n_window, float(o.error_tolerance))
    if not probe.checked:
        return None, "no connection between two approximating blocks"
    return probe, ""


