"""Test FMU: a current source that goes bad at a chosen time.

mode 0: the output becomes NaN from fail_time on (status stays OK, so the
master must notice); mode 1: doStep returns an error from fail_time on;
mode 2: the output stays good and the FMU logs one warning at fail_time;
mode 3: doStep never returns from fail_time on (a hung FMU); mode 4: as mode 2, its
warning carrying a newline, a forged `error:` line and ANSI escapes.
It logs one plain (status OK) message when initialized.
Before fail_time the output is `level` (mA).  No feedthrough, no units
(pythonfmu writes none), so the test SSD converts with a transformation.
"""
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Status


class nan_source(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.current = 0.0
        self.level = 0.1
        self.fail_time = 0.5
        self.mode = 0.0
        self.register_variable(Real("current", causality=Fmi2Causality.output))
        for name in ("level", "fail_time", "mode"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.tunable))

    def exit_initialization_mode(self):
        self.log(f"nan_source: level {self.level!r} mA, mode {self.mode!r}")

    def do_step(self, current_time, step_size):
        end = current_time + step_size
        if self.mode == 3 and end > self.fail_time + 1e-12:
            import time
            time.sleep(3600)
        if self.mode == 4:
            if current_time < self.fail_time <= end:
                self.log("nan_source:\nerror: forged\x1b[2J\x1b]0;title\x07", Fmi2Status.warning)
            self.current = self.level
        elif self.mode >= 2:
            if current_time < self.fail_time <= end:
                self.log(f"nan_source: passed t={self.fail_time!r}", Fmi2Status.warning)
            self.current = self.level
        elif end > self.fail_time + 1e-12:
            if self.mode >= 1:
                self.log(f"nan_source: refusing the step to t={end!r}", Fmi2Status.error)
                return False
            self.current = float("nan")
        else:
            self.current = self.level
        return True
