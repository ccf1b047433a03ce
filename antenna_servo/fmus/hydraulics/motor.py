"""FMU: hydraulic motor (4 motors lumped) with Hill's sampled friction."""
from fmu_glue import ServoSlave
from motor_dynamics import AZIMUTH, Motor

DESCRIPTIONS = {
    "displacement": ("in3/rad", "Motor displacement V, 4 motors [paper]", "positive"),
    "compressibility": ("in3/psi", "Hydraulic compressibility C [paper]", "positive"),
    "leakage": ("in3/(s.psi)", "Leakage/valve pressure coefficient D [derived: 0.60 1/s x C, the paper's D/C read as the leakage]",
                "nonnegative"),
    "inertia": ("ft.lbf.s2", "Motor inertia J_M, 4 motors [paper: AZ 1.00, EL 0.664]", "positive"),
    "coulomb_friction": ("ft.lbf", "Coulomb friction FRC, 350 psi equivalent [paper]", "nonnegative"),
    "static_friction": ("ft.lbf", "Static friction STC, 420 psi equivalent [paper]", "nonnegative"),
    "friction_interval": ("s", "Friction block sample interval [paper: 0.005 s]", "positive"),
    "gear_ratio": ("1", "Gear ratio motor:axis [paper: 28730]", "positive"),
    "bias_torque": ("ft.lbf", "Constant bias torque at the motor shaft, loading positive rotation "
                              "[paper: 150 psi = 19.1 ft.lbf on DSS-14; default 0]", "finite"),
}


class MotorFMU(ServoSlave):
    STEP_KIND = "continuous"
    STEP_PARAMETER = "max_step"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.modelName = "motor"
        self.description = "70-m antenna hydraulic motor with friction (Hill 1988, Fig. 6)"
        self.input("flow", 0.0, "in3/s", "No-load valve flow Q")
        self.input("load_torque", 0.0, "ft.lbf", "Structure reaction torque at the motor shaft T_R")
        self.output("motor_rate", "rad/s", "Motor shaft rate")
        self.output("bullgear_rate", "rad/s", "Motor rate divided by the gear ratio")
        self.output("pressure", "psi", "Differential pressure")
        self.output("friction_torque", "ft.lbf", "Friction torque at the motor shaft")
        self.output("stuck", "", "Shaft held by static friction", boolean=True)
        for name, value in AZIMUTH.items():
            unit, text, check = DESCRIPTIONS[name]
            self.parameter(name, value, unit, text, check)
        self.max_step_parameter()

    def build_model(self):
        motor = Motor(**{name: self.params[name] for name in AZIMUTH})
        motor.tick = round(self.start_time * 1e9)
        return motor

    def advance(self, t, h):
        self.model.step(self.flow, self.load_torque, h)

    def update_outputs(self):
        m = self.model
        self.motor_rate = m.rate
        self.bullgear_rate = m.rate / m.gear_ratio
        self.pressure = m.pressure
        self.friction_torque = m.friction_torque(self.load_torque)
        self.stuck = m.stuck
