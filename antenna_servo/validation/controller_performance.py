"""Position-loop performance of the two controller designs: linear predictions and full runs.

Metrics (encoder angle theta_E against the command R):
  bandwidth [rad/s]        -3 dB of R -> theta_E, linear sampled loop (position_loop)
  step 0.01 deg            overshoot [%], settling [s] to +-2 % (linear) and, in the full
                           nonlinear model (friction, quantizers), to +-2 % and +-5 % (the
                           2 % band is 0.6 count: the friction limit cycle never stays inside)
  ramp 0.004 / 0.25 deg/s  max |R - theta_E| [deg] over the second half of a 20 s ramp
"""
from . import cases, controller_design, cosim_loop, metrics, position_loop, reference_model

STEP_DEG = 0.01
RAMPS = (0.004, 0.25)
DURATION = 20.0


def designs(gains=None):
    """{"pid": controller settings, "lqg": controller settings} from the gains file."""
    g = gains or controller_design.load_gains()
    pid = g["pid"]
    ss = g["state_space"]
    return {"pid": cases.pid_controller(pid["kp"], pid["ki"], pid["kd"]),
            "lqg": cases.state_space_controller(ss["A"], ss["B"], ss["C"], ss["D"])}


def law_matrices(ctrl):
    if ctrl["mode"] == 0:
        return controller_design.pid_matrices(ctrl["kp"], ctrl["ki"], ctrl["kd"])
    return ctrl["a"], ctrl["b"], ctrl["c"], ctrl["d"]


def step_case(ctrl, duration=DURATION):
    return cases.Case("step_0.01deg", cases.Command(step_deg=STEP_DEG), duration, controller=ctrl)


def ramp_case(ctrl, rate, duration=DURATION):
    return cases.Case(f"ramp_{rate}", cases.Command(ramp_deg_per_s=rate), duration,
                      controller=ctrl)


def evaluate(ctrl, simulate=reference_model.simulate, duration=DURATION):
    """{"linear": ..., "full": ...} for one controller (full = `simulate`, reference by default)."""
    lin = position_loop.linear_metrics(*law_matrices(ctrl), step_deg=STEP_DEG, duration=duration)
    r = simulate(step_case(ctrl, duration))
    full = {"step_2pct": metrics.step(r, STEP_DEG, 0.02), "step_5pct": metrics.step(r, STEP_DEG, 0.05)}
    for rate in RAMPS:
        full[f"ramp_{rate}"] = metrics.tracking(simulate(ramp_case(ctrl, rate, duration)),
                                                duration / 2)
    return {"linear": lin, "full": full}


def cosim_step(ctrl, duration=8.0, h=1e-3):
    """The 0.01 deg step through the FMUs (controller FMU loaded with this law's parameters)."""
    return cosim_loop.simulate(step_case(ctrl, duration), h)
