"""The version-neutral slave contract: what the master asks of one instantiated co-simulation
FMU, whatever its FMI version, and the named statuses of its calls.

The bindings (instance.Instance for FMI 2.0, fmi3_instance.Instance3 for FMI 3.0) are its
implementations; slaves.instantiate picks one by the FMU's fmiVersion.  Every binding has

* `info` (model_description.FmuInfo), `name`, `messages` [(status name, text)], `fatal`;
* `setup(start, stop, parameters)`, `enter_initialization(start, stop)`;
* `set_value(name, value)`, `get_value(name)` (any type, by variable name);
* `raw`: `c` and the hot path's C calls, FMI 2.0-shaped whatever the version:
  `do_step(c, t, h, no_prior)`, `get_real/set_real(c, vrs, n, values)` on Float64 (FMI 2.0
  Real) variables, `get_state/set_state/free_state`; `raw.abi` says which C ABI is behind it;
* `ended(t)`: asked after a step returned DISCARD: the time at which the FMU ended the
  simulation, or None if the discard is a failure (each binding applies its version's rule);
* `get_state/set_state/free_state`, `close()`, `free()`, `call_name(fmi2 name)`.
"""
import enum

from .errors import FmuError


class Status(enum.IntEnum):
    """fmi2Status / fmi3Status (the same values in both versions)."""
    OK = 0
    WARNING = 1
    DISCARD = 2
    ERROR = 3
    FATAL = 4
    PENDING = 5          # FMI 2.0 asynchronous doStep only


#: status names by value, as messages and Instance.messages spell them
STATUS = tuple(s.name.lower() for s in Status)


def status_name(status):
    return STATUS[status] if isinstance(status, int) and 0 <= status < len(STATUS) else str(status)


class Slave:
    """What the bindings share: the FMU's logged messages and the errors built from them."""

    #: the FMI version's C names of the master's generic calls (FMI 2.0 spells them itself)
    CALL_NAMES = {}
    #: what `ended` reads, for the run's warning
    END_SIGNAL = "fmi2Terminated"

    def call_name(self, what):
        return self.CALL_NAMES.get(what, what)

    def _log(self, status, text):
        self.messages.append((status_name(status), text))

    def _reason(self, prefix):
        """`prefix` plus the FMU's own reason: its last logged error that is not a generic
        wrapper message (pythonfmu adds 'Fatal py exception ...' after the block's own line)."""
        bad = [" ".join(m.split()) for s, m in self.messages if s in ("discard", "error", "fatal")]
        specific = [m for m in bad if not m.startswith("Fatal py exception")]
        reason = (specific or bad or [None])[-1]
        return f"{prefix}: {reason}" if reason else prefix

    def _calling(self, what):
        """Called before each life-cycle call (`what`: 'fmi2Terminate'); a supervised child's
        instances note it where the supervisor can read it if the call never returns."""

    def status_error(self, what, status, time=None):
        """FmuError for a raw call `what` that returned `status`."""
        if status == Status.FATAL:
            self.fatal = True
        at = "" if time is None else f" at t={time:.6g} s"
        return FmuError(self._reason(f"{self.name} ({self.info.path.name}): "
                                     f"{self.call_name(what)}{at} returned {status_name(status)}"))

    def call(self, what, fn, *args):
        """Call an fmpy method; FmuError with the FMU's logged reason on failure."""
        self._calling(what)
        try:
            return fn(*args)
        except Exception as exc:
            status = getattr(exc, "status", None)
            if status == Status.FATAL:
                self.fatal = True
            label = status_name(status) if isinstance(status, int) else "failed"
            raise FmuError(self._reason(f"{self.name} ({self.info.path.name}): {what} returned "
                                        f"{label}")) from None

    # ---------------------------------------------------------------- the end of an instance
    def close(self):
        """Terminate and free the instance; safe to call twice."""
        if not self._freed and not self.fatal:
            self._calling(self.call_name("fmi2Terminate"))
            try:
                self.fmu.terminate()
            except Exception:
                pass
        self.free()

    def free(self):
        """Free the instance (FreeInstance, without Terminate); safe to call twice.  Never
        dlclose: unloading the library (fmpy's freeInstance also does) can leave Python
        objects pointing into unmapped code of a Python-based FMU and crash the interpreter
        later; the mapped library is reused by the next load.  After Fatal nothing is called
        (the standard forbids even FreeInstance; pythonfmu crashes later if it is): the
        instance is leaked."""
        if self._freed:
            return
        self._freed = True
        self._forget()
        if self.fatal:
            return
        self._calling(self.call_name("fmi2FreeInstance"))
        try:
            self._free_instance()
        except Exception:
            pass

    def _forget(self):
        """Stop routing the FMU's log messages here (the binding's logger registry)."""

    def _free_instance(self):
        """The binding's FreeInstance call."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
