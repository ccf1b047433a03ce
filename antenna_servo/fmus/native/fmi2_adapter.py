"""Python side of the native FMI layer (fmi2_python.c): one Adapter per FMU instance.

The native library embeds this file and executes it in a private namespace (it is never
imported, so no module name is shared between the FMUs of one process).  An Adapter
instantiates the FMU's block the way pythonfmu's own binary does (resources folder on
sys.path, module named in resources/slavemodule.txt, the most derived non-abstract pythonfmu
`Fmi2Slave` or servo `ServoBlock` subclass in it, keyword arguments instance_name, resources,
visible) and mirrors its variables in one contiguous buffer the native side reads and writes directly:

* `values`: array('d') indexed by value reference (Real, Integer and Boolean values);
* `dirty`: array('I'), [count, vr, ...] of the variables the host set since the last call;
* `flags`: bytes, one per value reference (type and when it may be set, see below).

Nothing here depends on the FMI version: the FMI 2.0 and FMI 3.0 layers (fmi2_python.c,
fmi3_python.c) share it.  A servo block's variables are its own version-neutral records
(`kind`, causality and variability by name); a plain pythonfmu slave's are pythonfmu's.

Every method returns an FMI status (0 ok .. 4 fatal), plus LOG_PENDING when messages wait in
the slave's log queue (the native side then fetches them with messages()).  An exception is
reported as fmi2Error with its one-line reason; it never escapes to the native side.
"""
import array
import importlib
import inspect
import sys
from pathlib import Path

OK, WARNING, DISCARD, ERROR, FATAL = range(5)
LOG_PENDING = 8

# flags: bits 0-2 the type, then when the host may set the variable
REAL, INTEGER, BOOLEAN, STRING = 1, 2, 3, 4
SET_INIT = 8        # settable when instantiated and in initialization mode
SET_STEP = 16       # settable between steps (inputs, tunable parameters)
REFRESH = 32        # output computed from the inputs: refreshed before a get that follows a set
GET = 64            # has a getter


KINDS = {"real": REAL, "integer": INTEGER, "boolean": BOOLEAN, "string": STRING}


def _is_base(c):
    return (c.__name__ == "Fmi2Slave" and c.__module__.startswith("pythonfmu")) or \
        c.__name__ == "ServoBlock"


def _block_classes(module):
    """Non-abstract classes of `module` derived from pythonfmu's Fmi2Slave or the servo
    blocks' ServoBlock, most derived first."""
    found = []
    for _, obj in inspect.getmembers(module, inspect.isclass):
        mro = inspect.getmro(obj)
        if any(_is_base(c) for c in mro[1:]) and not inspect.isabstract(obj):
            found.append((len(mro), obj))
    return [c for _, c in sorted(found, key=lambda x: -x[0])]


def load_class(resources):
    """The FMU's slave class, found as pythonfmu's builder chose it."""
    module_name = (Path(resources) / "slavemodule.txt").read_text().strip().splitlines()[0]
    if resources not in sys.path:
        sys.path.insert(0, resources)
    module = importlib.import_module(module_name)
    classes = _block_classes(module)
    if not classes:
        raise TypeError(f"module '{module_name}' defines no Fmi2Slave or ServoBlock subclass")
    return classes[0]


def _name(value):
    """A causality or variability by name (pythonfmu's are enums, a servo block's strings)."""
    return getattr(value, "name", value)


def _kind(var):
    kind = getattr(var, "kind", None)
    if kind is not None:
        return KINDS[kind]
    from pythonfmu.variables import Boolean, Integer, Real, String
    kinds = ((Real, REAL), (Integer, INTEGER), (Boolean, BOOLEAN), (String, STRING))
    return next(k for t, k in kinds if isinstance(var, t))


def _error_status(slave):
    """The error status in the form the slave's log() takes (pythonfmu's enum, or a number)."""
    if hasattr(slave, "variables"):
        return ERROR
    from pythonfmu.enums import Fmi2Status
    return Fmi2Status.error


class Adapter:
    """One FMU instance seen from the native side (see module docstring)."""

    def __init__(self, resources, instance_name, visible):
        cls = load_class(resources)
        self.slave = slave = cls(instance_name=instance_name, resources=resources,
                                 visible=bool(visible))
        count = max(slave.vars) + 1 if slave.vars else 0
        self.values = array.array("d", bytes(8 * count))
        self.dirty = array.array("I", bytes(4 * (count + 1)))
        flags = bytearray(count)
        on_demand = getattr(slave, "on_demand_outputs", None)
        on_demand = set(on_demand()) if on_demand else None
        self._kind = {}
        self._getters = []               # (vr, getter) of every Real/Integer/Boolean
        self._output_getters = []        # (vr, getter) of the outputs
        self._refresh_getters = []       # (vr, getter) of outputs computed from the inputs
        for vr, var in slave.vars.items():
            kind = _kind(var)
            causality, variability = _name(var.causality), _name(var.variability)
            self._kind[vr] = kind
            f = kind
            if var.setter is not None and variability != "constant":
                if causality in ("parameter", "input"):
                    f |= SET_INIT
                if causality == "input" or (causality == "parameter" and variability == "tunable"):
                    f |= SET_STEP
            if var.getter is not None and kind != STRING:
                f |= GET
                self._getters.append((vr, var.getter))
                if causality == "output":
                    self._output_getters.append((vr, var.getter))
                    if on_demand is None or var.name in on_demand:
                        f |= REFRESH
                        self._refresh_getters.append((vr, var.getter))
            flags[vr] = f
        self.flags = bytes(flags)
        # A block that offers native_bind (the servo blocks' glue) steps from the buffer in
        # one call: it reads all its inputs there (between steps only inputs can be set: the
        # glue declares no tunable parameters), so the dirty list is not needed (the native
        # side clears it after each doStep).
        bind = getattr(slave, "native_bind", None)
        if bind is not None:
            self.do_step = self._fast_do_step(bind(self.values))
        self._push(self._getters)

    # ------------------------------------------------------------ buffer
    def _push(self, getters):
        values = self.values
        for vr, getter in getters:
            values[vr] = getter()

    def _pull(self):
        """Hand the values the host set since the last call to the slave's setters."""
        dirty = self.dirty
        n = dirty[0]
        if not n:
            return
        vrs = dirty[1:n + 1].tolist()
        dirty[0] = 0
        values, kind, slave = self.values, self._kind, self.slave
        reals = [vr for vr in vrs if kind[vr] == REAL]
        if reals:
            slave.set_real(reals, [values[vr] for vr in reals])
        if len(reals) < n:
            ints = [vr for vr in vrs if kind[vr] == INTEGER]
            if ints:
                slave.set_integer(ints, [int(values[vr]) for vr in ints])
            bools = [vr for vr in vrs if kind[vr] == BOOLEAN]
            if bools:
                slave.set_boolean(bools, [values[vr] != 0.0 for vr in bools])

    def _status(self, status):
        return status | LOG_PENDING if self.slave.log_queue else status

    def _failed(self, exc):
        """Log a one-line reason for an exception (unless the slave logged it) -> fmi2Error."""
        if not getattr(exc, "logged", False):
            reason = " ".join(str(exc).split()) or "no message"
            self.slave.log(f"{self.slave.instance_name}: {type(exc).__name__}: {reason}",
                           _error_status(self.slave))
        return ERROR | LOG_PENDING

    def messages(self):
        """[(status, category, text)] logged by the slave since the last call; empties the queue."""
        queue = self.slave.log_queue
        out = [(int(m.status), str(m.category), str(m.msg)) for m in queue]
        queue.clear()
        return out

    # ------------------------------------------------------------ calls
    def refresh(self):
        """Apply pending sets and recompute the outputs that follow from the inputs."""
        try:
            self._pull()
            self._push(self._refresh_getters)
        except Exception as exc:
            return self._failed(exc)
        return self._status(OK)

    def setup_experiment(self, start, stop, tolerance):
        try:
            self._pull()
            self.slave.setup_experiment(start, stop, tolerance)
        except Exception as exc:
            return self._failed(exc)
        return self._status(OK)

    def enter_initialization_mode(self):
        try:
            self._pull()
            self.slave.enter_initialization_mode()
            self._push(self._getters)
        except Exception as exc:
            return self._failed(exc)
        return self._status(OK)

    def exit_initialization_mode(self):
        try:
            self._pull()
            self.slave.exit_initialization_mode()
            self._push(self._getters)
        except Exception as exc:
            return self._failed(exc)
        return self._status(OK)

    def do_step(self, t, h):
        try:
            self._pull()
            ok = self.slave.do_step(t, h)
            self._push(self._output_getters)
        except Exception as exc:
            return self._failed(exc)
        if self.slave.log_queue:
            return (OK if ok or ok is None else ERROR) | LOG_PENDING
        return OK if ok or ok is None else ERROR

    def _fast_do_step(self, native_step):
        """do_step through the block's own native_step(t, h) -> True/False."""
        slave, failed = self.slave, self._failed

        def do_step(t, h):
            try:
                ok = native_step(t, h)
            except Exception as exc:
                return failed(exc)
            if slave.log_queue:
                return (OK if ok else ERROR) | LOG_PENDING
            return OK if ok else ERROR
        return do_step

    def terminate(self):
        try:
            self._pull()
            self.slave.terminate()
        except Exception as exc:
            return self._failed(exc)
        return self._status(OK)

    def get_string(self, vrs):
        """(status, [str]) of String variables."""
        try:
            self._pull()
            return self._status(OK), [str(s) for s in self.slave.get_string(list(vrs))]
        except Exception as exc:
            return self._failed(exc), []

    def set_string(self, vrs, values):
        try:
            self.slave.set_string(list(vrs), list(values))
        except Exception as exc:
            return self._failed(exc)
        return self._status(OK)

    # ------------------------------------------------------------ FMU state
    def get_state(self):
        """(status, state object) of the slave's complete state."""
        try:
            self._pull()
            return self._status(OK), self.slave._get_fmu_state()
        except Exception as exc:
            return self._failed(exc), None

    def set_state(self, state):
        try:
            self.dirty[0] = 0            # the state replaces whatever was set
            self.slave._set_fmu_state(state)
            self._push(self._getters)
        except Exception as exc:
            return self._failed(exc)
        return self._status(OK)

    def serialize(self, state):
        """(status, bytes) of a state (the native side adds version and check)."""
        try:
            return self._status(OK), bytes(self.slave._fmu_state_to_bytes(state))
        except Exception as exc:
            return self._failed(exc), b""

    def deserialize(self, data):
        """(status, state object) of bytes written by serialize()."""
        try:
            return self._status(OK), self.slave._fmu_state_from_bytes(bytes(data))
        except Exception as exc:
            return self._failed(exc), None


def create(resources, instance_name, visible, search_path):
    """An Adapter, after appending the runtime's recorded module folders (a host's own
    interpreter may lack them) to sys.path."""
    for folder in search_path:
        if folder not in sys.path:
            sys.path.append(folder)
    return Adapter(resources, instance_name, visible)
