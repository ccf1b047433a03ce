"""Errors the orchestrator reports, each with its own process exit code.

Every error carries a one-line message that names the file, element or
variable at fault.  The command line prints that line (no traceback unless
--debug) and exits with the class's ``exit_code``, so scripts can tell the
cases apart.  A run that fails mid-way attaches the partial result
(``error.result``) and the CSV written so far stays on disk.
"""


class OrchestratorError(Exception):
    """Base class: a problem with the user's input or the simulated system."""

    exit_code = 1
    #: partial Result of a run that failed mid-way (None before the run started)
    result = None

    def __str__(self):
        from .archive import public     # name a package's member, not its temporary copy
        return public(super().__str__())


class FileMissingError(OrchestratorError):
    """A .ssp/.ssd/.ssv/.ssm/.fmu/.csv file that does not exist."""
    exit_code = 3


class CorruptFileError(OrchestratorError):
    """A file that is not a valid zip, not well-formed XML, or fails the SSP/FMI schema, or
    holds a value no run can use (a non-finite or absurd transformation factor or offset)."""
    exit_code = 4


class UnsafeArchiveError(OrchestratorError):
    """A zip entry that would land outside the extraction folder (absolute, '..', link)."""
    exit_code = 5


class UnknownReferenceError(OrchestratorError):
    """An unknown component, connector, variable or parameter named in the input."""
    exit_code = 6


class MismatchError(OrchestratorError):
    """A type, causality or unit mismatch (connections, parameters, swapped blocks)."""
    exit_code = 7


class StepError(OrchestratorError):
    """A communication step that breaks a block's declared constraint."""
    exit_code = 8


class AlgebraicLoopError(OrchestratorError):
    """A cycle of direct-feedthrough couplings (cannot be ordered for Gauss-Seidel)."""
    exit_code = 9


class FmuError(OrchestratorError):
    """An FMU call that returned discard/error/fatal (the FMU's logged reason is included)."""
    exit_code = 10


class NonFiniteError(OrchestratorError):
    """An FMU output that became NaN or infinite during the run."""
    exit_code = 11


class StimulusError(OrchestratorError):
    """A stimulus specification or input file that cannot be used."""
    exit_code = 12


class UnsupportedError(OrchestratorError):
    """A valid SSP feature this orchestrator does not implement (named in the message)."""
    exit_code = 13


class OptionError(OrchestratorError):
    """A run option with a value that cannot be used (not finite, out of range); the same
    code as a command-line usage error."""
    exit_code = 2


class OutputError(OrchestratorError):
    """An output file that cannot be written, or that another run is writing."""
    exit_code = 14


class LimitError(OrchestratorError):
    """A request beyond a documented bound (memory for the kept rows, run length, schedule
    length); the message gives the estimate and the bound."""
    exit_code = 15


class RunTimeoutError(OrchestratorError):
    """The run's wall-clock limit (--timeout) was reached."""
    exit_code = 16


class InterruptedRun(OrchestratorError):
    """The run was interrupted (Ctrl-C, SIGTERM); what was recorded is kept."""
    exit_code = 130


#: exit code for an interrupted run (Ctrl-C), as shells use for SIGINT
INTERRUPTED_EXIT_CODE = 130
