"""Errors of the host-side FMI layer, each with its own process exit code.

Every error carries a one-line message that names the file, element or variable at fault.
`HostError` is the base of every error a host program built on this layer reports: the
master's own errors (orchestrator/errors.py) subclass it, so one `except HostError` and one
table of exit codes cover both.  A run that fails mid-way attaches its partial result
(``error.result``).
"""


class HostError(Exception):
    """Base class: a problem with the user's input or the simulated system."""

    exit_code = 1
    #: partial result of a run that failed mid-way (None before the run started)
    result = None

    def __str__(self):
        from .archive import public     # name a package's member, not its temporary copy
        from .text import one_line      # one printable line, whatever the names hold
        return one_line(public(super().__str__()))


class FileMissingError(HostError):
    """A .ssp/.ssd/.ssv/.ssm/.fmu/.csv file that does not exist."""
    exit_code = 3


class CorruptFileError(HostError):
    """A file that is not a valid zip, not well-formed XML, or fails the SSP/FMI schema, or
    holds a value no run can use (a non-finite or absurd transformation factor or offset)."""
    exit_code = 4


class UnsafeArchiveError(HostError):
    """A zip entry that would land outside the extraction folder (absolute, '..', link)."""
    exit_code = 5


class UnknownReferenceError(HostError):
    """An unknown component, connector, variable or parameter named in the input."""
    exit_code = 6


class MismatchError(HostError):
    """A type, causality or unit mismatch (connections, parameters, swapped blocks)."""
    exit_code = 7


class StepError(HostError):
    """A communication step that breaks a block's declared constraint."""
    exit_code = 8


class FmuError(HostError):
    """An FMU call that returned discard/error/fatal (the FMU's logged reason is included)."""
    exit_code = 10


class UnsupportedError(HostError):
    """A valid FMI or SSP feature the hosts here do not implement (named in the message)."""
    exit_code = 13


class LimitError(HostError):
    """A request beyond a documented bound (memory for the kept rows, run length, schedule
    length); the message gives the estimate and the bound."""
    exit_code = 15


class StimulusError(HostError):
    """A stimulus specification or data file (CSV table) that cannot be used."""
    exit_code = 12


class CacheError(HostError):
    """An archive cache folder that is not safe to run code from: owned by another user, or
    writable by others (cache.py)."""
    exit_code = 17
