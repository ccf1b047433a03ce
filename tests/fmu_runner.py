"""A thin wrapper for driving one FMU by variable name in tests, on the host-side FMI layer
(antenna_servo.fmi: one extraction, one logger, one way of freeing an instance)."""
from antenna_servo.fmi.instance import STATUS, open_instance


class FmuRunner:
    def __init__(self, path, instance_name):
        self.instance = open_instance(path, instance_name, logging_on=True)
        self.info = self.instance.info
        self.vars = self.info.variables
        self.fmu = self.instance.fmu         # fmpy's FMU2Slave, for direct calls
        self.time = 0.0

    @property
    def log(self):
        """[(FMI status code, message)] as the FMU logged them."""
        return [(STATUS.index(s) if s in STATUS else -1, m) for s, m in self.instance.messages]

    def initialize(self, start_time=0.0, params=None):
        self.fmu.setupExperiment(startTime=start_time)
        self.fmu.enterInitializationMode()
        for name, value in (params or {}).items():
            self.set(name, value)
        self.fmu.exitInitializationMode()
        self.time = start_time

    def vr(self, name):
        return self.vars[name].vr

    def set(self, name, value):
        v = self.vars[name]
        if v.type == "Integer":
            self.fmu.setInteger([v.vr], [int(value)])
        elif v.type == "Boolean":
            self.fmu.setBoolean([v.vr], [bool(value)])
        else:
            self.fmu.setReal([v.vr], [float(value)])

    def get(self, name):
        v = self.vars[name]
        if v.type == "Integer":
            return self.fmu.getInteger([v.vr])[0]
        if v.type == "Boolean":
            return self.fmu.getBoolean([v.vr])[0]
        return self.fmu.getReal([v.vr])[0]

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
        """Terminate and free the instance (the layer's rules: the library stays mapped)."""
        self.instance.close()

    def free(self):
        """Free the instance without fmi2Terminate (as after an error)."""
        self.instance.free()
