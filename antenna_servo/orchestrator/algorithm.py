"""The master algorithm: multi-rate fixed-step co-simulation on integer ticks.

Conventions (times in s, values in each connector's own unit):
* Tick k is the communication point t_k = start + k*base (see fmi/steps.py).
  Component i is "due" at tick k when k is a multiple of its factor m_i; it
  then receives its inputs and is stepped from t_k to t_{k+m_i}.  Inputs are
  held (zero-order hold) over a step.
* gauss-seidel: at a communication point the due components are visited in
  dependency order (graph.py); each gets its inputs, and a component whose
  connected outputs feed through from its inputs is read again right away,
  so the chain encoder -> controller -> DAC -> amplifier is evaluated at the
  same instant (no artificial delay).  Then the due components step.
* jacobi: every component's outputs are read after its step only; at a
  communication point all due components get the values read then.  Each
  direct-feedthrough link therefore adds one step of delay (what most
  co-simulation engines do).

What a run observes (recording, the coupling monitor, timing, real-time pacing, progress) is
not part of the algorithm: observers (observers.py) attached to the Engine contribute code
fragments and callbacks; the Engine places the fragments and calls them.

The per-tick work is compiled once per run into a small Python function
(straight-line calls on preallocated ctypes arrays), so that the time spent
outside the FMUs stays a small fraction.  `Engine.source()` shows that code.
The generated code holds only generated identifiers and integers: stimuli,
transformation factors and offsets are entries of lists (SS, FA, FB) loaded
into locals by index, so no name or number read from a file or the command
line ever becomes source text.
"""
import ctypes
from dataclasses import dataclass

from ..fmi.slave import Status
from .errors import AlgebraicLoopError, FmuError, NonFiniteError
from .holds import SOH_CURVATURE


class SimulationEnded(Exception):
    """An FMU ended the simulation itself (FMI 2.0: fmi2Discard from doStep, then
    fmi2Terminated; FMI 3.0: terminateSimulation from fmi3DoStep): the run stops there,
    successfully.  Not an error.  `signal` names what the FMU set."""

    def __init__(self, component, time, signal="fmi2Terminated"):
        super().__init__(component, time)
        self.component, self.time, self.signal = component, time, signal


@dataclass
class Link:
    """A resolved connection feeding a component input.

    src: component name, or None for a stimulus (system input `src_var`).
    Values: dst = factor * src + offset.
    """
    index: int
    label: str
    src: object
    src_var: str
    dst: str
    dst_var: str
    factor: float = 1.0
    offset: float = 0.0
    type: str = "Real"        # Integer, Boolean and Enumeration links carry values as they are
    hold: int = 0          # 0 zero-order, 1 first-order, 2 second-order (see holds.py)


@dataclass
class EngineConfig:
    """What one compiled schedule runs (times in s).

    order: Gauss-Seidel component order; plan: fmi.steps.Plan.
    links: [Link]; feedthrough: {comp: {output: (inputs...)}}.
    algorithm: 'gauss-seidel' or 'jacobi'; start_time: the first communication point.
    n_ticks: base steps to run; stimuli: {system input name: values on the tick grid 0..n_ticks}.
    extra_outputs: (comp, var) outputs to keep in buffers (system outputs).
    loop: which loop runs the ticks: 'c' (native_loop.c; an error where it cannot),
        'python' (the generated functions) or 'auto' (C where it can, else Python).
    """
    order: list
    plan: object
    links: list
    feedthrough: dict
    algorithm: str
    start_time: float
    n_ticks: int
    stimuli: dict
    extra_outputs: tuple = ()
    loop: str = "auto"        # 'c', 'python' or 'auto' (C where it can run: native_loop.py)


class Engine:
    """One run's compiled schedule over instantiated components."""

    #: ticks between calls of `poll(t)` (a stop-request check), rounded to whole hyperperiods
    POLL_TICKS = 2048
    poll = None
    #: soh's coefficient on the second difference, as both loops use it
    SOH = SOH_CURVATURE

    def __init__(self, instances, config, observers=()):
        """instances: {name: fmi.instance.Instance} in SSD order; config: EngineConfig;
        observers: observers.Observer, attached in this order (their code fragments are
        placed in this order too)."""
        self.config = config
        c = config
        order, plan, links, feedthrough, algorithm = (c.order, c.plan, c.links, c.feedthrough,
                                                      c.algorithm)
        start_time, n_ticks, stimuli, extra_outputs = c.start_time, c.n_ticks, c.stimuli, c.extra_outputs
        self.instances = instances
        self.names = list(instances)
        self.order = order
        self.plan = plan
        # Real links run in the compiled code; the others (rare: none in the servo) through
        # one Python call per due component that has such inputs (_typed_exchange).
        self.typed_links = [l for l in links if l.type != "Real"]
        links = [l for l in links if l.type == "Real"]
        assert all(l.index == i for i, l in enumerate(links)), "Real links are numbered first"
        self.links = links
        self.algorithm = algorithm
        self.start = float(start_time)
        self.n_ticks = int(n_ticks)
        # the value each link's input took over its last step, and for extrapolating holds
        # each link's last two exchanged source values (q, r): shared by both loops
        self.used = (ctypes.c_double * len(links))()
        self.hist = ((ctypes.c_double * len(links))(), (ctypes.c_double * len(links))())
        self.stimuli = stimuli
        # stimuli are referred to by position (S0, S1, ...), never by their names
        self.stim_names = list(stimuli)
        self.stim_index = {name: i for i, name in enumerate(self.stim_names)}
        idx = {n: i for i, n in enumerate(self.names)}
        self.idx = idx
        # buffers: connected outputs and connected inputs of each component
        outs = {n: [] for n in self.names}
        ins = {n: [] for n in self.names}
        self.typed_in = {n: [l for l in self.typed_links if l.dst == n] for n in self.names}
        for l in links:
            if l.src is not None and l.src_var not in outs[l.src]:
                outs[l.src].append(l.src_var)
            if l.dst_var not in ins[l.dst]:
                ins[l.dst].append(l.dst_var)
        for c, v in extra_outputs:
            if v not in outs[c]:
                outs[c].append(v)
        self.out_vars, self.in_vars = outs, ins
        vrs = {n: instances[n].info.variables for n in self.names}
        self.OV = {n: (ctypes.c_uint * len(outs[n]))(*[vrs[n][v].vr for v in outs[n]]) for n in self.names}
        self.O = {n: (ctypes.c_double * len(outs[n]))() for n in self.names}
        self.IV = {n: (ctypes.c_uint * len(ins[n]))(*[vrs[n][v].vr for v in ins[n]]) for n in self.names}
        self.I = {n: (ctypes.c_double * len(ins[n]))() for n in self.names}
        fts = {n: {o: d for o, d in feedthrough.get(n, {}).items() if d} for n in self.names}
        # re-read at a communication point (GS): components with a connected feedthrough output
        self.ft_read = {n: any(v in fts[n] for v in outs[n]) for n in self.names}
        # read after the step: unless every connected output feeds through (then re-read anyway)
        self.post_read = {n: bool(outs[n]) and (algorithm == "jacobi" or
                                                 not all(v in fts[n] for v in outs[n]))
                          for n in self.names}
        self.vrs = vrs
        self.observers = list(observers)
        attached = [(o, o.attach(self)) for o in self.observers]
        self.codes = [code for _, code in attached if code is not None]
        self._compile()
        self.native, self.loop = self._native(config.loop, attached)
        for o in self.observers:
            getattr(o, "compiled", lambda engine: None)(self)

    def _native(self, loop, attached):
        """(NativeSchedule or None, 'c' or 'python (why)'): the loop that runs the ticks."""
        from . import native_loop
        if loop == "python":
            return None, "python (asked for)"
        why = native_loop.unsupported(self)
        roles = {}
        for o, code in attached:
            role = getattr(o, "native", None) if code is not None else "none"
            if role is None or (role == "recording" and any(
                    self.vrs[c][v].type == "String" for _, c, v in o.typed)):
                why = why or f"{type(o).__name__} needs the Python loop"
            roles.setdefault(role, []).append(o)
        if why is None:
            try:
                return native_loop.NativeSchedule(
                    self, roles.get("recording", []), (roles.get("monitor") or [None])[0],
                    (roles.get("timing") or [None])[0]), "c"
            except native_loop.NoCompiler as exc:
                why = str(exc)
        if loop == "c":
            from .errors import UnsupportedError
            raise UnsupportedError(f"the C loop cannot run this schedule: {why}")
        return None, f"python ({why})"

    def time(self, k):
        """t_k in s, as both loops compute it."""
        t = (k * self.plan.base.numerator) / self.plan.base.denominator
        return t if self.start == 0.0 else self.start + t

    @property
    def call_sites(self):
        """({file name: lines} of the generated functions, component names by index): what
        guard.call_in_line reads to name the FMU call a line of the schedule makes."""
        return self._ns["SOURCES"], self._ns["NAMES"]

    # ------------------------------------------------------------------ code generation
    def _transfer_code(self, dst, ind, foh="0.5"):
        """Lines that give component `dst` its inputs; `foh` is the first-order hold's
        coefficient on the last difference (0.5: the midpoint of a step equal to the last)."""
        lines = []
        n = self.idx[dst]
        for l in self.links:
            if l.dst != dst:
                continue
            j = self.in_vars[dst].index(l.dst_var)
            if l.src is None:
                if l.src_var not in self.stim_index:
                    continue
                src = f"S{self.stim_index[l.src_var]}[k]"
            else:
                s = self.idx[l.src]
                src = f"O{s}[{self.out_vars[l.src].index(l.src_var)}]"
            li = l.index
            # values by generated name only: no text from a file or the command line is code
            if l.factor != 1.0:
                src += f" * A{li}"
            if l.offset != 0.0:
                src += f" + B{li}"
            # v = the new value, u<li> = the value used over the last step (fast locals);
            # observers (the coupling monitor) compare the two
            lines.append(f"v = {src}")
            for code in self.codes:
                if code.exchange is not None:
                    lines += code.exchange(li)
            if l.hold == 0:
                lines += [f"u{li} = v", f"I{n}[{j}] = v"]
                continue
            # extrapolating hold: the FMU takes a constant input over its step, so it gets the
            # extrapolant's average over the step (= its midpoint value for first order)
            if l.hold == 1:
                lines.append(f"w = v + (v - q{li}) * {foh}")
            else:
                lines += [f"w = v + (v - q{li}) * 0.5 + (v - q{li} - q{li} + r{li}) * {SOH_CURVATURE!r}",
                          f"r{li} = q{li}"]
            lines += [f"q{li} = v", f"u{li} = w", f"I{n}[{j}] = w"]
        return [ind + x for x in lines]

    def _call(self, ind, n, fn, what):
        """Lines for one FMU call `fn` (expression) with status check, between the observers'
        lines around calls (timing)."""
        before = [x for code in self.codes for x in code.before_call]
        after = [x for code in self.codes for x in code.after_call]
        return [ind + x for x in before + [f"s = {fn}"] + after +
                [f"if s > 1: fail({n}, '{what}', s, t)"]]

    def _fragment(self, field, ind):
        """The observers' lines of one kind (Code.<field>), indented."""
        return [ind + x for code in self.codes for x in getattr(code, field)]

    def _set_code(self, dst, ind):
        n = self.idx[dst]
        if not self.in_vars[dst]:
            return []
        return self._call(ind, n, f"SR{n}(C{n}, IV{n}, NI{n}, I{n})", "fmi2SetReal")

    def _get_code(self, comp, ind):
        n = self.idx[comp]
        return self._call(ind, n, f"GR{n}(C{n}, OV{n}, NO{n}, O{n})", "fmi2GetReal")

    def _comm_code(self, due, ind, foh="0.5"):
        """Communication point for the due components."""
        code = []
        seq = [c for c in self.order if c in due] if self.algorithm == "gauss-seidel" else \
            [c for c in self.names if c in due]
        for c in seq:
            code += self._transfer_code(c, ind, foh)
            if self.typed_in[c]:
                code.append(ind + f"typed({self.idx[c]}, t)")
            code += self._set_code(c, ind)
            if self.algorithm == "gauss-seidel" and self.ft_read[c] and self.out_vars[c]:
                code += self._get_code(c, ind)
        return code

    def _step_code(self, due, ind, tail, variable=()):
        """doStep of the due components (those in `variable` by the step `hm`, a c_double)."""
        code = []
        for c in [c for c in self.names if c in due]:
            n = self.idx[c]
            h = f"dbl((min({self.plan.blocks[c].factor}, KN - k) * NUM) / DEN)" if tail else f"H{n}"
            if c in variable:
                h = "hm"
            code += self._call(ind, n, f"DS{n}(C{n}, ct, {h}, TRUE)", "fmi2DoStep")
        for c in [c for c in self.names if c in due]:
            if self.post_read[c]:
                code += self._get_code(c, ind)
        return code

    def _patterns(self):
        L = self.plan.hyperperiod
        pats, phase = [], []
        for p in range(L):
            due = frozenset(c for c in self.names if p % self.plan.blocks[c].factor == 0)
            if due not in pats:
                pats.append(due)
            phase.append(pats.index(due))
        return pats, phase

    def _loop_source(self, name, tail):
        pats, _ = self._patterns()
        t_expr = "(k * NUM) / DEN" if self.start == 0.0 else "T0 + (k * NUM) / DEN"
        code = [f"def {name}(k0, k1):"] + self._prologue("    ") + [
                "    try:",
                "      for k in range(k0, k1):",
                f"        t = {t_expr}",
                "        ct = dbl(t)"]
        if len(pats) > 1:
            code.append("        p = PH[k % L]")
        for i, due in enumerate(pats):
            ind = "        "
            if len(pats) > 1:
                code.append(f"        {'if' if i == 0 else 'elif'} p == {i}:")
                ind = "            "
            body = self._comm_code(due, ind)
            body += self._fragment("point", ind)
            body += self._step_code(due, ind, tail)
            code += body
        code += self._fragment("tick", "        ")
        code += ["    finally:"] + self._epilogue("        ")
        code.append("    return k1")
        return "\n".join(code)

    def _prologue(self, ind):
        """Lines that load the state kept between calls into fast locals (once per call of a
        generated function, not per tick)."""
        consts = [ind + f"S{i} = SS[{i}]" for i in range(len(self.stim_names))]
        consts += [ind + f"A{l.index} = FA[{l.index}]" for l in self.links if l.factor != 1.0]
        consts += [ind + f"B{l.index} = FB[{l.index}]" for l in self.links if l.offset != 0.0]
        consts += [ind + f"q{l.index} = Q[{l.index}]; r{l.index} = QR[{l.index}]" for l in self.links if l.hold]
        consts += [ind + f"u{l.index} = U[{l.index}]" for l in self.links]
        return consts + self._fragment("prologue", ind)

    def _epilogue(self, ind):
        """Lines that store the fast locals back (in the `finally` of a generated function)."""
        hist = [ind + f"Q[{l.index}] = q{l.index}; QR[{l.index}] = r{l.index}" for l in self.links if l.hold]
        return (hist + [ind + f"U[{l.index}] = u{l.index}" for l in self.links]
                + self._fragment("epilogue", ind)) or [ind + "pass"]

    def _final_source(self):
        ind = "    "
        code = ["def final(k):", f"    t = {'(k * NUM) / DEN' if self.start == 0.0 else 'T0 + (k * NUM) / DEN'}"]
        code += self._prologue(ind)
        # the last row shows the inputs at t_end under either algorithm (Jacobi too)
        code += self._comm_code(frozenset(self.names), ind)
        code += self._epilogue(ind)
        code += self._fragment("final", ind)
        return "\n".join(code)

    def _init_source(self):
        """One Gauss-Seidel sweep over all components at tick k (no monitor effect wanted:
        the caller resets it)."""
        ind = "    "
        code = ["def sweep(k):", "    t = T0 + (k * NUM) / DEN"] + self._prologue(ind)
        for c in self.order:
            code += self._transfer_code(c, ind)
            if self.typed_in[c]:
                code.append(ind + f"typed({self.idx[c]}, t)")
            code += self._set_code(c, ind)
            if self.out_vars[c]:
                code += self._get_code(c, ind)
        code += self._epilogue(ind)
        code.append("    return 0")
        return "\n".join(code)

    def adaptive_source(self, variable, point=()):
        """Two functions for a variable communication step (adaptive.py): at tick k, the
        components in `variable` step by `hm` (c_double, s) with first-order-hold coefficient
        `c`; `afull` also steps every other component (a sample instant of the sampled ones),
        `apart` only the variable ones.  `point`: the lines at the communication point (the
        recording's, conditional on the argument `rec`)."""
        variable = frozenset(variable)
        t_expr = "(k * NUM) / DEN" if self.start == 0.0 else "T0 + (k * NUM) / DEN"
        out = []
        for name, due in (("afull", frozenset(self.names)), ("apart", variable)):
            ind = "        "
            code = [f"def {name}(k, hm, c, rec):"] + self._prologue("    ") + [
                "    try:", "        if True:", f"            t = {t_expr}", "            ct = dbl(t)"]
            ind = "            "
            code += self._comm_code(due, ind, foh="c")
            code += [ind + x for x in point]
            code += self._step_code(due, ind, False, variable)
            code += ["    finally:"] + self._epilogue("        ") + ["    return 0"]
            out.append("\n".join(code))
        return "\n\n".join(out)

    def compile_adaptive(self, variable, point=()):
        """(afull, apart) of `adaptive_source`, compiled in the run's namespace."""
        source = self.adaptive_source(variable, point)
        self._ns["SOURCES"][f"<adaptive {self.algorithm}>"] = source.splitlines()
        exec(compile(source, f"<adaptive {self.algorithm}>", "exec"), self._ns)
        return self._ns["afull"], self._ns["apart"]

    def source(self):
        """The generated per-tick code (for inspection and tests)."""
        return "\n\n".join([self._loop_source("loop", False), self._loop_source("tail", True),
                            self._final_source(), self._init_source()])

    def _compile(self):
        base = self.plan.base
        _, phase = self._patterns()
        ns = {"NUM": base.numerator, "DEN": base.denominator, "T0": self.start,
              "L": self.plan.hyperperiod, "PH": tuple(phase), "KN": self.n_ticks,
              "fail": self._fail, "nan": self._nan, "typed": self._typed_exchange,
              "min": min, "U": self.used, "dbl": ctypes.c_double, "TRUE": ctypes.c_int(1)}
        for code in self.codes:
            ns.update(code.names)
        for c, n in self.idx.items():
            raw = self.instances[c].raw
            ns.update({f"C{n}": raw.c, f"DS{n}": raw.do_step, f"GR{n}": raw.get_real,
                       f"SR{n}": raw.set_real, f"OV{n}": self.OV[c], f"O{n}": self.O[c],
                       f"IV{n}": self.IV[c], f"I{n}": self.I[c],
                       f"NO{n}": ctypes.c_size_t(len(self.out_vars[c])),
                       f"NI{n}": ctypes.c_size_t(len(self.in_vars[c])),
                       f"H{n}": ctypes.c_double((self.plan.blocks[c].factor * base.numerator)
                                                / base.denominator)})
        ns.update({"SS": [self.stimuli[name] for name in self.stim_names],
                   "FA": [float(l.factor) for l in self.links],
                   "FB": [float(l.offset) for l in self.links], "Q": self.hist[0],
                   "QR": self.hist[1]})
        source = self.source()
        # what guard.hung_call reads to name the component a stuck call belongs to
        ns.update({"NAMES": list(self.names),
                   "SOURCES": {f"<schedule {self.algorithm}>": source.splitlines()}})
        exec(compile(source, f"<schedule {self.algorithm}>", "exec"), ns)
        self._ns = ns
        self._loop, self._tail, self._final, self._sweep = ns["loop"], ns["tail"], ns["final"], ns["sweep"]

    # ------------------------------------------------------------------ callbacks
    def _fail(self, n, what, status, t):
        inst = self.instances[self.names[n]]
        if status == Status.DISCARD and what == "fmi2DoStep":   # did it end the simulation?
            end = inst.ended(t)          # the binding's rule (FMI 2.0 and 3.0 differ)
            if end is not None:
                raise SimulationEnded(inst.name, end, inst.END_SIGNAL)
        raise inst.status_error(what, status, t)

    def _typed_exchange(self, n, t):
        """Integer/Boolean/Enumeration (and FMI 3.0 Float32 and other integer) inputs of
        component n from their sources' current outputs (values as they are, a Float32's
        transformed: SSP transformations apply to real numbers only)."""
        dst = self.instances[self.names[n]]
        for l in self.typed_in[self.names[n]]:
            if l.src is None:
                continue
            try:
                value = self.instances[l.src].get_value(l.src_var)
                if l.factor != 1.0 or l.offset != 0.0:     # Float32 (FMI 3.0) links only
                    value = l.factor * value + l.offset
                dst.set_value(l.dst_var, value)
            except Exception as exc:
                raise FmuError(f"connection {l.label} at t={t:.6g} s: {exc}") from None

    def _nan(self, li, t):
        l = self.links[li]
        if l.src is None:
            raise NonFiniteError(f"stimulus for system input '{l.src_var}' is not finite at t={t:.6g} s")
        info = self.instances[l.src].info
        raise NonFiniteError(f"{l.src} ({info.path.name}): output '{l.src_var}' became "
                             f"{self.O[l.src][self.out_vars[l.src].index(l.src_var)]} at or before "
                             f"t={t:.6g} s (connection {l.label})")

    # ------------------------------------------------------------------ running
    #: initialization sweeps at most, and the relative change below which inputs are settled
    INIT_SWEEPS = 100
    INIT_TOLERANCE = 1e-12

    def initialize(self, max_sweeps=None):
        """Propagate outputs to inputs at tick 0 until every connected input settles.

        Without an algebraic loop a few Gauss-Seidel sweeps give exact agreement; a loop
        (allowed under Jacobi) is iterated as a fixed point until no input moves by more than
        INIT_TOLERANCE relative to its size, at most `max_sweeps` (INIT_SWEEPS) times.
        """
        max_sweeps = max_sweeps or self.INIT_SWEEPS
        sweep = self._sweep
        sweep(0)
        for _ in range(max_sweeps):
            before = {c: list(self.I[c]) for c in self.names}
            sweep(0)
            moving = self._moving(before)
            if not moving:
                break
        else:
            raise AlgebraicLoopError(
                f"initialization did not converge after {max_sweeps} sweeps; still changing: "
                + ", ".join(f"{l.label} (by {d:.3g})" for l, d in moving[:5]))
        self.reset_inputs()

    def _moving(self, before):
        """[(link, change)] of the links whose input moved in the last sweep beyond tolerance."""
        out = []
        for l in self.links:
            j = self.in_vars[l.dst].index(l.dst_var)
            new, old = self.I[l.dst][j], before[l.dst][j]
            d = abs(new - old)
            if d > self.INIT_TOLERANCE * max(abs(new), abs(old)) and d > 1e-300:
                out.append((l, d))
        return out

    def reset_inputs(self):
        """The inputs in the buffers are the ones used over the next step: restart the holds'
        history from them and tell the observers (Observer.reset)."""
        for l in self.links:      # the current input value is the one used over the first step
            v = self.I[l.dst][self.in_vars[l.dst].index(l.dst_var)]
            self.used[l.index] = v
            self.hist[0][l.index] = self.hist[1][l.index] = v   # no slope before the first step
        for o in self.observers:
            o.reset(self)

    def save_inputs(self):
        """What an undone step must restore besides the FMUs' state (adaptive.py): the
        buffers, the holds' history and the observers' state."""
        return ([list(self.O[c]) for c in self.names], [list(self.I[c]) for c in self.names],
                [list(x) for x in (self.used, self.hist[0], self.hist[1])],
                [o.save() for o in self.observers])

    def load_inputs(self, saved):
        outs, ins, lists, observed = saved
        for c, o, i in zip(self.names, outs, ins):
            self.O[c][:] = o
            self.I[c][:] = i
        for dst, src in zip((self.used, self.hist[0], self.hist[1]), lists):
            dst[:] = src
        for o, state in zip(self.observers, observed):
            o.load(state)

    def run(self, k0=0, k1=None):
        """Step ticks k0..k1-1 (k1 default: the end) and, at the end, evaluate and record t_end."""
        k1 = self.n_ticks if k1 is None else k1
        L = self.plan.hyperperiod
        full = min(k1, (self.n_ticks // L) * L)
        for o in self.observers:
            o.resume(k0)
        loop, tail = (self._loop, self._tail) if self.native is None else \
            (self.native.run, self.native.run)
        if k0 < full:
            if self.poll is None and self.native is None:
                loop(k0, full)
            else:             # whole hyperperiods at a time, looking for a stop request between
                chunk = L * max(1, self.POLL_TICKS // L)
                for a in range(k0, full, chunk):
                    if self.poll is not None:
                        self.poll(self.start + float(a * self.plan.base))
                    loop(a, min(a + chunk, full))
        if max(k0, full) < k1:
            tail(max(k0, full), k1)
        if k1 == self.n_ticks:
            self._final(k1)

    # ------------------------------------------------------------------ state save/restore
    def snapshot(self):
        states = {c: inst.get_state() for c, inst in self.instances.items()}
        bufs = ({c: list(self.O[c]) for c in self.names}, {c: list(self.I[c]) for c in self.names})
        return states, bufs

    def restore(self, snap, free=False):
        states, (outs, ins) = snap
        for c, inst in self.instances.items():
            inst.set_state(states[c])
            if free:
                inst.free_state(states[c])
        self.load_buffers(outs, ins)

    def load_buffers(self, outs, ins):
        for c in self.names:
            self.O[c][:] = outs[c]
            self.I[c][:] = ins[c]
        self.reset_inputs()
