"""The FMI 3.0 binding of the slave contract (slave.py): one instantiated FMI 3.0
co-simulation FMU on fmpy's `FMU3Slave`.

The master's hot path is FMI 2.0-shaped (`raw.do_step(c, t, h, no_prior)`,
`raw.get_real(c, vrs, n, values)`): `Raw3` gives it the same calls over fmi3DoStep and
fmi3Get/SetFloat64, with the doStep out-arguments preallocated once.  What FMI 3.0 adds to
a step is handled here, so the master does not see it:
* terminateSimulation = true (with OK or Discard): the step reports DISCARD and `ended`
  gives the FMU's lastSuccessfulTime, so the run stops there, successfully;
* early return and intermediate update are not asked for (earlyReturnAllowed = false, no
  intermediateUpdate callback): the master's schedule is a fixed grid of ticks, and a step
  that ended early would leave the grid; an FMU that returns early anyway is an error;
* event mode is not used (eventModeUsed = false): the FMU handles its events inside doStep.

FMI 3.0's logger gets the message already formatted (no variadic arguments), so one logger
for the process routes each message by the instance environment pointer (the instance's
number), never freed, as the FMI 2.0 binding does.
"""
import ctypes
import itertools
import os

from .errors import FmuError
from .slave import Slave, Status

#: fmpy FMU3Slave accessor by the variable's FMI 3.0 type (Enumerations are Int64 in FMI 3.0)
ACCESSORS = {"Float64": "Float64", "Float32": "Float32", "Int8": "Int8", "UInt8": "UInt8",
             "Int16": "Int16", "UInt16": "UInt16", "Int32": "Int32", "UInt32": "UInt32",
             "Int64": "Int64", "UInt64": "UInt64", "Boolean": "Boolean", "String": "String",
             "Enumeration": "Int64"}
CONVERT = {"Float64": float, "Float32": float, "Boolean": bool, "String": str}

_LIVE = {}                      # instance number -> Instance3
_NUMBERS = itertools.count(1)
_LOGGER = []


def _logger():
    if not _LOGGER:
        from fmpy.fmi3 import fmi3LogMessageCallback
        _LOGGER.append(fmi3LogMessageCallback(_route))
    return _LOGGER[0]


def _route(env, status, category, message):
    target = _LIVE.get(env or 0)
    if target is not None:
        target._log(status, message.decode("utf-8", "replace") if message else "")


class Raw3:
    """fmi3DoStep and fmi3Get/SetFloat64 with FMI 2.0's argument lists (slave.py), and the
    state functions (the same arguments in both versions)."""

    def __init__(self, fmu, instance):
        self.abi = "fmi3"
        self.c = ctypes.c_void_p(fmu.component)
        step, get, put = (fmu.dll[f] for f in ("fmi3DoStep", "fmi3GetFloat64", "fmi3SetFloat64"))
        self.get_state = fmu.dll["fmi3GetFMUState"]
        self.set_state = fmu.dll["fmi3SetFMUState"]
        self.free_state = fmu.dll["fmi3FreeFMUState"]
        for f in (step, get, put, self.get_state, self.set_state, self.free_state):
            f.restype = ctypes.c_int
        event, terminate, early = ctypes.c_bool(), ctypes.c_bool(), ctypes.c_bool()
        last = ctypes.c_double()
        out = (ctypes.byref(event), ctypes.byref(terminate), ctypes.byref(early),
               ctypes.byref(last))
        flags = (ctypes.c_bool(False), ctypes.c_bool(True))
        discard = int(Status.DISCARD)

        def do_step(c, t, h, no_prior):
            s = step(c, t, h, flags[no_prior.value != 0], *out)
            if terminate.value or early.value:
                instance._step_ended(terminate.value, early.value, last.value)
                return max(s, discard)
            return s

        # scalars only (arrays are refused when the FMU is read): nValues = nValueReferences
        self.do_step = do_step
        self.get_real = lambda c, vr, n, v: get(c, vr, n, v, n)
        self.set_real = lambda c, vr, n, v: put(c, vr, n, v, n)


class Instance3(Slave):
    """One instantiated FMI 3.0 co-simulation FMU of a component."""

    CALL_NAMES = {"fmi2Terminate": "fmi3Terminate", "fmi2FreeInstance": "fmi3FreeInstance",
                  "fmi2DoStep": "fmi3DoStep", "fmi2GetReal": "fmi3GetFloat64",
                  "fmi2SetReal": "fmi3SetFloat64", "fmi2GetFMUstate": "fmi3GetFMUState",
                  "fmi2SetFMUstate": "fmi3SetFMUState", "fmi2FreeFMUstate": "fmi3FreeFMUState"}
    #: what `ended` reports, for the run's warning
    END_SIGNAL = "terminateSimulation"

    def __init__(self, info, name, logging_on=True):
        from fmpy.fmi3 import FMU3Slave, fmi3IntermediateUpdateCallback, fmi3ValueReference
        self.info, self.name, self.messages = info, name, []
        self.fatal, self._freed, self._end = False, True, None
        self._calling("loading its binary")
        try:
            self.fmu = FMU3Slave(guid=info.guid, unzipDirectory=str(info.folder),
                                 modelIdentifier=info.model_identifier, instanceName=name)
        except Exception as exc:
            raise FmuError(f"{info.path}: cannot load the FMU's binary ({exc})") from None
        self.number = next(_NUMBERS)
        _LIVE[self.number] = self
        self._no_update = fmi3IntermediateUpdateCallback()        # NULL: not asked for
        self._calling("fmi3InstantiateCoSimulation")
        resources = os.path.join(str(info.folder), "resources") + os.sep
        component = self.fmu.fmi3InstantiateCoSimulation(
            name.encode("utf-8"), info.guid.encode("utf-8"), resources.encode("utf-8"),
            False, bool(logging_on), False, False, (fmi3ValueReference * 0)(), 0,
            ctypes.c_void_p(self.number), _logger(), self._no_update)
        if not component:
            _LIVE.pop(self.number, None)
            raise FmuError(self._reason(f"{name} ({info.path}): fmi3InstantiateCoSimulation "
                                        "failed"))
        self.fmu.component = component
        self._freed = False
        self.raw = Raw3(self.fmu, self)

    def route_messages(self):
        """Messages logged with this instance's environment come to it (again): for an
        instance made before a fork and used in the child."""
        _LIVE[self.number] = self

    def _step_ended(self, terminate, early, last):
        if terminate:
            self._end = last
        else:       # early return, which the instance was not allowed
            self._log(Status.ERROR, f"fmi3DoStep returned early at t={last:.6g} s although "
                                    "earlyReturnAllowed is false")

    # ----------------------------------------------------------- life cycle
    def setup(self, start_time, stop_time, parameters):
        self.enter_initialization(start_time, stop_time)
        for name, value in parameters.items():
            self.set_value(name, value)
        self.call("fmi3ExitInitializationMode", self.fmu.exitInitializationMode)

    def enter_initialization(self, start_time, stop_time=None):
        self.call("fmi3EnterInitializationMode", self.fmu.enterInitializationMode, None,
                  start_time, stop_time)

    def _accessor(self, name, kind):
        v = self.info.variables[name]
        if v.fmi_type not in ACCESSORS:
            raise FmuError(f"{self.name} ({self.info.path.name}): variable '{name}' of type "
                           f"{v.fmi_type} cannot be {kind}")
        return v, getattr(self.fmu, f"{kind}{ACCESSORS[v.fmi_type]}")

    def set_value(self, name, value):
        v, setter = self._accessor(name, "set")
        self.call(f"setting '{name}'", setter, [v.vr], [CONVERT.get(v.fmi_type, int)(value)])

    def get_value(self, name):
        v, getter = self._accessor(name, "get")
        return self.call(f"getting '{name}'", getter, [v.vr])[0]

    def ended(self, time):
        """After a step reported discard: the time the FMU ended the simulation at (its
        lastSuccessfulTime when it set terminateSimulation), or None."""
        return self._end

    def terminated(self):
        return self._end is not None, self._end

    def get_state(self):
        return self.call("fmi3GetFMUState", self.fmu.getFMUState)

    def set_state(self, state):
        self.call("fmi3SetFMUState", self.fmu.setFMUState, state)

    def free_state(self, state):
        self.call("fmi3FreeFMUState", self.fmu.freeFMUState, state)

    def _forget(self):
        _LIVE.pop(self.number, None)

    def _free_instance(self):
        self.fmu.fmi3FreeInstance(self.fmu.component)
