"""FMU: hydraulic servovalve (roll-off, hysteresis, deadband, flow gain)."""
from fmu_glue import ServoSlave
from valve_flow import AZIMUTH, Valve


class ValveFMU(ServoSlave):
    STEP_KIND = "continuous"
    STEP_PARAMETER = "max_step"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.modelName = "valve"
        self.description = "70-m antenna hydraulic servovalve (Hill 1988, Fig. 4)"
        self.input("valve_current", 0.0, "mA", "Valve coil current")
        self.output("flow", "in3/s", "No-load volumetric flow")
        self.output("spool_current", "mA", "Spool position after roll-off and hysteresis, in mA")
        self.parameter("flow_gain", AZIMUTH["flow_gain"], "in3/(s.mA)", "Flow gain K_V [paper]", "positive")
        self.parameter("rolloff_time_constant", AZIMUTH["rolloff_time_constant"], "s",
                       "Frequency roll-off lag [assumed 1/200 s]", "positive")
        self.parameter("hysteresis", AZIMUTH["hysteresis"], "mA",
                       "Hysteresis full width [assumed; 0 = the paper's linear valve]", "nonnegative")
        self.parameter("deadband", AZIMUTH["deadband"], "mA",
                       "Deadband full width [assumed; 0 = the paper's linear valve]", "nonnegative")
        self.max_step_parameter()

    def build_model(self):
        return Valve(**{name: self.params[name] for name in AZIMUTH})

    def advance(self, t, h):
        self.model.step(self.valve_current, h)

    def update_outputs(self):
        self.flow = self.model.flow
        self.spool_current = self.model.spool
