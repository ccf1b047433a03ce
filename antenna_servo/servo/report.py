"""The servo's report for the master's command line (registered in pyproject.toml as an entry
point of antenna_servo.orchestrator.reports.GROUP): encoder counts as a stimulus unit, the
limit-cycle summary and the Fig. 9 plot, for any system with the servo's encoder or its Fig. 9
outputs."""
from antenna_servo.orchestrator.reports import Report

from . import encoder, figure, summary
from .figure import SIGNALS


def breakaway_psi(system):
    """The motor's break-away pressure [psi]: static friction [ft.lbf] as a differential
    pressure, 12 * STC / V (Hill 1988 Table 1: 53.48 ft.lbf, V = 1.528 in^3/rad -> 420 psi),
    or None without the motor's parameters."""
    stc = encoder.parameter(system, "motor", "static_friction")
    v = encoder.parameter(system, "motor", "displacement")
    return None if stc is None or not v else 12.0 * stc / v


class ServoReport(Report):
    name = "antenna-servo"

    def applies(self, system):
        return (encoder.counts_per_rev(system) is not None
                or any(name in system.system_outputs for name, _ in SIGNALS))

    def units(self, system):
        return encoder.units(system)

    def summary(self, system, result):
        return summary.lines(result)

    def plot(self, system, result, path, title=None):
        return figure.figure_9(result, path, title=title, breakaway_psi=breakaway_psi(system),
                               count_angle=encoder.count_angle(system))
