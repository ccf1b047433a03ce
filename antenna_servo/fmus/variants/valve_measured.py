"""FMU: a hardware-tuned servovalve variant (second-order roll-off, tabulated flow curve).

Drop-in replacement for the valve block: same inputs, outputs and units.
"""
from fmu_glue import ServoSlave
from valve_measured_flow import CURRENTS, DEFAULTS, MeasuredValve


class MeasuredValveFMU(ServoSlave):
    STEP_KIND = "continuous"
    STEP_PARAMETER = "max_step"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.modelName = "valve_measured"
        self.description = "Servovalve with second-order roll-off and a measured flow curve"
        self.input("valve_current", 0.0, "mA", "Valve coil current")
        self.output("flow", "in3/s", "No-load volumetric flow")
        self.output("spool_current", "mA", "Spool position after roll-off and hysteresis, in mA")
        self.parameter("rolloff_frequency", DEFAULTS["rolloff_frequency"], "rad/s",
                       "Roll-off natural frequency [assumed test-stand fit]", "positive")
        self.parameter("rolloff_damping", DEFAULTS["rolloff_damping"], "1",
                       "Roll-off damping ratio [assumed test-stand fit]", "positive")
        self.parameter("hysteresis", 0.0, "mA", "Hysteresis full width", "nonnegative")
        self.parameter("deadband", 0.0, "mA", "Deadband full width", "nonnegative")
        self.parameter_array("table_current", DEFAULTS["table_current"], "mA",
                             "Flow table: coil current breakpoint")
        self.parameter_array("table_flow", DEFAULTS["table_flow"], "in3/s",
                             "Flow table: no-load flow at the breakpoint")
        self.max_step_parameter()

    def build_model(self):
        p = self.params
        n = len(CURRENTS)
        return MeasuredValve(p["rolloff_frequency"], p["rolloff_damping"], p["hysteresis"],
                             p["deadband"], self.array("table_current", n), self.array("table_flow", n))

    def advance(self, t, h):
        self.model.step(self.valve_current, h)

    def update_outputs(self):
        self.flow = self.model.flow
        self.spool_current = self.model.spool
