"""FMU: the 50 ms digital position controller (PID or estimator/state feedback).

Its default gains are the project's design, controller_gains.json beside this file (written on
purpose by `python -m antenna_servo.validation.controller_design --write`), which the build bundles
into the FMU's resources:
the PID equivalent (mode 0, the default) and the LQG estimator/state-feedback law as
A, B, C, D, G, F (mode 1).
"""
import json
import math
from pathlib import Path

import numpy as np

from fmu_glue import ServoSlave
from controller_law import PID, STATES, COUNTS_PER_REV, PositionController, pid_state_space

# Fallback PID gains (deg/s per deg, per deg.s, s) if the design file is missing: the design's
# values.  With them the AZ servo, linearly stable without friction, limit-cycles with it
# (+-440 psi, +-1 count, ~4.5 s) after a 3-count step.
KP, KI, KD = 1.0, 1.0, 0.0
PERIOD = 0.05
GAINS_FILE = "controller_gains.json"


def design_defaults(resources):
    """(kp, ki, kd, {"A": .., "B": .., "C": .., "D": .., "G": .., "F": ..}) of the bundled design."""
    path = Path(resources or ".") / GAINS_FILE
    if not path.is_file():
        a, b, c, d = pid_state_space(KP, KI, KD, PERIOD)
        return KP, KI, KD, {"A": a, "B": b, "C": c, "D": d,
                            "G": np.zeros((STATES, 1)), "F": np.zeros((2, 1))}
    gains = json.loads(path.read_text())
    pid, ss = gains["pid"], gains["state_space"]
    return pid["kp"], pid["ki"], pid["kd"], {k: np.array(ss[k], dtype=float) for k in "ABCDGF"}


class Controller(ServoSlave):
    """Position loop sampled on its own clock: at a sample instant the rate command
    feeds through from this instant's encoder reading and command; between
    samples it is held."""

    STEP_KIND = "sampled"
    STEP_PARAMETER = "sample_period"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.modelName = "controller"
        self.description = "70-m antenna axis position controller (Hill 1988, eqs. 1-5)"
        self.input("encoder_counts", 0.0, "count", "Axis encoder reading Y (2^20 counts per revolution)")
        self.input("position_command", 0.0, "rad", "Axis position command R")
        feed = ("encoder_counts", "position_command")
        self.output("rate_command", "deg/s", "Axis rate command U", feed, getter=self._get_rate_command)
        self.output("position_estimate", "rad", "Position estimate E2", feed, getter=self._get_estimate)
        self.parameter("mode", PID, "1", "Control law: 0 = PID equivalent, 1 = state space (A, B, C, D)",
                       check="nonnegative", integer=True)
        self.parameter("sample_period", PERIOD, "s", "Sample period T [paper: 50 ms]", "positive")
        self.parameter("counts_per_rev", float(COUNTS_PER_REV), "count",
                       "Encoder counts per revolution [paper: 2^20]", "positive")
        self.parameter("rate_limit", 0.25, "deg/s", "Rate command limit [paper: 0.25 deg/s]", "positive")
        kp, ki, kd, matrices = design_defaults(kwargs.get("resources"))
        self.parameter("kp", kp, "1/s", "PID proportional gain (deg/s per deg) [design]", "nonnegative")
        self.parameter("ki", ki, "1/s2", "PID integral gain (deg/s per deg.s) [design]", "nonnegative")
        self.parameter("kd", kd, "1", "PID derivative gain on the measurement (deg/s per deg/s) [design]",
                       "nonnegative")
        for name, m in matrices.items():
            text = (f"State-space matrix {name} (deg-based units) [design: LQG]" if name in "ABCD" else
                    f"Rate-limit feedback {name} (G = [I-LH]Gamma, F = [-KG; HG]; 0 = none)")
            for (i, j), v in np.ndenumerate(m):
                self.parameter(f"{name}[{i + 1},{j + 1}]", float(v), "1", text)
        self._period_ns = round(PERIOD * 1e9)
        self._tick = 0
        self._held = (0.0, 0.0)

    def matrix(self, name, rows, cols):
        return [[self.params[f"{name}[{i + 1},{j + 1}]"] for j in range(cols)] for i in range(rows)]

    def build_model(self):
        p = self.params
        law = PositionController(p["mode"], p["sample_period"], p["kp"], p["ki"], p["kd"],
                                 p["rate_limit"], self.matrix("A", STATES, STATES),
                                 self.matrix("B", STATES, 3), self.matrix("C", 2, STATES),
                                 self.matrix("D", 2, 3), p["counts_per_rev"],
                                 self.matrix("G", STATES, 1), self.matrix("F", 2, 1))
        self._period_ns = round(p["sample_period"] * 1e9)
        if self._period_ns <= 0:
            raise ValueError(f"parameter 'sample_period' = {p['sample_period']!r} is below 1 ns")
        self._tick = round(self.start_time * 1e9)
        self._held = (0.0, 0.0)
        return law

    def _at_sample(self):
        return self._tick % self._period_ns == 0

    def _now(self):
        if self.model is None:
            return (0.0, 0.0)
        if self._tick % self._period_ns == 0:       # _at_sample(), inlined: read every step
            return self.model.output(self.encoder_counts, self.position_command)
        return self._held

    def _get_rate_command(self):
        return self._now()[0]

    def _get_estimate(self):
        return math.radians(self._now()[1])

    def advance(self, t, h):
        end = round((t + h) * 1e9)
        law, period = self.model, self._period_ns
        if self._tick % period == 0:                # _at_sample()
            self._held = law.commit(self.encoder_counts, self.position_command)
        # Further sample instants inside a long step see the held inputs.
        k = self._tick // period + 1
        while k * period < end:
            self._held = law.commit(self.encoder_counts, self.position_command)
            k += 1
        self._tick = end

    def get_model_state(self):
        return {"law": self.model.get_state(), "tick": self._tick, "held": list(self._held)}

    def set_model_state(self, s):
        self.model.set_state(s["law"])
        self._tick = s["tick"]
        self._held = tuple(s["held"])
