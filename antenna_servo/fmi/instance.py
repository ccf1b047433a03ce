"""An FMU instance's life cycle on fmpy: the one place that instantiates an `FMU2Slave`.

`Instance` is one instantiated co-simulation slave of an FMU read by
model_description.read_fmu; `open_instance(path, name)` does both.  The hot
path (doStep, getReal, setReal) uses fmpy's raw ctypes function pointers
with preallocated arrays (`Instance.raw`), bypassing fmpy's per-call list
conversion and exception wrapping: callers check the returned status.
Every message an FMU logs is kept (`Instance.messages`) so that an error can
be reported with the FMU's own reason.

The rules every host here follows, kept in this one place:
* one logger callback structure for the process, never freed (see `_callbacks`);
* `close` calls fmi2Terminate and fmi2FreeInstance only, never dlclose: a Python-based
  FMU's objects can outlive the instance, and unmapping their code crashes the process
  later; after fmi2Fatal nothing is called at all (the instance is leaked, as FMI 2.0 says);
* a process leaves normally with sys.exit (the FMUs' native layer makes interpreter exit
  safe); only a thread stuck in an FMU call needs process.exit_now.
"""
import ctypes

from .errors import FmuError
from .model_description import read_fmu
from .slave import STATUS, Slave, Status  # noqa: F401  (STATUS: the binding's public name)


class Raw:
    """The FMU's C functions (ctypes) and its component pointer, for the hot path."""

    def __init__(self, fmu):
        # Fresh function objects (dll[...] is not cached) without argtypes: ctypes then
        # skips per-argument conversion, so every argument must already be a ctypes
        # object of the right type (c_void_p, c_double, c_size_t, arrays).
        self.abi = "fmi2"
        self.c = ctypes.c_void_p(fmu.component)
        self.do_step = fmu.dll["fmi2DoStep"]
        self.get_real = fmu.dll["fmi2GetReal"]
        self.set_real = fmu.dll["fmi2SetReal"]
        self.get_integer = fmu.dll["fmi2GetInteger"]
        self.get_boolean = fmu.dll["fmi2GetBoolean"]
        # state save/restore for the error-controlled step (adaptive.py)
        self.get_state = fmu.dll["fmi2GetFMUstate"]
        self.set_state = fmu.dll["fmi2SetFMUstate"]
        self.free_state = fmu.dll["fmi2FreeFMUstate"]
        for f in (self.do_step, self.get_real, self.set_real, self.get_state, self.set_state,
                  self.free_state):
            f.restype = ctypes.c_int

    def pointers(self):
        """(component, fmi2DoStep, fmi2GetReal, fmi2SetReal, fmi2GetInteger, fmi2GetBoolean) as
        addresses: what compiled code calls (orchestrator/native_loop.c); a binding without
        them runs on the Python loop."""
        return (self.c.value,) + tuple(ctypes.cast(f, ctypes.c_void_p).value for f in (
            self.do_step, self.get_real, self.set_real, self.get_integer, self.get_boolean))


# Messages are routed by instance name: one logger for the whole process (fmpy's native
# proxy, where log_format cannot read the variadic arguments, keeps only one anyway), so every instance's messages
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
        from .log_format import logger_callback
        cb = fmi2CallbackFunctions()
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        # the message is formatted in Python (log_format.py): vsnprintf would honour a '%n'
        ours = logger_callback(_route)
        if ours is not None:
            cb.logger = ctypes.cast(ours, fmi2CallbackLoggerTYPE)
            _CALLBACKS.append(ours)          # kept alive with the structure
        else:
            cb.logger = fmi2CallbackLoggerTYPE(_route)
            addLoggerProxy(ctypes.byref(cb))
        _CALLBACKS.insert(0, cb)
    return _CALLBACKS[0]


def _route(env, instance, status, category, message):
    name = instance.decode("utf-8", "replace") if instance else ""
    target = _LIVE.get(name)
    if target is not None:
        target._log(status, message)


class Instance(Slave):
    """One instantiated FMI 2.0 co-simulation FMU (fmpy FMU2Slave) of a component: the FMI 2.0
    binding of the slave contract (slave.py)."""

    def __init__(self, info, name, logging_on=True):
        from fmpy.fmi2 import FMU2Slave
        self.info = info
        self.name = name
        self.messages = []           # (status name, message) as logged by the FMU
        self._cb = _callbacks()
        self._calling("loading its binary")
        try:
            self.fmu = FMU2Slave(guid=info.guid, unzipDirectory=str(info.folder),
                                 modelIdentifier=info.model_identifier, instanceName=name)
        except Exception as exc:
            raise FmuError(f"{info.path}: cannot load the FMU's binary ({exc})") from None
        self._freed = False
        self.fatal = False           # after fmi2Fatal the FMU must not be called again
        _LIVE[name] = self
        self._calling("fmi2Instantiate")
        try:
            self.fmu.instantiate(callbacks=self._cb, loggingOn=logging_on)
        except Exception:
            self._freed = True
            _LIVE.pop(name, None)
            raise FmuError(self._reason(f"{name} ({info.path}): fmi2Instantiate failed")) from None
        self.raw = Raw(self.fmu)

    def route_messages(self):
        """Messages logged under this instance's name come to it (again): for an instance
        made before a fork and used in the child."""
        _LIVE[self.name] = self

    def _log(self, status, message):
        Slave._log(self, status, message.decode("utf-8", "replace") if message else "")

    # ----------------------------------------------------------- life cycle
    def setup(self, start_time, stop_time, parameters):
        """setupExperiment, enter initialization, set `parameters` {name: value}, exit initialization."""
        self.enter_initialization(start_time, stop_time)
        for name, value in parameters.items():
            self.set_value(name, value)
        self.call("fmi2ExitInitializationMode", self.fmu.exitInitializationMode)

    def enter_initialization(self, start_time, stop_time=None):
        """setupExperiment and enter initialization mode (start and stop time in s)."""
        self.call("fmi2SetupExperiment", self.fmu.setupExperiment, None, start_time, stop_time)
        self.call("fmi2EnterInitializationMode", self.fmu.enterInitializationMode)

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

    def ended(self, time):
        """After doStep returned discard: the time the FMU ended the simulation at
        (fmi2Terminated, at fmi2LastSuccessfulTime, else `time`), or None if it did not.
        pythonfmu reports terminated after any refused step: one that logged an error is a
        failure, not an end."""
        ended, last = self.terminated()
        if not ended or any(s in ("error", "fatal") for s, _ in self.messages):
            return None
        return time if last is None else last

    def terminated(self):
        """Whether the FMU has ended the simulation (fmi2GetBooleanStatus fmi2Terminated), and
        its last successful time (s, or None): asked after a doStep returned discard."""
        self._calling("fmi2GetBooleanStatus")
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

    def _forget(self):
        if _LIVE.get(self.name) is self:
            del _LIVE[self.name]

    def _free_instance(self):
        self.fmu.fmi2FreeInstance(self.fmu.component)


def open_instance(path, name, logging_on=True):
    """An instantiated co-simulation slave of the FMU at `path` named `name` (the FMU read
    and extracted once per process); close it with `close()` or a `with` block."""
    return Instance(read_fmu(path), name, logging_on)
