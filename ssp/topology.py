"""The servo's system structure (model spec, signal chain of the paper's Fig. 1).

These names are conventions other parts of the project rely on (the
orchestrator reads the SSD by them): keep them as they are.
"""

SYSTEM_NAME = "antenna_servo"
SSD_NAME = "SystemStructure.ssd"
FMU_TYPE = "application/x-fmu-sharedlibrary"

# Components in signal-chain order; each is resources/<name>.fmu in the package.
COMPONENTS = ("controller", "dac", "amplifier", "valve", "motor", "structure")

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
    "axis_rate": ("structure", "encoder_rate", "rad/s"),
    "valve_current": ("amplifier", "valve_current", "mA"),
    "rate_command": ("controller", "rate_command", "deg/s"),
    "encoder_angle": ("structure", "encoder_angle", "rad"),
}

# Parameter sets shipped in resources/; the first is bound by default.
PARAMETER_SETS = ("az", "el")
DEFAULT_SET = "az"

START_TIME = 0.0
STOP_TIME = 40.0

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}
OSP_ANNOTATION = "com.opensimulationplatform"
STEP_ANNOTATION = "org.antenna-servo.step-constraints"


def ssv_path(set_name):
    return f"resources/{set_name}.ssv"


def engine_ssd_path(set_name):
    """Engine variant of the SSD for one parameter set (see writer.ssd)."""
    return f"resources/engines/{set_name}/{SSD_NAME}"


def fmu_path(component):
    return f"resources/{component}.fmu"
