"""Errors the orchestrator reports, each with its own process exit code.

Every error carries a one-line message that names the file, element or
variable at fault.  The command line prints that line (no traceback unless
--debug) and exits with the class's ``exit_code``, so scripts can tell the
cases apart.  A run that fails mid-way attaches the partial result
(``error.result``) and the CSV written so far stays on disk.

The errors of the FMI layer underneath (files, archives, references, units, steps,
FMU calls, limits) are the master's too: they are named here so that this module is the
master's complete table of exit codes.
"""
from ..fmi.errors import (CacheError, CorruptFileError, FileMissingError, FmuError, HostError,  # noqa: F401
                          LimitError, MismatchError, StepError, StimulusError,
                          UnknownReferenceError, UnsafeArchiveError, UnsupportedError)

#: base class of every error the master reports (the FMI layer's included)
OrchestratorError = HostError


class AlgebraicLoopError(OrchestratorError):
    """A cycle of direct-feedthrough couplings (cannot be ordered for Gauss-Seidel)."""
    exit_code = 9


class NonFiniteError(OrchestratorError):
    """An FMU output that became NaN or infinite during the run."""
    exit_code = 11


class OptionError(OrchestratorError):
    """A run option with a value that cannot be used (not finite, out of range); the same
    code as a command-line usage error."""
    exit_code = 2


class OutputError(OrchestratorError):
    """An output file that cannot be written, or that another run is writing."""
    exit_code = 14


class RunTimeoutError(OrchestratorError):
    """The run's wall-clock limit (--timeout) was reached."""
    exit_code = 16


class FmuCrashError(OrchestratorError):
    """An FMU call crashed the process the FMUs run in (a segmentation fault, an abort)."""
    exit_code = 18


class FmuExitError(OrchestratorError):
    """An FMU call ended the process the FMUs run in (exit(), even exit(0))."""
    exit_code = 19


class FmuMemoryError(OrchestratorError):
    """The process the FMUs run in took more memory than allowed (--fmu-memory)."""
    exit_code = 20


class InterruptedRun(OrchestratorError):
    """The run was interrupted (Ctrl-C, SIGTERM); what was recorded is kept."""
    exit_code = 130


#: exit code for an interrupted run (Ctrl-C), as shells use for SIGINT
INTERRUPTED_EXIT_CODE = 130
