"""The Engine's tick schedule run by compiled code (native_loop.c) instead of generated Python.

`NativeSchedule(engine)` turns the Engine's schedule into a table (data only: addresses,
indices, factors and offsets as doubles; no text of any input is ever compiled, and the C
source is fixed): per phase of the hyperperiod the ordered operations (transfer link li, set
inputs, get outputs, the communication point, step), the links with their slots, factor,
offset and hold, and the recordings.  The C loop calls each FMU's fmi2DoStep, fmi2GetReal and
fmi2SetReal through the pointers of the FMI 2.0 binding (fmi.instance.Raw.pointers) on the
Engine's own buffers, and evaluates every expression as the generated Python does, in the same
order, so the two loops give the same bits.  Python is entered once per chunk of ticks (the
stop check, the rows of the chunk handed to the sinks) and where the run stops (an FMU
call's error, a non-finite value).

What the C loop does not do, the Python loop does (`unsupported` says why): Integer, Boolean
and Enumeration links or columns, observers that contribute code of their own kind (real-time
pacing), instances without the FMI 2.0 pointers (FMI 3.0), integer ticks whose products could
leave the doubles' exact range, and hosts without a C compiler.

The library is built once with the machine's C compiler ($CC, default gcc) into the user's
cache (fmi/cache.py: named by the hash of the source and the command, verified against its
manifest at each use) and loaded once per process.
"""
import ctypes
import os
import platform
import shlex
import shutil
import subprocess
from pathlib import Path

import numpy as np

from ..fmi.cache import built_once

SOURCE = Path(__file__).with_name("native_loop.c")
CFLAGS = ("-std=c11", "-O2", "-g0", "-fPIC", "-shared", "-ffp-contract=off", "-fno-fast-math",
          "-Wall", "-Wextra", "-Werror")
LIBRARY = "native_loop.so"
CALLS = ("fmi2DoStep", "fmi2GetReal", "fmi2SetReal")
OP_TRANSFER, OP_SET, OP_GET, OP_POINT, OP_STEP = range(5)
DONE, FAILED, NOT_FINITE, DRAIN, RECORD_AGAIN = range(5)
#: products of ticks below this are exact in a double (k * num, the step's numerator)
EXACT = 1 << 53

_p, _i, _d = ctypes.c_void_p, ctypes.c_int64, ctypes.c_double


class _Comp(ctypes.Structure):
    _fields_ = [("c", _p), ("do_step", _p), ("get_real", _p), ("set_real", _p),
                ("get_integer", _p), ("get_boolean", _p),
                ("iv", _p), ("inp", _p), ("ni", _i), ("ov", _p), ("out", _p), ("no", _i),
                ("h", _d), ("m", _i)]


class _Link(ctypes.Structure):
    _fields_ = [("src", _p), ("dst", _p), ("stimulus", _i), ("k0", _i), ("has_a", _i),
                ("has_b", _i), ("hold", _i), ("a", _d), ("b", _d)]


class _Rec(ctypes.Structure):
    _fields_ = [("every", _i), ("ncol", _i), ("cols", _p), ("nread", _i), ("read_comp", _p),
                ("rv", _p), ("nrv", _p), ("r", _p), ("ntyped", _i), ("typed_comp", _p),
                ("typed_vr", _p), ("typed_boolean", _p), ("typed_value", _p),
                ("ring", _p), ("counts", _p), ("slots", _i)]


class _Sched(ctypes.Structure):
    _fields_ = [("ncomp", _i), ("comps", _p), ("nlink", _i), ("links", _p),
                ("u", _p), ("q", _p), ("r", _p), ("mx", _p), ("pk", _p),
                ("ops", _p), ("pat", _p), ("phase", _p), ("L", _i),
                ("num", _i), ("den", _i), ("kn", _i), ("start_zero", _i),
                ("t0", _d), ("foh", _d), ("soh", _d),
                ("nrec", _i), ("recs", _p), ("fmu_time", _p), ("where", _p), ("k", _i),
                ("fail_comp", _i), ("fail_call", _i), ("fail_status", _i), ("fail_link", _i),
                ("fail_rec", _i)]


class NoCompiler(RuntimeError):
    """The C loop cannot be built here (the reason is the message)."""


_LIB = []


def _compiler():
    cc = shlex.split(os.environ.get("CC") or "gcc")
    if not cc or shutil.which(cc[0]) is None:
        raise NoCompiler(f"no C compiler ({' '.join(cc) or 'CC is empty'} not found)")
    return cc


def library():
    """The loaded loop library (built into the cache on first use)."""
    if _LIB:
        return _LIB[0]
    cc = _compiler()
    source = SOURCE.read_text()
    # a benchmark's build: callgrind then counts only inside the FMU calls (bench/case_cost.py)
    counting = ["-DCOUNT_FMU_CALLS"] if os.environ.get("ANTENNA_SERVO_LOOP_COUNT_FMU") == "1" else []
    command = cc + list(CFLAGS) + counting
    recipe = "\0".join([source, *command, platform.machine(), platform.system()])

    def build(folder):
        out = Path(folder) / LIBRARY
        proc = subprocess.run(command + ["-o", str(out), "-x", "c", "-", "-lm"], input=source,
                              capture_output=True, text=True)
        if proc.returncode != 0:
            raise NoCompiler(f"{' '.join(cc)} failed: {(proc.stderr or proc.stdout).strip()[:300]}")
    lib = ctypes.CDLL(str(built_once(recipe, build) / LIBRARY))
    lib.run_ticks.argtypes = [ctypes.c_void_p, ctypes.c_int64, ctypes.c_int64]
    lib.run_ticks.restype = ctypes.c_int64
    _LIB.append(lib)
    return lib


def _address(array, index=0):
    return ctypes.addressof(array) + index * ctypes.sizeof(array._type_)


def _ints(values):
    return np.ascontiguousarray(np.asarray(list(values), dtype=np.int64).reshape(-1))


class NativeSchedule:
    """One Engine's schedule as a table for the C loop; `run(k0, k1)` is the Engine's loop."""

    def __init__(self, engine, recordings, monitor, timing):
        """recordings: observers.Recording in the Engine's observer order; monitor: the
        CouplingMonitor or None; timing: the Timing observer or None."""
        self.lib = library()
        e = self.engine = engine
        self.recordings = list(recordings)
        self._keep = []                       # everything the table points into
        comps = (_Comp * len(e.names))()
        base = e.plan.base
        for n, name in enumerate(e.names):
            m = e.plan.blocks[name].factor
            comps[n] = _Comp(*e.instances[name].raw.pointers(), _address(e.IV[name]),
                             _address(e.I[name]), len(e.in_vars[name]), _address(e.OV[name]),
                             _address(e.O[name]), len(e.out_vars[name]),
                             (m * base.numerator) / base.denominator, m)
        self.links = (_Link * len(e.links))()
        for l in e.links:
            j = e.in_vars[l.dst].index(l.dst_var)
            if l.src is None:
                src, stimulus = 0, 1          # set per call (run): the chunk's block
            else:
                src, stimulus = _address(e.O[l.src], e.out_vars[l.src].index(l.src_var)), 0
            self.links[l.index] = _Link(src, _address(e.I[l.dst], j), stimulus, 0,
                                        l.factor != 1.0, l.offset != 0.0, l.hold,
                                        float(l.factor), float(l.offset))
        pats, phase = e._patterns()
        ops, starts = [], [0]
        for due in pats:
            ops += self._pattern_ops(due)
            starts.append(len(ops))
        self.ops, self.pat, self.phase = _ints(x for op in ops for x in op), _ints(starts), _ints(phase)
        self.recs = (_Rec * max(1, len(self.recordings)))()
        self.rings = [self._ring(i, r) for i, r in enumerate(self.recordings)]
        self.where = (ctypes.c_int64 * 2)()
        self.sched = _Sched(
            ncomp=len(e.names), comps=ctypes.addressof(comps), nlink=len(e.links),
            links=ctypes.addressof(self.links), u=_address(e.used), q=_address(e.hist[0]),
            r=_address(e.hist[1]), mx=_address(monitor.defect) if monitor else None,
            pk=_address(monitor.peak) if monitor else None, ops=self.ops.ctypes.data,
            pat=self.pat.ctypes.data, phase=self.phase.ctypes.data, L=e.plan.hyperperiod,
            num=base.numerator, den=base.denominator, kn=e.n_ticks, start_zero=e.start == 0.0,
            t0=e.start, foh=0.5, soh=e.SOH, nrec=len(self.recordings),
            recs=ctypes.addressof(self.recs),
            fmu_time=_address(timing.total) if timing else None, where=_address(self.where))
        self._keep += [comps]

    def _pattern_ops(self, due):
        """The operations of one phase, as Engine._comm_code and _step_code order them."""
        e = self.engine
        out = []
        seq = [c for c in e.order if c in due] if e.algorithm == "gauss-seidel" else \
            [c for c in e.names if c in due]
        for c in seq:
            n = e.idx[c]
            for l in e.links:
                if l.dst == c and (l.src is not None or l.src_var in e.stim_index):
                    out.append((OP_TRANSFER, l.index))
            if e.in_vars[c]:
                out.append((OP_SET, n))
            if e.algorithm == "gauss-seidel" and e.ft_read[c] and e.out_vars[c]:
                out.append((OP_GET, n))
        if self.recordings:
            out.append((OP_POINT, 0))
        stepping = [c for c in e.names if c in due]
        out += [(OP_STEP, e.idx[c]) for c in stepping]
        out += [(OP_GET, e.idx[c]) for c in stepping if e.post_read[c]]
        return out

    def _ring(self, i, rec):
        """Recording i's columns, extra reads and ring of rows in the table: the shared ring
        of its one sink where that sink is a supervised run's (row_ring.RingWriter: rows cross
        to the supervisor as they are recorded), else a private one drained per chunk."""
        e = self.engine
        typed = rec.typed
        typed_value = (ctypes.c_double * max(1, len(typed)))()
        addresses = [_address(a, j) if isinstance(a, ctypes.Array) else None for a, j in rec.cols]
        for j, (pos, comp, var) in enumerate(typed):
            addresses[pos] = _address(typed_value, j)
        cols = (ctypes.c_void_p * max(1, len(rec.cols)))(*addresses)
        typed_comp = _ints(e.idx[c] for _, c, _ in typed)
        typed_vr = (ctypes.c_uint * max(1, len(typed)))(*[e.vrs[c][v].vr for _, c, v in typed])
        typed_boolean = _ints(e.vrs[c][v].type == "Boolean" for _, c, v in typed)
        reads = rec.reads
        read_comp = _ints(e.idx[c] for c in reads)
        rv = (ctypes.c_void_p * max(1, len(reads)))(*[_address(rec.RV[c]) for c in reads])
        nrv = _ints(len(rec.RV[c]) for c in reads)
        r = (ctypes.c_void_p * max(1, len(reads)))(*[_address(rec.R[c]) for c in reads])
        width = len(rec.cols) + 2
        slots = 2 * (e.POLL_TICKS // rec.every + 2)
        data = np.zeros(slots * width)
        counts = np.zeros(2, dtype=np.int64)
        self.recs[i] = _Rec(0, len(rec.cols), ctypes.addressof(cols), len(reads),
                            read_comp.ctypes.data, ctypes.addressof(rv), nrv.ctypes.data,
                            ctypes.addressof(r), len(typed), typed_comp.ctypes.data,
                            ctypes.addressof(typed_vr), typed_boolean.ctypes.data,
                            ctypes.addressof(typed_value), data.ctypes.data, counts.ctypes.data,
                            slots)
        self._keep += [cols, read_comp, rv, nrv, r, typed_value, typed_comp, typed_vr, typed_boolean]
        return {"data": data.reshape(slots, width), "counts": counts, "shared": None}

    def _configure(self):
        """Each recording's interval (0: no sinks, nothing to record) and ring, as its sinks
        are now (the error estimate's recording loses them after its window)."""
        for i, (rec, ring) in enumerate(zip(self.recordings, self.rings)):
            self.recs[i].every = rec.every if rec.sinks else 0
            shared = rec.sinks[0].native_ring() if len(rec.sinks) == 1 and hasattr(
                rec.sinks[0], "native_ring") else None
            if shared is not None and ring["shared"] is None:
                ring["shared"] = shared
                view, counts, slots = shared
                self.recs[i].ring, self.recs[i].counts, self.recs[i].slots = view, counts, slots

    def _drain(self):
        """Hand the rows recorded since the last call to each recording's sinks."""
        for rec, ring in zip(self.recordings, self.rings):
            if ring["shared"] is not None:
                rec.sinks[0].native_written()
                continue
            n = int(ring["counts"][0])
            if n:
                block = ring["data"][:n]
                ring["counts"][0] = 0
                k, t, values = block[:, 0].astype(np.int64), block[:, 1].copy(), block[:, 2:].copy()
                for sink in rec.sinks:
                    sink.row_block(k, t, values)

    def _stimuli(self, k0, k1):
        """Each stimulus' values at ticks k0 .. k1-1 where the links read them (kept alive by
        the caller while the loop runs)."""
        e = self.engine
        blocks = [np.asarray(e.stimuli[name].block(k0, k1), dtype=np.float64)
                  if hasattr(e.stimuli[name], "block") else
                  np.array([e.stimuli[name][k] for k in range(k0, k1)], dtype=np.float64)
                  for name in e.stim_names]
        for l in e.links:
            if l.src is None and l.src_var in e.stim_index:
                b = blocks[e.stim_index[l.src_var]]
                self.links[l.index].src, self.links[l.index].k0 = b.ctypes.data, k0
        return blocks

    def fmu_call(self):
        """'valve in fmi2DoStep': the FMU call the loop is in, or None (guard.hung_call)."""
        n, call = self.where
        return f"{self.engine.names[n - 1]} in {CALLS[call]}" if n > 0 else None

    def share_where(self, address):
        """Note the FMU call in progress at `address` (two int64: component + 1, call) from
        now on: a supervised child's page, which its supervisor reads after a crash."""
        self.sched.where = address
        self.where = (ctypes.c_int64 * 2).from_address(address)

    def run(self, k0, k1):
        """Ticks k0 .. k1-1, as the generated loop and tail do."""
        e = self.engine
        self._configure()
        blocks = self._stimuli(k0, k1)       # noqa: F841 - the C loop reads them
        k = k0
        while True:
            status = self.lib.run_ticks(ctypes.byref(self.sched), k, k1)
            self.where[0] = 0          # out of the loop: a later call is named by its page
            self._drain()
            k = self.sched.k
            if status == DONE:
                return k1
            if status == DRAIN:
                continue
            t = e.time(k)
            s = self.sched
            if status == FAILED:
                e._fail(s.fail_comp, CALLS[s.fail_call], s.fail_status, t)
            if status == NOT_FINITE:
                e._nan(s.fail_link, t)
            # a typed read failed or a value is not finite: the recording says which
            self.recordings[s.fail_rec].sample(k, t)
            raise AssertionError("the C loop refused a row that the recording accepts")


def unsupported(engine):
    """Why the Engine's schedule cannot run in the C loop, or None."""
    e = engine
    if e.typed_links:
        return "Integer, Boolean or Enumeration connections"
    for name in e.names:
        raw = getattr(e.instances[name], "raw", None)
        if not hasattr(raw, "pointers"):
            return f"{name} is not an FMI 2.0 instance with function pointers"
    L = e.plan.hyperperiod
    largest = max([b.factor for b in e.plan.blocks.values()] + [1])
    if (e.n_ticks + L + largest) * max(e.plan.base.numerator, 1) >= EXACT \
            or e.plan.base.denominator >= EXACT:
        return "ticks beyond the exact range of doubles"
    return None
