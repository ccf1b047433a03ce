"""Co-simulation master for SSP 1.0 and 2.0 systems of FMI 2.0 and 3.0 co-simulation FMUs.

Python API (the command line, `python -m antenna_servo.orchestrator`, is a thin layer over it):

    system = orchestrator.load(path, parameter_set=None, swaps=None, parameters=None)
    system.plan(step=None)                 # the negotiated schedule
    result = system.run(stop_time, inputs=..., algorithm="gauss-seidel", csv=...)

See execution.RunOptions for the run's arguments, system.py for loading, docs/orchestrator.md for
the conventions.
"""
from .errors import OrchestratorError
from .results import Result
from .system import System, load

__all__ = ["load", "System", "Result", "OrchestratorError"]
