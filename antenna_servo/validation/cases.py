"""Simulation cases shared by the reference model and the co-simulation.

A case fixes everything both sides need: the axis, every block parameter that
differs from the axis dict, the controller law and its gains, the DAC, the
position command and the stop time.  Angles of the command are in deg here
(converted to rad at the controller interface), times in s.
"""
import math
from dataclasses import dataclass, field, replace

from . import physics

COUNT_DEG = 360.0 / 2 ** 20          # one encoder count [deg]


@dataclass(frozen=True)
class Command:
    """Position command R(t) = step (deg) from step_time plus a ramp (deg/s) from ramp_time."""
    step_deg: float = 0.0
    step_time: float = 0.0
    ramp_deg_per_s: float = 0.0
    ramp_time: float = 0.0

    def __call__(self, t):
        """R(t) [rad]."""
        r = self.step_deg if t >= self.step_time - 1e-12 else 0.0
        if self.ramp_deg_per_s and t > self.ramp_time:
            r += self.ramp_deg_per_s * (t - self.ramp_time)
        return math.radians(r)


def pid_controller(kp=1.0, ki=1.0, kd=0.0):
    """Controller settings of the PID form (gains in deg/s per deg, per deg.s, per deg/s)."""
    cl = physics.module("controller_law")
    a, b, c, d = cl.pid_state_space(kp, ki, kd, 0.05)
    return {"mode": cl.PID, "sample_period": 0.05, "rate_limit": 0.25,
            "counts_per_rev": float(cl.COUNTS_PER_REV), "kp": kp, "ki": ki, "kd": kd,
            "a": a.tolist(), "b": b.tolist(), "c": c.tolist(), "d": d.tolist()}


def state_space_controller(a, b, c, d):
    """Controller settings of the estimator/state-feedback form (matrices in deg units)."""
    cl = physics.module("controller_law")
    s = pid_controller()
    s.update(mode=cl.STATE_SPACE, a=[list(r) for r in a], b=[list(r) for r in b],
             c=[list(r) for r in c], d=[list(r) for r in d])
    return s


@dataclass(frozen=True)
class Case:
    name: str
    command: Command
    stop_time: float
    axis: str = "az"                # parameter set: az, el, az_appendix, fig9, dss14
    controller: dict = field(default_factory=pid_controller)
    dac: dict = field(default_factory=lambda: dict(physics.DAC_DEFAULTS))
    overrides: dict = field(default_factory=dict)     # {block: {parameter: value}}

    def block_parameters(self, block):
        """The block's full parameter dict for this case (axis values plus overrides)."""
        p = physics.axis_parameters(block, self.axis)
        p.update(self.overrides.get(block, {}))
        return p

    def with_(self, **changes):
        return replace(self, **changes)


NO_FRICTION = {"motor": {"coulomb_friction": 0.0, "static_friction": 0.0}}


def limit_cycle_case(stop_time=40.0, controller=None, axis="az", **kw):
    """The paper's Fig. 9 case: a 3-encoder-count position step at t = 0 (AZ unless `axis`
    names another parameter set)."""
    return Case(f"limit_cycle_{axis}", Command(step_deg=3 * COUNT_DEG), stop_time, axis=axis,
                controller=controller or pid_controller(), **kw)


def slew_case(stop_time=12.0, step_deg=1.0, controller=None, **kw):
    """A large AZ step: the axis slews at the 0.25 deg/s rate limit after the 0.2 deg/s^2 ramp-up."""
    return Case("slew_az", Command(step_deg=step_deg), stop_time,
                controller=controller or pid_controller(), **kw)
