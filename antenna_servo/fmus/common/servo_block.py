"""The servo blocks' version-neutral base: one declaration, two FMI editions.

Each block's FMU class derives from ServoSlave (the edition's glue: fmu_glue.py for FMI 2.0,
fmi3_glue.py for FMI 3.0, both over ServoBlock here) and only declares its variables and calls
its physics module.  This module knows no FMI version; it supplies:

* a unit on every Real variable, with its SI definition (each edition's UnitDefinitions);
* output dependencies (which outputs feed through from which inputs);
* the block's step constraint (each edition's annotation and DefaultExperiment);
* parameter checks at exitInitializationMode with a one-line logged reason;
* a doStep guard: the start time must be the block's current time, h > 0,
  and outputs must stay finite;
* getFMUstate/setFMUstate over the complete state (parameters, time, inputs,
  the model's internal state), returned as fresh JSON-friendly copies; a state
  can be set into an instance that is not yet initialized (the model is built
  from the state's parameters) and into another instance of the same FMU;
* which outputs are computed on demand from the inputs (on_demand_outputs),
  so the native layer refreshes only those after a set;
* the variable records (Variable) both editions' modelDescriptions are written from, and the
  accessors, log queue and state bytes a host-side adapter calls.

The build vendors this file into every FMU under a block-specific module
name, so two FMUs in one process never share (or shadow) its code.
"""
import enum
import hashlib
import inspect
import json
import keyword
import math
import uuid
from collections import OrderedDict
from functools import partial
from itertools import repeat

# Vendor annotation tool name under which step constraints are declared.
STEP_ANNOTATION_TOOL = "org.antenna-servo.step-constraints"

_IN3 = 1.6387064e-5          # m^3
_PSI = 6894.757293168361     # Pa
_FTLBF = 1.3558179483314004  # N m
_DEG = math.pi / 180.0

# name -> (factor to SI, {base unit: exponent})
UNITS = {
    "1": (1.0, {}),
    "count": (1.0, {}),
    "s": (1.0, {"s": 1}),
    "1/s": (1.0, {"s": -1}),
    "1/s2": (1.0, {"s": -2}),
    "rad": (1.0, {"rad": 1}),
    "deg": (_DEG, {"rad": 1}),
    "rad/s": (1.0, {"rad": 1, "s": -1}),
    "deg/s": (_DEG, {"rad": 1, "s": -1}),
    "deg/s2": (_DEG, {"rad": 1, "s": -2}),
    "rad2/s2": (1.0, {"rad": 2, "s": -2}),
    "V": (1.0, {"kg": 1, "m": 2, "s": -3, "A": -1}),
    "V/s": (1.0, {"kg": 1, "m": 2, "s": -4, "A": -1}),
    "V.s/rad": (1.0, {"kg": 1, "m": 2, "s": -2, "A": -1, "rad": -1}),
    "V.s/deg": (1.0 / _DEG, {"kg": 1, "m": 2, "s": -2, "A": -1, "rad": -1}),
    "mA": (1e-3, {"A": 1}),
    "mA/(V.s)": (1e-3, {"kg": -1, "m": -2, "s": 2, "A": 2}),
    "in3/s": (_IN3, {"m": 3, "s": -1}),
    "in3/(s.mA)": (_IN3 / 1e-3, {"m": 3, "s": -1, "A": -1}),
    "in3/rad": (_IN3, {"m": 3, "rad": -1}),
    "in3/psi": (_IN3 / _PSI, {"kg": -1, "m": 4, "s": 2}),
    "in3/(s.psi)": (_IN3 / _PSI, {"kg": -1, "m": 4, "s": 1}),
    "psi": (_PSI, {"kg": 1, "m": -1, "s": -2}),
    "ft.lbf": (_FTLBF, {"kg": 1, "m": 2, "s": -2}),
    "ft.lbf.s2": (_FTLBF, {"kg": 1, "m": 2}),
    "ft.lbf/rad": (_FTLBF, {"kg": 1, "m": 2, "s": -2, "rad": -1}),
    "ft.lbf.s/rad": (_FTLBF, {"kg": 1, "m": 2, "s": -1, "rad": -1}),
}

_BASE_ORDER = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")

CHECKS = {
    "positive": (lambda v: v > 0, "must be > 0"),
    "nonnegative": (lambda v: v >= 0, "must be >= 0"),
    "finite": (lambda v: True, "must be finite"),
    "fraction": (lambda v: 0 <= v < 1, "must be in [0, 1)"),
}


class Status(enum.IntEnum):
    """A logged message's status (FMI's numbering, the same in 2.0 and 3.0)."""
    ok = 0
    warning = 1
    discard = 2
    error = 3
    fatal = 4


class LogMsg:
    """One queued message (the attributes pythonfmu's binary and the native adapter read)."""
    __slots__ = ("status", "category", "msg")

    def __init__(self, status, category, msg):
        self.status, self.category, self.msg = status, category, msg


class Variable:
    """One declared variable: what both editions' modelDescriptions and the adapter read.
    kind is "real", "integer" or "boolean"; causality "parameter", "input" or "output";
    variability "fixed", "continuous" or "discrete"."""
    __slots__ = ("name", "value_reference", "kind", "causality", "variability", "start",
                 "description", "getter", "setter", "unit", "depends_on")

    def __init__(self, name, kind, causality, variability, start, description, getter,
                 setter=None, unit=None, depends_on=()):
        self.name, self.kind, self.causality, self.variability = name, kind, causality, variability
        self.start, self.description, self.getter, self.setter = start, description, getter, setter
        self.unit, self.depends_on = unit, tuple(depends_on)
        self.value_reference = None


class ParameterError(ValueError):
    """A parameter value the block cannot simulate with (already logged by fail())."""

    logged = True


class _VariableTable(dict):
    """value reference -> getter or setter of the variables of one kind, filled on first use."""

    def __init__(self, slave, attribute, kind):
        super().__init__()
        self._slave, self._attribute, self._kind = slave, attribute, kind

    def __missing__(self, vr):
        var = self._slave.variables.get(vr)
        if var is None or var.kind != self._kind or getattr(var, self._attribute) is None:
            raise TypeError(f"valueReference={vr} is not a settable/gettable {self._kind}")
        self[vr] = getattr(var, self._attribute)
        return self[vr]


class ServoBlock:
    """Base of the six block FMUs, without an FMI version (see module docstring).

    Subclasses set STEP_KIND ("sampled", "continuous" or "memoryless") and
    STEP_PARAMETER (the parameter holding the period or largest accurate
    step), declare variables in __init__, and implement build_model() and
    advance(t, h); a model with get_state()/set_state() needs nothing more for
    FMU state save/restore (override get/set_model_state for extra block state).
    """

    author = "antenna-servo project"
    version = "0.1.0"
    STEP_KIND = "continuous"
    STEP_PARAMETER = None
    STEP_ANNOTATION_TOOL = STEP_ANNOTATION_TOOL

    log_categories = {
        "logStatusWarning": "Log messages with warning status.",
        "logStatusDiscard": "Log messages with discard status.",
        "logStatusError": "Log messages with error status.",
        "logStatusFatal": "Log messages with fatal status.",
        "logAll": "Log all messages.",
    }

    def __init__(self, **kwargs):
        self.instance_name = kwargs["instance_name"]
        self.resources = kwargs.get("resources")
        self.visible = kwargs.get("visible", False)
        self.log_queue = []
        self.modelName = type(self).__name__
        self.description = None
        self.variables = OrderedDict()  # value reference -> Variable, in declaration order
        self.params = {}
        self._param_checks = {}
        self._units = {}
        self._dependencies = {}
        self._inputs = []
        self._outputs = []
        self._output_attributes = []    # outputs held as attributes (summed in one C-level pass)
        self._output_getters = []       # outputs computed on demand
        self._on_demand = []            # their names
        self._bad_input = None          # value reference of a non-finite input, set by set_real
        self.time = 0.0
        self.model = None
        self._step_limit = math.inf
        self._real_getters = _VariableTable(self, "getter", "real")
        self._real_setters = _VariableTable(self, "setter", "real")

    def _declare(self, var):
        """Give `var` the next value reference and record it (an edition adds its own)."""
        var.value_reference = len(self.variables)
        self.variables[var.value_reference] = var

    # ----------------------------------------------------------- declarations
    def parameter(self, name, start, unit, description, check="finite", integer=False):
        self.params[name] = start
        self._param_checks[name] = check

        def getter(name=name):
            return self.params[name]

        def setter(value, name=name):
            self.params[name] = value

        if not integer:
            self._units[name] = unit
        self._declare(Variable(name, "integer" if integer else "real", "parameter", "fixed",
                               start, description, getter, setter, None if integer else unit))

    def max_step_parameter(self, value=1e-3):
        """The continuous block's largest accurate communication step (its STEP_PARAMETER).

        1 ms [assumed]: the zero-order hold of the coupled signals lags by w h / 2, 1.1 deg at
        the 38 rad/s gearbox mode, the fastest the loop couples through (Jacobs' first criterion);
        the validation's convergence study measures what it costs.
        """
        self.parameter("max_step", value, "s", "Largest accurate communication step [assumed: "
                       "ZOH lag w h/2 = 1.1 deg at the 38 rad/s gearbox mode]", "positive")

    def parameter_array(self, name, values, unit, description, check="finite"):
        for i, v in enumerate(values, start=1):
            self.parameter(f"{name}[{i}]", v, unit, f"{description} ({i})", check)

    def array(self, name, count):
        return [self.params[f"{name}[{i}]"] for i in range(1, count + 1)]

    def input(self, name, start, unit, description):
        setattr(self, name, start)
        self._inputs.append(name)
        self._units[name] = unit
        self._declare(Variable(name, "real", "input", "continuous", start, description,
                               partial(getattr, self, name), partial(setattr, self, name), unit))

    def output(self, name, unit, description, depends_on=(), boolean=False, getter=None):
        if not hasattr(self, name):
            setattr(self, name, False if boolean else 0.0)
        if getter is None:
            getter = partial(getattr, self, name)
            self._output_attributes.append(name)
        else:
            self._output_getters.append(getter)
            self._on_demand.append(name)
        self._outputs.append((name, getter))
        self._dependencies[name] = tuple(depends_on)
        if not boolean:
            self._units[name] = unit
        self._declare(Variable(name, "boolean" if boolean else "real", "output",
                               "discrete" if boolean else "continuous", None, description, getter,
                               unit=None if boolean else unit, depends_on=depends_on))

    # -------------------------------------------------------- life cycle
    def fail(self, message):
        """Log a one-line reason as an FMI error and abort the current call."""
        self.log(f"{self.instance_name}: {message}", Status.error)
        raise ParameterError(message)

    def exit_initialization_mode(self):
        for name, check in self._param_checks.items():
            value = self.params[name]
            if isinstance(value, float) and not math.isfinite(value):
                self.fail(f"parameter '{name}' is {value}; it must be finite")
            ok, what = CHECKS[check]
            if not ok(value):
                self.fail(f"parameter '{name}' = {value!r} {what}")
        for name in self._inputs:
            if not math.isfinite(getattr(self, name)):
                self.fail(f"input '{name}' is {getattr(self, name)} at initialization")
        try:
            self.model = self.build_model()
        except (ValueError, ArithmeticError) as exc:
            self.fail(str(exc))
        self.time = self.start_time
        self._step_limit = math.inf
        if self.STEP_KIND == "continuous":
            self._step_limit = self.params[self.STEP_PARAMETER] * (1 + 1e-9)
        self.update_outputs()

    def setup_experiment(self, start_time, stop_time, tolerance):
        self.start_time = start_time

    def enter_initialization_mode(self):
        pass

    def terminate(self):
        pass

    start_time = 0.0

    def do_step(self, current_time, step_size):
        if not self._advance_checked(current_time, step_size):
            return False
        # One sum tells whether any output is NaN or infinite (x - x is then NaN).
        names = self._output_attributes
        total = sum(map(getattr, repeat(self, len(names)), names))
        for getter in self._output_getters:
            total += getter()
        if total - total != 0.0:
            return self._refuse_output()
        return True

    # A step is refused (the reason is found in _refuse_step) if this holds for t0 = self.time,
    # the start t and the size h: one test on the hot path, no builtin calls.  The one
    # definition of the test: compiled into _advance_checked below and into native_step.
    _STEP_REFUSED = ("self.model is None or not h > 0 or self._bad_input is not None or "
                     "not -1e-9 <= (t - t0) / (t0 if t0 > 1.0 else -t0 if t0 < -1.0 else 1.0) "
                     "<= 1e-9")
    exec(f"""def _advance_checked(self, t, h):
        \"\"\"Check the step's start and size and the inputs, then advance; False if refused.\"\"\"
        t0 = self.time
        if {_STEP_REFUSED}:
            return self._refuse_step(t, h)
        if h > self._step_limit:
            self._warn_step(h)
        self.advance(t, h)
        self.time = t + h
        self.update_outputs()
        return True""")

    def _refuse_step(self, current_time, step_size):
        if self.model is None:
            self.log(f"{self.instance_name}: doStep before initialization", Status.error)
        elif abs(current_time - self.time) > 1e-9 * max(1.0, abs(self.time)):
            self.log(f"{self.instance_name}: doStep start time {current_time!r} is not the "
                     f"block's current time {self.time!r}", Status.error)
        elif not step_size > 0:
            self.log(f"{self.instance_name}: doStep step size {step_size!r} must be > 0",
                     Status.error)
        else:
            return self._refuse_input(current_time)
        return False

    # ------------------------------------------------- native layer fast path
    def native_bind(self, values):
        """Take the native layer's value buffer (array('d') indexed by value reference, see
        fmus/native/fmi2_adapter.py) and return this instance's step for it, native_step(t, h):
        it reads every input from the buffer and writes every output into it, so a step is one
        Python call and get/set never enter Python.  Same checks and result as do_step.

        The step is straight-line code written for this block's variables (value references
        as constants, attributes by name), compiled once: a loop over the variables costs
        more than the physics of the small blocks."""
        vr = {v.name: r for r, v in self.variables.items()}
        names = list(self._inputs) + [n for n, _ in self._outputs]
        bad = [n for n in names if not n.isidentifier() or keyword.iskeyword(n)]
        if bad:
            raise ValueError(f"variables {bad} are not attribute names")
        lines = ["def native_step(t, h):"]
        for name in self._inputs:
            lines += [f"    x = values[{vr[name]}]",
                      f"    if x - x != 0.0: self._bad_input = {vr[name]}",   # NaN or inf
                      f"    self.{name} = x"]
        # _advance_checked, inlined (one frame less); hooks the block leaves empty are skipped
        lines += ["    t0 = self.time",
                  f"    if ({self._STEP_REFUSED}):",
                  "        return self._refuse_step(t, h)",
                  "    if h > self._step_limit: self._warn_step(h)",
                  "    self.advance(t, h)",
                  "    self.time = t + h"]
        if type(self).update_outputs is not ServoBlock.update_outputs:
            lines.append("    self.update_outputs()")
        lines.append("    total = 0.0")
        for name, _ in self._outputs:
            if name in self._on_demand:
                continue
            lines += [f"    x = values[{vr[name]}] = self.{name}", "    total += x"]
        for i, name in enumerate(self._on_demand):
            lines += [f"    x = values[{vr[name]}] = demand{i}()", "    total += x"]
        # one sum tells whether any output is NaN or infinite (x - x is then NaN)
        lines += ["    if total - total != 0.0: return refuse_output()", "    return True"]
        scope = {"values": values, "self": self, "refuse_output": self._refuse_output}
        scope.update((f"demand{i}", g) for i, g in enumerate(self._output_getters))
        exec(compile("\n".join(lines), f"<{type(self).__name__}.native_step>", "exec"), scope)
        self.native_step = scope["native_step"]
        return self.native_step

    def _refuse_input(self, t):
        bad = self.variables[self._bad_input].name
        self.log(f"{self.instance_name}: input '{bad}' is {getattr(self, bad, None)} at t={t!r}",
                 Status.error)
        return False

    def _refuse_output(self):
        name, value = next((n, g()) for n, g in self._outputs if not math.isfinite(g()))
        self.log(f"{self.instance_name}: output '{name}' became {value} at t={self.time!r}",
                 Status.error)
        return False

    def _warn_step(self, step_size):
        self._step_limit = math.inf     # warn once
        limit = self.params[self.STEP_PARAMETER]
        self.log(f"{self.instance_name}: communication step {step_size!r} s exceeds the "
                 f"largest accurate step {limit!r} s", Status.warning)

    # Faster than pythonfmu's generic accessors (no per-call type dispatch): they run on
    # every step of every block.
    def get_real(self, vrs):
        getters = self._real_getters
        return [getters[vr]() for vr in vrs]

    def set_real(self, vrs, values):
        setters = self._real_setters
        for vr, value in zip(vrs, values):
            if value - value != 0.0:       # NaN or infinite: refused at the next doStep
                self._bad_input = vr
            setters[vr](value)

    def get_integer(self, vrs):
        return [int(self._typed(vr, "integer").getter()) for vr in vrs]

    def get_boolean(self, vrs):
        return [bool(self._typed(vr, "boolean").getter()) for vr in vrs]

    def set_integer(self, vrs, values):
        for vr, value in zip(vrs, values):
            self._typed(vr, "integer", "setter").setter(int(value))

    def set_boolean(self, vrs, values):
        for vr, value in zip(vrs, values):
            self._typed(vr, "boolean", "setter").setter(bool(value))

    def get_string(self, vrs):
        raise TypeError(f"valueReferences {list(vrs)}: the block has no String variables")

    set_string = get_string

    def _typed(self, vr, kind, accessor="getter"):
        var = self.variables.get(vr)
        if var is None or var.kind != kind or getattr(var, accessor) is None:
            raise TypeError(f"valueReference={vr} is not a {kind} variable with a {accessor}")
        return var

    def log(self, msg, status=Status.ok, category=None):
        """Queue a message for the host (the native layer forwards the queue after each call)."""
        status = Status(int(status))
        if category is None:
            category = f"logStatus{status.name.capitalize()}"
            if category not in self.log_categories:
                category = "logAll"
        self.log_queue.append(LogMsg(status, category, msg))

    def on_demand_outputs(self):
        """Names of the outputs computed from the inputs when read (the others are held
        attributes, updated by doStep and initialization only)."""
        return list(self._on_demand)

    # ------------------------------------------------------------ hooks
    def build_model(self):
        raise NotImplementedError

    def advance(self, t, h):
        raise NotImplementedError

    def update_outputs(self):
        """Copy the model's outputs to the output attributes (after each step)."""

    def get_model_state(self):
        """The model's complete state as fresh JSON-friendly values (default: the model's own)."""
        return self.model.get_state()

    def set_model_state(self, state):
        self.model.set_state(state)

    # ------------------------------------------------------------ FMU state
    STATE_VERSION = 2

    @staticmethod
    def _fmu_state_to_bytes(state):
        return json.dumps(state).encode("utf-8")

    @staticmethod
    def _fmu_state_from_bytes(data):
        return json.loads(data.decode("utf-8"))

    def _get_fmu_state(self):
        """Everything that determines the block's future: parameters, start time, time,
        inputs, the pending input refusal, the step warning, and the model's own state; and
        the outputs as the last step left them, so that a restored state reads back bit for
        bit (a step may compute them with other roundings than a fresh evaluation from the
        state does).  A state without "outputs" (an edited one) has them computed."""
        return {
            "outputs": {name: getattr(self, name) for name in self._output_attributes},
            "version": self.STATE_VERSION,
            "block": type(self).__name__,
            "params": dict(self.params),
            "start_time": self.start_time,
            "time": self.time,
            "inputs": {name: getattr(self, name) for name in self._inputs},
            "bad_input": self._bad_input,
            "step_limit": None if math.isinf(self._step_limit) else self._step_limit,
            "model": None if self.model is None else self.get_model_state(),
        }

    def _set_fmu_state(self, state):
        """Restore a state from _get_fmu_state (of this instance or another of the same block),
        whether or not this instance is initialized."""
        if not isinstance(state, dict) or state.get("version") != self.STATE_VERSION or \
                state.get("block") != type(self).__name__:
            raise ValueError(f"not a saved state of block {type(self).__name__} "
                             f"(state version {self.STATE_VERSION})")
        unknown = set(state["params"]) - set(self.params)
        if unknown:
            raise ValueError(f"saved state has unknown parameters {sorted(unknown)}")
        self.params.update(state["params"])
        self.start_time = state["start_time"]
        for name, value in state["inputs"].items():
            setattr(self, name, value)
        self._bad_input = state["bad_input"]
        self._step_limit = math.inf if state["step_limit"] is None else state["step_limit"]
        if state["model"] is None:
            self.model = None
        else:
            # a fresh model from the saved parameters, then its saved internal state
            self.model = self.build_model()
            self.set_model_state(state["model"])
            self.update_outputs()
        for name, value in state.get("outputs", {}).items():
            if name in self._output_attributes:
                setattr(self, name, value)
        self.time = state["time"]

    # ------------------------------------------- what both modelDescriptions say
    def step_constraint(self):
        """(kind, value, parameter) of the block's declared step constraint."""
        if self.STEP_PARAMETER is None:
            return (self.STEP_KIND, None, None)
        return (self.STEP_KIND, self.params[self.STEP_PARAMETER], self.STEP_PARAMETER)

    def step_constraint_attributes(self):
        """The StepConstraint element's attributes (the vendor annotation of both editions)."""
        kind, value, parameter = self.step_constraint()
        attrs = {"kind": kind}
        if kind == "sampled":
            attrs.update(samplePeriod=repr(value), parameter=parameter)
        elif kind == "continuous":
            attrs.update(maxStepSize=repr(value), parameter=parameter)
        return attrs

    def unit_definitions(self, extra=()):
        """[(unit name, {BaseUnit attribute: text})] of the units the variables use (and the
        `extra` ones), sorted."""
        out = []
        for name in sorted(set(self._units.values()) | set(extra)):
            factor, exps = UNITS[name]
            attrs = {k: str(exps[k]) for k in _BASE_ORDER if k in exps}
            if factor != 1.0:
                attrs["factor"] = repr(factor)
            out.append((name, attrs))
        return out

    def identity(self, edition):
        """A reproducible GUID / instantiation token: it follows the FMU's source, its
        interface and the FMI edition."""
        source = inspect.getsource(type(self))
        names = ",".join(v.name for v in self.variables.values())
        salt = "" if edition == "2.0" else edition      # the FMI 2.0 GUIDs stay as they were
        digest = hashlib.sha256((source + names + salt).encode()).hexdigest()
        return "{" + str(uuid.UUID(digest[:32])) + "}"
