"""A thin fmpy wrapper for driving one FMU by variable name in tests."""
from fmpy import extract, read_model_description
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
from fmpy.fmi2 import calloc, free

_EXTRACTED = {}
_LIVE = {}          # instance name -> runner, for routing log messages
_CALLBACKS = []     # one callback structure for the process, never freed


def _route(env, instance, status, category, message):
    runner = _LIVE.get(instance.decode() if instance else "")
    if runner is not None:
        runner.log.append((status, message.decode()))


def _callbacks():
    # fmpy's native logger proxy keeps one logger per process: a per-instance structure
    # freed while it is still referenced would be a use-after-free.
    if not _CALLBACKS:
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(_route)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        _CALLBACKS.append(cb)
    return _CALLBACKS[0]


class FmuRunner:
    def __init__(self, path, instance_name):
        path = str(path)
        if path not in _EXTRACTED:
            _EXTRACTED[path] = extract(path)
        self.md = read_model_description(path)
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.log = []
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=_EXTRACTED[path],
                             modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName=instance_name)
        _LIVE[instance_name] = self
        self.fmu.instantiate(loggingOn=True, callbacks=_callbacks())
        self.time = 0.0

    def initialize(self, start_time=0.0, params=None):
        self.fmu.setupExperiment(startTime=start_time)
        self.fmu.enterInitializationMode()
        for name, value in (params or {}).items():
            self.set(name, value)
        self.fmu.exitInitializationMode()
        self.time = start_time

    def vr(self, name):
        return self.vars[name].valueReference

    def set(self, name, value):
        v = self.vars[name]
        if v.type == "Integer":
            self.fmu.setInteger([v.valueReference], [int(value)])
        elif v.type == "Boolean":
            self.fmu.setBoolean([v.valueReference], [bool(value)])
        else:
            self.fmu.setReal([v.valueReference], [float(value)])

    def get(self, name):
        v = self.vars[name]
        if v.type == "Integer":
            return self.fmu.getInteger([v.valueReference])[0]
        if v.type == "Boolean":
            return self.fmu.getBoolean([v.valueReference])[0]
        return self.fmu.getReal([v.valueReference])[0]

    def step(self, h):
        self.fmu.doStep(currentCommunicationPoint=self.time, communicationStepSize=h)
        self.time += h

    def run(self, h, n, inputs=None, outputs=()):
        """n steps of h; inputs: {name: f(t)} set before each step; returns rows of outputs after each."""
        rows = []
        t0 = self.time
        for k in range(n):
            t = t0 + k * h        # no accumulated rounding
            self.time = t
            for name, f in (inputs or {}).items():
                self.set(name, f(t))
            self.step(h)
            self.time = t0 + (k + 1) * h
            rows.append([self.get(o) for o in outputs])
        return rows

    def close(self):
        try:
            self.fmu.terminate()
        except Exception:
            pass
        self.free()

    def free(self):
        # Free the instance but keep the library mapped: objects the FMU created in this
        # interpreter can outlive the instance, and unmapping their code crashes the next GC.
        self.fmu.fmi2FreeInstance(self.fmu.component)
