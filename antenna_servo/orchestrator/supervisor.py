"""A supervised run: the FMUs execute in a child process, the run's outputs stay here.

`execution.execute` hands an isolated run (RunOptions.isolate) to `supervise`, which forks a
child that runs the in-process execution (`execution.execute_here`) with three stand-ins given
through its seams: instances that note each life-cycle FMI call on a shared page
(`MarkedInstance`), a row sink that writes the rows into a shared ring (row_ring.py:
no syscall per row; read here in blocks every POLL_S), and a watcher that sends where the generated schedule makes each FMU call (`CallSites`).
This process owns the kept rows, the CSV and the progress bar (the usual sinks, fed from the
ring), the stop requests and a watchdog.  When the child ends without sending its result (a
fatal signal such as SIGSEGV or SIGABRT, exit() inside an FMU, killed for its memory or
because it did not stop), the run fails with one line naming the component and the FMI call,
and the rows received so far (and their CSV) are kept:

* where: the child's faulthandler writes its Python stacks to a shared file on a fatal
  signal, on SIGUSR1 (sent before the child is killed) and from a C atexit handler (which
  exit() inside an FMU runs); the schedule's frame names the call (guard.call_in_line), else
  the shared page names the life-cycle call (fmi2Terminate, fmi2FreeInstance, ...);
* Ctrl-C, SIGTERM, SIGHUP and the wall-clock limit: the child is asked to stop (SIGTERM: its
  RunGuard stops at the next chunk of ticks, freeing the FMUs) and killed STOP_GRACE_S
  later if it has not;
* memory: the child's resident size is watched (fmu_memory, default FMU_MEMORY) and its
  address space bounded (RLIMIT_AS) as a backstop.

fork, not spawn: the child inherits the resolved System, so nothing is read twice and the
supervision costs one fork per run.  With an InstancePool the child also inherits the FMU
instances, made once in this process (fmi2Instantiate, never initialized here): copy-on-write
gives every run a pristine copy, so a study's runs do not pay instantiation each, and one
run's state never reaches another's.  The child has its own process group (a terminal's
Ctrl-C reaches this process only) and dies with its parent (PR_SET_PDEATHSIG).
"""
import ctypes
import dataclasses
import faulthandler
import mmap
import os
import pickle
import re
import resource
import signal
import struct
import tempfile
import time
import traceback
from multiprocessing import Pipe

from ..fmi.fmi3_instance import Instance3
from ..fmi.instance import Instance
from . import execution
from .errors import (FmuCrashError, FmuExitError, FmuMemoryError, InterruptedRun,
                     OrchestratorError, RunTimeoutError)
from .guard import call_in_line, give_back_signals, take_signals
from .observers import Observer
from .row_ring import RingReader, RingWriter, new_ring

#: s a stopped child has to end by itself before it is killed (stops stay within 2 s)
STOP_GRACE_S = 1.0
#: s between two looks of the watchdog (memory, stop requests, the child's state)
POLL_S = 0.02
#: bytes the FMUs' process may take by default: 4 GiB, or half the machine's memory if less
FMU_MEMORY = min(4 << 30, os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") // 2)
MARK_SIZE = 256
_PAGE = os.sysconf("SC_PAGE_SIZE")
_FRAME = re.compile(r'File "(.*)", line (\d+) in ')


class MarkedInstance(Instance):
    """An Instance that writes 'component NUL call' on the shared page before each
    life-cycle call, so that the supervisor can name a call that never returns."""
    page = None

    def _calling(self, what):
        if self.page is not None:          # None: made in the supervisor, for a pool
            mark(self.page, f"{self.name}\0{what}")


class InstancePool:
    """Instances made once per process and component (instantiated, not initialized) that
    supervised runs use: each run's child gets its own copy as it was made (fork's
    copy-on-write), initializes it with the run's parameters and frees it; this process
    never calls them again.  studies/worker.py keeps one per worker."""

    def __init__(self):
        self._made = {}

    def take(self, system):
        """{component: MarkedInstance} for `system`, made where this pool has none for that
        component's FMU (name, GUID and extracted folder)."""
        out = {}
        for n in system.components:
            info = system.infos[n]
            key = (n, info.guid, str(info.folder))
            if key not in self._made:
                self._made[key] = marked_instance(info, n)
            out[n] = self._made[key]
        return out


class MarkedInstance3(Instance3):
    """The FMI 3.0 binding, marked the same way."""
    _calling = MarkedInstance._calling


def marked_instance(info, name):
    """The marked binding of the FMU's FMI version (the child's slave factory)."""
    return (MarkedInstance3 if info.fmi_version == "3.0" else MarkedInstance)(info, name)


def mark(page, text):
    page.seek(0)
    page.write(text.encode("utf-8", "replace")[:MARK_SIZE - 1].ljust(MARK_SIZE, b"\0"))


def read_mark(page):
    """(component, call) on the page, or None."""
    parts = bytes(page[:MARK_SIZE]).rstrip(b"\0").decode("utf-8", "replace").split("\0")
    return tuple(parts) if len(parts) == 2 and parts[0] else None


def read_native_mark(page, names):
    """(component, call) the C loop noted after the text (native_loop.py), or None."""
    from .native_loop import CALLS
    n, call = struct.unpack_from("=qq", page, MARK_SIZE)
    return (names[n - 1], CALLS[call]) if 0 < n <= len(names) and 0 <= call < len(CALLS) else None


class CallSites(Observer):
    """Sends the Engine's generated source (which line makes which FMU call) once it is
    compiled, and again when the step controller adds its functions; clears the page (the
    schedule's calls are named from the stack, not the page)."""

    def __init__(self, send, page):
        self.send, self.page, self.count = send, page, 0

    def compiled(self, engine):
        self.engine = engine
        self._send()
        mark(self.page, "")
        if engine.native is not None:      # the C loop notes its calls where we read them
            engine.native.share_where(ctypes.addressof(ctypes.c_char.from_buffer(self.page))
                                      + MARK_SIZE)

    def _send(self):
        sources, names = self.engine.call_sites
        self.count = len(sources)
        self.send(("sites", dict(sources), list(names)))

    def resume(self, k):
        if len(self.engine.call_sites[0]) != self.count:
            self._send()


def _child(system, o, conn, page, ring, trace, parent, made=None):
    """The child's whole life: run, send the outcome, leave with os._exit (no atexit)."""
    def send(msg):               # b"P" + a pickle; b"W": read the ring now (RingWriter)
        conn.send_bytes(b"P" + pickle.dumps(msg, pickle.HIGHEST_PROTOCOL))

    try:
        os.setpgid(0, 0)
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL)                # PR_SET_PDEATHSIG
        if os.getppid() != parent:
            os._exit(1)
        faulthandler.enable(file=trace, all_threads=True)
        faulthandler.register(signal.SIGUSR1, file=trace, all_threads=True)
        # exit() inside an FMU runs the C atexit handlers: this one writes the stack
        global _AT_EXIT
        _AT_EXIT = ctypes.CFUNCTYPE(None, ctypes.c_void_p)(
            lambda arg: faulthandler.dump_traceback(trace, True))
        libc.__cxa_atexit(_AT_EXIT, None, None)    # what atexit() is in glibc
        limit = o.fmu_memory or FMU_MEMORY
        with open("/proc/self/statm") as f:
            size = int(f.read().split()[0]) * _PAGE
        soft, hard = resource.getrlimit(resource.RLIMIT_AS)
        want = size + 2 * int(limit)
        if hard == resource.RLIM_INFINITY or want < hard:
            resource.setrlimit(resource.RLIMIT_AS, (want, hard))
        MarkedInstance.page = MarkedInstance3.page = page
        sender = RingWriter(ring, lambda: conn.send_bytes(b"W"))

        def sinks(options, columns, units, capacity, start, stop):
            sender.begin(len(columns))
            send(("begin", columns, units, capacity, start, stop))
            return [sender]

        child_options = dataclasses.replace(o, progress=False, on_hang=None, isolate=False)
        try:
            def instantiate(info, name):        # the pool's copy, else a new one
                inst = (made or {}).get(name)
                if inst is None or inst.info is not info:
                    return marked_instance(info, name)
                inst.route_messages()
                return inst
            result = execution.execute_here(system, child_options, instantiate, sinks,
                                            [CallSites(send, page)])
            send(("done", result))
        except OrchestratorError as exc:
            send(("error", type(exc), exc.args[0] if exc.args else "", exc.result))
        except BaseException as exc:
            send(("bug", f"{type(exc).__name__}: {exc}", traceback.format_exc()))
    except BaseException as exc:            # the set-up itself failed: say so, not "exit"
        try:
            send(("bug", f"{type(exc).__name__}: {exc}", traceback.format_exc()))
        except BaseException:
            pass
    finally:
        os._exit(0)


_AT_EXIT = None


def _rss(pid):
    try:
        with open(f"/proc/{pid}/statm") as f:
            return int(f.read().split()[1]) * _PAGE
    except (OSError, IndexError, ValueError):
        return 0


def _where(system, trace_text, sites, page):
    """'valve (valve.fmu) in fmi2DoStep': the call the child was in, from its stack or the
    page; 'an FMU call' when neither tells."""
    sources, names = sites if sites else ({}, [])
    found = None
    for m in _FRAME.finditer(trace_text):
        lines = sources.get(m.group(1))
        n = int(m.group(2))
        if lines and 0 < n <= len(lines):
            found = call_in_line(lines[n - 1], names)
            if found:
                found = tuple(found.split(" in ", 1))
                break
    found = found or read_native_mark(page, names) or read_mark(page)
    if not found:
        return "an FMU call"
    comp, call = found
    info = system.infos.get(comp)
    return f"{comp} ({info.path.name}) in {call}" if info is not None else f"{comp} in {call}"


class _Stop:
    """Stop requests that arrive by signal while the child runs."""

    def __init__(self):
        self.requested = self.at_once = False
        self.old = {}

    def _signal(self, signum, frame):
        if self.requested and signum == signal.SIGINT:
            self.at_once = True          # a second Ctrl-C: no grace
        self.requested = True

    def __enter__(self):
        self.old = take_signals(self._signal)
        return self

    def __exit__(self, *exc):
        give_back_signals(self.old)
        return False


def _signal_text(signum):
    try:
        name = signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"
    return f"{name}, {signal.strsignal(signum)}" if signal.strsignal(signum) else name


def supervise(system, o, pool=None):
    """Run `system` with RunOptions `o`, its FMUs in a forked child process (with the
    instances of InstancePool `pool` where given); returns the
    Result, or raises as the in-process run would (the partial Result attached), and with
    FmuCrashError, FmuExitError, FmuMemoryError, RunTimeoutError or InterruptedRun naming the
    component and the FMI call when the child does not end by itself."""
    limit = int(o.fmu_memory or FMU_MEMORY)
    page = mmap.mmap(-1, MARK_SIZE + 16)     # the text, then the C loop's two int64
    ring = new_ring()
    trace = tempfile.TemporaryFile()
    reader, writer = Pipe(duplex=False)
    parent = os.getpid()
    made = pool.take(system) if pool is not None else None
    pid = os.fork()
    if pid == 0:
        reader.close()
        _child(system, o, writer, page, ring, trace, parent, made)
    writer.close()
    run = _Supervision(system, o, pid, reader, limit, RingReader(ring))
    try:
        with _Stop() as stop:
            run.watch(stop)
        return run.outcome(trace, page)
    finally:
        if run.status is None:                 # an error here: the child must not outlive it
            run.kill()
        reader.close()
        trace.close()
        page.close()
        run.ring.close()
        ring.close()


class _Supervision:
    """The parent's side of one supervised run: the messages, the sinks, the watchdog."""

    def __init__(self, system, o, pid, reader, limit, ring):
        self.system, self.o, self.pid, self.reader, self.limit = system, o, pid, reader, limit
        self.ring = ring
        self.sinks, self.begin, self.sites, self.final = None, None, None, None
        self.status = None                      # os.waitpid status once the child has ended
        self.reason = None                      # why we stopped it: interrupted, timeout, memory
        self.rss = 0
        self.error = None                       # an error of ours (writing the CSV)
        self.last_t = None

    def _rows(self):
        """Hand the rows written to the ring since the last look to the sinks."""
        block = self.ring.read() if self.sinks is not None else None
        if block is not None:
            for sink in self.sinks:
                sink.row_block(*block)
            self.last_t = float(block[1][-1])

    def _handle(self, data):
        if data[:1] == b"W":                  # the ring is half full: read it now
            return
        msg = pickle.loads(data[1:])
        kind = msg[0]
        if kind == "begin":
            self.begin = msg[1:]
            columns, units, capacity, start, stop = self.begin
            self.sinks = execution._sinks(self.o, columns, units, capacity, start, stop)
            self.ring.begin(len(columns))
        elif kind == "sites":
            self.sites = (msg[1], msg[2])
        else:
            self.final = msg

    def _receive(self, timeout):
        """Handle the messages waiting (up to `timeout` s for the first), then the rows in the
        ring; False once the pipe is closed."""
        try:
            wait = timeout
            while self.reader.poll(wait):
                self._handle(self.reader.recv_bytes())
                wait = 0
        except (EOFError, OSError):
            self._rows()
            return False
        self._rows()
        return True

    def kill(self):
        if self.status is None:
            try:
                os.kill(self.pid, signal.SIGKILL)
                self.status = os.waitpid(self.pid, 0)[1]
            except (ProcessLookupError, ChildProcessError):
                self.status = 0

    def _stop_now(self, reason):
        """Dump the child's stacks (where is it?), then kill it."""
        self.reason = self.reason or reason
        try:
            os.kill(self.pid, signal.SIGUSR1)
        except ProcessLookupError:
            pass
        time.sleep(0.1)                        # faulthandler writes from the signal handler
        self.kill()
        self._rows()

    def watch(self, stop):
        o = self.o
        t0 = time.monotonic()
        deadline = None if o.timeout is None else t0 + float(o.timeout) + STOP_GRACE_S
        stop_by = None
        is_open = True
        while self.status is None:
            if is_open:
                try:
                    is_open = self._receive(POLL_S)
                except OrchestratorError as exc:   # our CSV cannot be written: stop the run
                    self.error = exc
                    self.kill()
                    break
            else:
                time.sleep(POLL_S)
                self._rows()
            done, status = os.waitpid(self.pid, os.WNOHANG)
            if done:
                self.status = status
                if is_open:
                    self._receive(0)
                self._rows()                      # every row it wrote before it ended
                break
            if self.final is not None:
                continue                          # its result is here; it is leaving
            now = time.monotonic()
            self.rss = max(self.rss, _rss(self.pid))
            if self.rss > self.limit:
                self._stop_now("memory")
                break
            if stop.requested and stop_by is None:
                self.reason = self.reason or "interrupted"
                os.kill(self.pid, signal.SIGTERM)   # its RunGuard stops at the next chunk
                stop_by = now + STOP_GRACE_S
            if stop.at_once or (stop_by is not None and now >= stop_by):
                self._stop_now("interrupted")
                break
            if deadline is not None and now >= deadline:
                self._stop_now("timeout")
                break

    def _result(self, result=None):
        """The run's Result with the rows received: the child's, or one made here."""
        if result is None and self.begin is not None:
            columns, units, capacity, start, stop = self.begin
            plan = self.system.plan(self.o.step, self.o.uniform, self.o.hold)
            result = execution._new_result(self.system, self.o, plan, columns, units, start,
                                           stop, [])
        if result is not None:
            for sink in self.sinks or ():
                sink.end(result)               # the kept rows; the CSV renamed into place
        return result

    def outcome(self, trace, page):
        if self.error is not None:
            self.error.result = self._result()
            raise self.error
        if self.final is not None:          # the child ended by itself (also when asked to)
            kind = self.final[0]
            if kind == "done":
                return self._result(self.final[1])
            if kind == "error":
                cls, message, result = self.final[1:]
                exc = cls(message)
                exc.result = self._result(result)
                raise exc
            self._result()
            raise RuntimeError(f"{self.final[1]} (in the FMUs' process)\n{self.final[2]}")
        trace.seek(0)
        where = _where(self.system, trace.read().decode("utf-8", "replace"), self.sites, page)
        after = "" if self.last_t is None else f" after t={self.last_t:.6g} s"
        status = self.status or 0
        if self.reason == "memory":
            exc = FmuMemoryError(f"{where}: the FMUs' process took {self.rss / (1 << 20):.0f} "
                                 f"MiB, above the limit of {self.limit / (1 << 20):.0f} MiB "
                                 f"(--fmu-memory); stopped{after}")
        elif self.reason == "timeout":
            exc = RunTimeoutError(f"wall-clock limit of {self.o.timeout:g} s reached and {where} "
                                  f"had not returned {STOP_GRACE_S:g} s later; the FMUs' "
                                  f"process was stopped{after}")
        elif self.reason == "interrupted":
            exc = InterruptedRun(f"interrupted{after}; {where} had not returned, the FMUs' "
                                 "process was stopped")
        elif os.WIFSIGNALED(status):
            sig = os.WTERMSIG(status)
            exc = FmuCrashError(f"{where} crashed the FMUs' process ({_signal_text(sig)})"
                                f"{after}")
        else:
            code = os.WEXITSTATUS(status) if os.WIFEXITED(status) else status
            exc = FmuExitError(f"{where} ended the FMUs' process (exit status {code}){after}")
        exc.result = self._result()
        raise exc
