"""FMU runtime: read an FMU's description, instantiate it with fmpy, and call it.

`FmuInfo` is what the master knows about an FMU file before running it
(variables, units, output dependencies, declared step constraint); one per
file and process.  `Instance` is one instantiated co-simulation slave.  The
hot path (doStep, getReal, setReal) uses fmpy's raw ctypes function pointers
with preallocated arrays (`Instance.raw`), bypassing fmpy's per-call list
conversion and exception wrapping: callers check the returned status.
Every message an FMU logs is kept (`Instance.messages`) so that an error can
be reported with the FMU's own reason.
"""
import ctypes
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

from .archive import extract_once
from .errors import CorruptFileError, FileMissingError, FmuError
from .units import UnitTable, from_base_unit_attrs

#: vendor annotation under which our FMUs declare their step constraint
STEP_TOOL = "org.antenna-servo.step-constraints"
STATUS = ("ok", "warning", "discard", "error", "fatal", "pending")


@dataclass
class StepConstraint:
    """A block's declared step constraint (times in s).

    kind: 'sampled' (steps must land on multiples of `period`), 'continuous'
    (communication step at most `max_step`), 'memoryless' (no constraint of
    its own: it follows the rate of what feeds it) or 'none' (not declared).
    `parameter` names the FMU parameter that holds the value; the value that
    counts is that parameter's applied value.
    """
    kind: str = "none"
    value: Optional[float] = None
    parameter: Optional[str] = None


@dataclass
class Variable:
    name: str
    vr: int
    type: str
    causality: str
    variability: str
    unit: Optional[str]
    start: object
    description: str = ""


@dataclass
class FmuInfo:
    path: Path
    folder: Path
    guid: str
    model_identifier: str
    variables: dict                  # name -> Variable
    units: UnitTable
    feedthrough: dict                # output name -> tuple of input names it depends on directly
    declared: dict                   # output name -> whether the FMU declared its dependencies
    constraint: StepConstraint
    can_get_set_state: bool
    default_step: Optional[float] = None

    @property
    def inputs(self):
        return [v for v in self.variables.values() if v.causality == "input"]

    @property
    def outputs(self):
        return [v for v in self.variables.values() if v.causality == "output"]


_INFO = {}


def read_fmu(path):
    """FmuInfo of the FMU at `path` (extracted and read once per process and file version)."""
    path = Path(path)
    if not path.is_file():
        raise FileMissingError(f"{path}: file not found")
    folder = extract_once(path)
    st = path.stat()
    key = (str(path.resolve()), st.st_size, st.st_mtime_ns)
    if key in _INFO:
        return _INFO[key]
    md_file = folder / "modelDescription.xml"
    if not md_file.is_file():
        raise CorruptFileError(f"{path}: no modelDescription.xml in the FMU")
    from fmpy import read_model_description
    try:
        md = read_model_description(str(md_file), validate=True)
    except Exception as exc:
        # fmpy puts the problems on the lines after "Failed to validate ...:"; keep them
        lines = [line.strip(" -") for line in str(exc).strip().splitlines() if line.strip(" -")]
        reason = "; ".join(lines[1:4] if len(lines) > 1 and lines[0].endswith(":") else lines[:1]) \
            or type(exc).__name__
        raise CorruptFileError(f"{path}: invalid modelDescription.xml ({reason})") from None
    if md.fmiVersion != "2.0":
        raise CorruptFileError(f"{path}: FMI {md.fmiVersion} is not supported (FMI 2.0 only)")
    if md.coSimulation is None:
        raise CorruptFileError(f"{path}: the FMU has no CoSimulation interface")
    units = UnitTable()
    for u in md.unitDefinitions:
        b = u.baseUnit
        attrs = {} if b is None else {k: getattr(b, k) for k in
                                     ("kg", "m", "s", "A", "K", "mol", "cd", "rad", "factor", "offset")}
        units.add(from_base_unit_attrs(u.name, attrs), path)
    variables = {}
    for v in md.modelVariables:
        unit = v.unit if v.unit else (v.declaredType.unit if v.declaredType is not None and
                                      getattr(v.declaredType, "unit", None) else None)
        variables[v.name] = Variable(v.name, v.valueReference, v.type, v.causality, v.variability,
                                     unit, v.start, v.description or "")
    inputs = tuple(v.name for v in md.modelVariables if v.causality == "input")
    feedthrough, declared = {}, {}
    for o in md.outputs:
        deps = inputs if o.dependencies is None else tuple(
            d.name for d in o.dependencies if d.causality == "input")
        feedthrough[o.variable.name] = deps
        declared[o.variable.name] = o.dependencies is not None
    info = FmuInfo(path, folder, md.guid, md.coSimulation.modelIdentifier, variables, units,
                   feedthrough, declared, _read_constraint(md_file, path),
                   bool(md.coSimulation.canGetAndSetFMUstate),
                   md.defaultExperiment.stepSize if md.defaultExperiment else None)
    if info.default_step is not None:
        info.default_step = float(info.default_step)
    _INFO[key] = info
    return info


def _read_constraint(md_file, fmu_path):
    root = ET.parse(md_file).getroot()
    for tool in root.iterfind("VendorAnnotations/Tool"):
        if tool.get("name") != STEP_TOOL:
            continue
        c = tool.find("StepConstraint")
        if c is None:
            continue
        kind = c.get("kind", "none")
        raw = c.get("samplePeriod") if kind == "sampled" else c.get("maxStepSize")
        try:
            value = None if raw is None else float(raw)
        except ValueError:
            raise CorruptFileError(f"{fmu_path}: step constraint value '{raw}' is not a number") from None
        if kind not in ("sampled", "continuous", "memoryless"):
            raise CorruptFileError(f"{fmu_path}: unknown step constraint kind '{kind}'")
        if kind in ("sampled", "continuous") and value is None and c.get("parameter") is None:
            raise CorruptFileError(f"{fmu_path}: {kind} step constraint without a value")
        return StepConstraint(kind, value, c.get("parameter"))
    return StepConstraint()


class Raw:
    """The FMU's C functions (ctypes) and its component pointer, for the hot path."""

    def __init__(self, fmu):
        # Fresh function objects (dll[...] is not cached) without argtypes: ctypes then
        # skips per-argument conversion, so every argument must already be a ctypes
        # object of the right type (c_void_p, c_double, c_size_t, arrays).
        self.c = ctypes.c_void_p(fmu.component)
        self.do_step = fmu.dll["fmi2DoStep"]
        self.get_real = fmu.dll["fmi2GetReal"]
        self.set_real = fmu.dll["fmi2SetReal"]
        # state save/restore for the error-controlled step (adaptive.py)
        self.get_state = fmu.dll["fmi2GetFMUstate"]
        self.set_state = fmu.dll["fmi2SetFMUstate"]
        self.free_state = fmu.dll["fmi2FreeFMUstate"]
        for f in (self.do_step, self.get_real, self.set_real, self.get_state, self.set_state,
                  self.free_state):
            f.restype = ctypes.c_int


# Messages are routed by instance name: fmpy's native logger proxy (needed to format the
# variadic message) keeps one logger for the whole process, so every instance's messages
# arrive through the most recently registered one.  One callback structure for the process,
# never freed, is therefore given to every instance: a per-instance structure that is freed
# while the proxy still points at it is a use-after-free that corrupts the heap.
_LIVE = {}
_CALLBACKS = []


def _callbacks():
    if not _CALLBACKS:
        from fmpy import calloc, free
        from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                               fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
        from fmpy.logging import addLoggerProxy
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(_route)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(ctypes.byref(cb))
        _CALLBACKS.append(cb)
    return _CALLBACKS[0]


def _route(env, instance, status, category, message):
    name = instance.decode("utf-8", "replace") if instance else ""
    target = _LIVE.get(name)
    if target is not None:
        target._log(status, message)


class Instance:
    """One instantiated co-simulation FMU (fmpy FMU2Slave) of a component."""

    def __init__(self, info, name, logging_on=True):
        from fmpy.fmi2 import FMU2Slave
        self.info = info
        self.name = name
        self.messages = []           # (status name, message) as logged by the FMU
        self._cb = _callbacks()
        try:
            self.fmu = FMU2Slave(guid=info.guid, unzipDirectory=str(info.folder),
                                 modelIdentifier=info.model_identifier, instanceName=name)
        except Exception as exc:
            raise FmuError(f"{info.path}: cannot load the FMU's binary ({exc})") from None
        self._freed = False
        self.fatal = False           # after fmi2Fatal the FMU must not be called again
        _LIVE[name] = self
        try:
            self.fmu.instantiate(callbacks=self._cb, loggingOn=logging_on)
        except Exception:
            self._freed = True
            _LIVE.pop(name, None)
            raise FmuError(self._reason(f"{name} ({info.path}): fmi2Instantiate failed")) from None
        self.raw = Raw(self.fmu)

    def _log(self, status, message):
        text = message.decode("utf-8", "replace") if message else ""
        self.messages.append((STATUS[status] if 0 <= status < len(STATUS) else str(status), text))

    def _reason(self, prefix):
        """`prefix` plus the FMU's own reason: its last logged error that is not a generic
        wrapper message (pythonfmu adds 'Fatal py exception ...' after the block's own line)."""
        bad = [" ".join(m.split()) for s, m in self.messages if s in ("discard", "error", "fatal")]
        specific = [m for m in bad if not m.startswith("Fatal py exception")]
        reason = (specific or bad or [None])[-1]
        return f"{prefix}: {reason}" if reason else prefix

    def call(self, what, fn, *args):
        """Call an fmpy FMU2Slave method; FmuError with the FMU's logged reason on failure."""
        try:
            return fn(*args)
        except Exception as exc:
            status = getattr(exc, "status", None)
            if status == 4:
                self.fatal = True
            label = STATUS[status] if isinstance(status, int) and 0 <= status < len(STATUS) else "failed"
            raise FmuError(self._reason(f"{self.name} ({self.info.path.name}): {what} returned "
                                        f"{label}")) from None

    def status_error(self, what, status, time=None):
        """FmuError for a raw call that returned `status`."""
        label = STATUS[status] if 0 <= status < len(STATUS) else str(status)
        if status == 4:
            self.fatal = True
        at = "" if time is None else f" at t={time:.6g} s"
        return FmuError(self._reason(f"{self.name} ({self.info.path.name}): {what}{at} returned {label}"))

    # ----------------------------------------------------------- life cycle
    def setup(self, start_time, stop_time, parameters):
        """setupExperiment, enter initialization, set `parameters` {name: value}, exit initialization."""
        self.call("fmi2SetupExperiment", self.fmu.setupExperiment, None, start_time, stop_time)
        self.call("fmi2EnterInitializationMode", self.fmu.enterInitializationMode)
        for name, value in parameters.items():
            self.set_value(name, value)
        self.call("fmi2ExitInitializationMode", self.fmu.exitInitializationMode)

    def set_value(self, name, value):
        v = self.info.variables[name]
        setter = {"Real": (self.fmu.setReal, float), "Integer": (self.fmu.setInteger, int),
                  "Enumeration": (self.fmu.setInteger, int), "Boolean": (self.fmu.setBoolean, bool),
                  "String": (self.fmu.setString, str)}[v.type]
        self.call(f"setting '{name}'", setter[0], [v.vr], [setter[1](value)])

    def get_value(self, name):
        v = self.info.variables[name]
        getter = {"Real": self.fmu.getReal, "Integer": self.fmu.getInteger,
                  "Enumeration": self.fmu.getInteger, "Boolean": self.fmu.getBoolean,
                  "String": self.fmu.getString}[v.type]
        return self.call(f"getting '{name}'", getter, [v.vr])[0]

    def terminated(self):
        """Whether the FMU has ended the simulation (fmi2GetBooleanStatus fmi2Terminated), and
        its last successful time (s, or None): asked after a doStep returned discard."""
        try:
            ended = bool(self.fmu.getBooleanStatus(3))      # fmi2Terminated
        except Exception:
            return False, None
        try:
            last = float(self.fmu.getRealStatus(2))         # fmi2LastSuccessfulTime
        except Exception:
            last = None
        return ended, last

    def get_state(self):
        return self.call("fmi2GetFMUstate", self.fmu.getFMUstate)

    def set_state(self, state):
        self.call("fmi2SetFMUstate", self.fmu.setFMUstate, state)

    def free_state(self, state):
        self.call("fmi2FreeFMUstate", self.fmu.freeFMUstate, state)

    def close(self):
        """Terminate and free the instance (and its library handle); safe to call twice."""
        if self._freed:
            return
        self._freed = True
        if _LIVE.get(self.name) is self:
            del _LIVE[self.name]
        if self.fatal:
            # FMI 2.0: after fmi2Fatal no further call is allowed, not even fmi2FreeInstance
            # (pythonfmu crashes the interpreter later if it is called); the instance is leaked.
            return
        try:
            self.fmu.terminate()
        except Exception:
            pass
        try:
            # fmi2FreeInstance only: unloading the library (fmpy's freeInstance also calls
            # dlclose) can leave Python objects pointing into unmapped code of a Python-based
            # FMU and crash the interpreter later; the mapped library is reused by the next load.
            self.fmu.fmi2FreeInstance(self.fmu.component)
        except Exception:
            pass
