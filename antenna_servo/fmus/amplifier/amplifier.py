"""FMU: rate-loop amplifier (limiters, tachometer filter, compensation, valve driver)."""
from fmu_glue import ServoSlave
from amplifier_circuit import AZIMUTH, Amplifier

DESCRIPTIONS = {
    "k_c": ("1", "Summing-junction gain [derived: (R65+R66)/R15 from the paper's resistor values]"),
    "limiter_gain": ("1", "Acceleration amplifier gain 1+R33/R32 [paper]"),
    "limiter_time_constant": ("s", "Limiter integrator R_IN*C24 [paper]"),
    "acceleration_clamp": ("V", "Zener clamp of the acceleration amplifier [paper]"),
    "rate_clamp": ("V", "Rate limit at V_RL, 0.25 deg/s [paper]"),
    "tach_gain": ("V.s/rad", "Average-tachometer voltage per motor rad/s [paper]"),
    "tach_pole": ("rad/s", "Tachometer filter pole [paper: Fig. 3 464; appendix AZ 1006] (EL 1163 is derived: the el set says how)"),
    "comp_gain": ("1", "Lead network x compensation high-frequency gain [paper: Fig. 3 16*0.4494; "
                       "appendix AZ 7.61] (EL 7.770 is derived: the el set says how)"),
    "comp_zero_1": ("rad/s", "Lead network zero [paper: 5.0]"),
    "comp_zero_2": ("rad/s", "Compensation amplifier zero [paper: Fig. 3 4.4; appendix 4.47]"),
    "comp_pole_1": ("rad/s", "Compensation amplifier pole [paper: Fig. 3 0.24; appendix 0.238]"),
    "comp_pole_2": ("rad/s", "Lead network pole [paper: Fig. 3 80; appendix AZ 82.4, EL 84.01]"),
    "driver_gain": ("mA/(V.s)", "Valve driver transconductance numerator [paper: Fig. 3 1200; appendix 1217]"),
    "driver_pole": ("rad/s", "Valve driver pole [paper: Fig. 3 300; appendix 303]"),
    "current_limit": ("mA", "Valve current limit [assumed: rated current]"),
}


class AmplifierFMU(ServoSlave):
    """Continuous block; its fast poles (520 rad/s, the tachometer and driver poles) are integrated
    exactly inside.  Defaults: the report's Fig. 3 simulation set (amplifier_circuit.FIG3)."""

    STEP_KIND = "continuous"
    STEP_PARAMETER = "max_step"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.modelName = "amplifier"
        self.description = "70-m antenna rate-loop amplifier (Hill 1988, Fig. 3)"
        self.input("rate_command_voltage", 0.0, "V", "Rate command V_RC from the DAC")
        self.input("motor_rate", 0.0, "rad/s", "Hydraulic motor shaft rate (tachometers)")
        self.output("valve_current", "mA", "Servovalve coil current")
        self.output("tach_voltage", "V", "Average-tachometer node voltage V_AT")
        self.output("limiter_voltage", "V", "Rate/acceleration limiter output V_RL")
        for name, value in AZIMUTH.items():
            unit, text = DESCRIPTIONS[name]
            check = "nonnegative" if name.startswith("comp_") else "positive"
            self.parameter(name, value, unit, text, check)
        self.max_step_parameter()

    def build_model(self):
        return Amplifier(**{name: self.params[name] for name in AZIMUTH})

    def advance(self, t, h):
        self.model.step(self.rate_command_voltage, self.motor_rate, h)

    def update_outputs(self):
        m = self.model
        self.valve_current = m.valve_current
        self.tach_voltage = m.tach_voltage
        self.limiter_voltage = m.limiter_voltage
