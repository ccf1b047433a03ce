"""FMU: flexible structure with gearbox, flexible modes, pedestal/alidade and encoder."""
from fmu_glue import ServoSlave
from structure_dynamics import (AZIMUTH, BULLGEAR, ENCODER, ENCODER_RATE, IRA, N_BASE, N_MODES,
                                REACTION, Structure)

SCALARS = {
    "gear_ratio": ("1", "Gear ratio motor:axis [paper]", "positive"),
    "gear_stiffness": ("ft.lbf/rad", "Gearbox stiffness K_G [paper: AZ 2.1654e11, EL 3.0759e11]", "positive"),
    "bullgear_inertia": ("ft.lbf.s2", "Residual (bull-gear) inertia J_B [paper]", "positive"),
    "axis_damping": ("ft.lbf.s/rad", "Axis damping B, 1000 psi per deg/s [paper]", "nonnegative"),
    "modal_damping": ("1", "Modal damping ratio of the flexible modes [assumed 0]", "fraction"),
    "base_damping": ("1", "Damping ratio of the pedestal/alidade modes [assumed 0]", "fraction"),
    "counts_per_rev": ("count", "Encoder counts per revolution [paper: 2^20]", "positive"),
    "axis_coulomb_friction": ("ft.lbf", "Axis-side Coulomb friction at the bull gear [paper: "
                                        "distribution unknown, all lumped at the motor; default 0]",
                              "nonnegative"),
}
ARRAYS = {
    "mode_stiffness": ("ft.lbf/rad", "Flexible-mode stiffness K_i [paper]", "positive"),
    "mode_frequency_squared": ("rad2/s2", "Flexible-mode squared frequency [paper]", "positive"),
    "ira_coefficient": ("1", "IRA transformation coefficient a_i [paper]", "finite"),
    "base_inertia": ("ft.lbf.s2", "Pedestal (AZ) / alidade (EL) modal inertia [paper]", "positive"),
    "base_frequency_squared": ("rad2/s2", "Pedestal/alidade squared frequency [paper]", "positive"),
}
SIZES = {"mode_stiffness": N_MODES, "mode_frequency_squared": N_MODES, "ira_coefficient": N_MODES,
         "base_inertia": N_BASE, "base_frequency_squared": N_BASE}


class StructureFMU(ServoSlave):
    STEP_KIND = "continuous"
    STEP_PARAMETER = "max_step"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.modelName = "structure"
        self.description = "70-m antenna structure, pedestal/alidade and encoder (Hill 1988, Figs. 7-8)"
        self.input("motor_rate", 0.0, "rad/s", "Hydraulic motor shaft rate")
        self.input("disturbance_torque", 0.0, "ft.lbf", "External torque at the axis (e.g. wind)")
        self.output("bullgear_angle", "rad", "Bull-gear angle theta_B (inertial)")
        self.output("encoder_angle", "rad", "Encoder angle theta_E (relative to the base)")
        self.output("ira_angle", "rad", "IRA (autocollimator) angle (inertial)")
        self.output("reaction_torque", "ft.lbf", "Gearbox reaction torque reflected to the motor")
        self.output("encoder_rate", "rad/s", "Encoder (axis) rate relative to the base")
        self.output("encoder_counts", "count", "Encoder reading, 2^20 counts per revolution")
        for name, (unit, text, check) in SCALARS.items():
            self.parameter(name, AZIMUTH[name], unit, text, check)
        for name, (unit, text, check) in ARRAYS.items():
            self.parameter_array(name, AZIMUTH[name], unit, text, check)
        self.max_step_parameter()

    def build_model(self):
        p = {name: self.params[name] for name in SCALARS}
        p.update({name: self.array(name, SIZES[name]) for name in ARRAYS})
        return Structure(**p)

    def advance(self, t, h):
        self.model.step(self.motor_rate, self.disturbance_torque, h)

    def update_outputs(self):
        y = self.model.output_values()
        self.bullgear_angle = y[BULLGEAR]
        self.encoder_angle = angle = y[ENCODER]
        self.ira_angle = y[IRA]
        self.reaction_torque = y[REACTION]
        self.encoder_rate = y[ENCODER_RATE]
        self.encoder_counts = self.model.encoder_counts(angle)
