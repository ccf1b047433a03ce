"""The servo's system structure (model spec, signal chain of the paper's Fig. 1).

These names are conventions other parts of the project rely on (the
orchestrator reads the SSD by them): keep them as they are.
"""

from ..fmus.blocks import NAMES

SYSTEM_NAME = "antenna_servo"
SSD_NAME = "SystemStructure.ssd"

# Components: the blocks (fmus/blocks.py), in signal-chain order; each is
# resources/<name>.fmu in the package.
COMPONENTS = NAMES

# (start component, start connector, end component, end connector)
CONNECTIONS = (
    ("controller", "rate_command", "dac", "rate_command"),
    ("dac", "voltage", "amplifier", "rate_command_voltage"),
    ("amplifier", "valve_current", "valve", "valve_current"),
    ("valve", "flow", "motor", "flow"),
    ("motor", "motor_rate", "amplifier", "motor_rate"),
    ("motor", "motor_rate", "structure", "motor_rate"),
    ("structure", "reaction_torque", "motor", "load_torque"),
    ("structure", "encoder_counts", "controller", "encoder_counts"),
)

# System connector -> (component, connector, unit).  Outputs: the five panels of Fig. 9.
SYSTEM_INPUTS = {
    "position_command": ("controller", "position_command", "rad"),
    "disturbance_torque": ("structure", "disturbance_torque", "ft.lbf"),
}
SYSTEM_OUTPUTS = {
    "pressure": ("motor", "pressure", "psi"),
    "axis_rate": ("motor", "bullgear_rate", "rad/s"),    # Fig. 9(b): docs/model.md
    "valve_current": ("amplifier", "valve_current", "mA"),
    "rate_command": ("controller", "rate_command", "deg/s"),
    "encoder_angle": ("structure", "encoder_angle", "rad"),
}

# Parameter sets shipped in resources/<name>.ssv; the first is bound by default.
# name -> (axis, {component: table of its physics module replacing the axis table}, description)
# (docs/model.md says why each exists).
PARAMETER_SETS = {
    "az": ("az", {}, "Azimuth axis: Hill 1988 Table 1 AZ values, the Fig. 3 amplifier "
                     "(the report's simulation set), every parameter of every block"),
    "el": ("el", {}, "Elevation axis: Hill 1988 Table 1 EL values, the amplifier from the "
                     "appendix formulas for EL, every parameter of every block"),
    "az_appendix": ("az", {"amplifier": "APPENDIX_AZIMUTH"},
                    "Azimuth axis with the appendix-derived amplifier (1006 rad/s tachometer "
                    "pole, DC rate-loop gain 42.26) instead of Fig. 3"),
    "fig9": ("az", {"amplifier": "LINEAR_AZIMUTH"},
             "The report's Fig. 9 simulation: azimuth, PID equivalent, linear amplifier "
             "(limiters and current clamp out of reach), linear valve"),
    "dss14": ("az", {"motor": "DSS14"},
              "The DSS-14 antenna of Fig. 10: azimuth with the 150 psi bias torque; "
              "axis-side Coulomb friction structure.axis_coulomb_friction (default 0)"),
}
DEFAULT_SET = "az"

START_TIME = 0.0
STOP_TIME = 40.0


def ssv_path(set_name):
    return f"resources/{set_name}.ssv"


def engine_ssd_path(set_name):
    """Engine variant of the SSD for one parameter set (see writer.ssd)."""
    return f"resources/engines/{set_name}/{SSD_NAME}"


def fmu_path(component):
    return f"resources/{component}.fmu"
