"""Instructions per simulated millisecond of the AZ limit-cycle case in the orchestrator, split
into the FMUs' share and the host's, in the compiled loop and in the Python loop.

Wall times on a shared machine drift by up to 1.7x; callgrind's instruction counts repeat
exactly, so this is the figure to compare loops by.  In one interpreter under callgrind the
case (3-count step, Gauss-Seidel, the default step and hold) runs three times: a short warm-up
(imports, the first compile), then SHORT and LONG simulated seconds, each between counter marks
(bench/callgrind_marks.c).  The per-millisecond cost is the difference of the two measured runs
over the difference of their lengths, so what a run pays once (instantiating the six FMUs,
initialization, compiling the schedule) cancels out.

"in FMUs" is counted by a second callgrind run of the compiled loop built to switch collection
on and off around each FMU call (-DCOUNT_FMU_CALLS, `--collect-atstart=no`): the instructions
callgrind counts inside the FMUs' fmi2 functions.  (It appears to miss part of the FMUs'
embedded Python: cProfile puts all of the Python that grows with the run inside the FMUs, so the
host figure here is an upper bound; docs/orchestrator.md, Performance notes.)  The Python loop
makes the same calls with the same arguments (the two loops give the same bits), so its FMUs'
share is the same.  (Counting by function name does not work here: the six FMUs carry the same
stripped library, which callgrind names in one of them only, and libffi's ffi_call is entered
again inside the FMUs.)  "host" is the rest: the schedule loop, its links and monitor,
recording, and in the Python loop ctypes' work around each call.  Target: the compiled loop's
host below 10 % of the FMUs.

`--root DIR` runs the case in another source tree (an older checkout: `git archive main`), in
its own default loop and total only: the "before" of a change.

    python -m antenna_servo.bench.case_cost [--ssp build/antenna_servo.ssp] [--short 1]
        [--long 3] [--root DIR]
"""
import argparse
import sys
from pathlib import Path

from antenna_servo.bench.fmu_step_cost import ROOT, callgrind_available, instructions

CASE = """
from antenna_servo.servo import system as servo_system
s = servo_system.load(SSP)
STEP = {{"position_command": "step:3counts@0"}}
OPTIONS = {options}
s.run(stop_time=0.2, inputs=STEP, **OPTIONS)
MARKS.bench_zero()
s.run(stop_time={short!r}, inputs=STEP, **OPTIONS)
MARKS.bench_dump(b"short")
MARKS.bench_zero()
s.run(stop_time={long!r}, inputs=STEP, **OPTIONS)
MARKS.bench_dump(b"long")
print("RESULT {{}}")
"""

#: target: the host's instructions below this share of the FMUs'
HOST_SHARE = 0.10


def per_ms(ssp, short, long, loop=None, root=ROOT, fmus_only=False):
    """Instructions per simulated ms of the case on package `ssp` (loop: 'c', 'python', None:
    the tree's default); fmus_only: only those inside FMU calls (the compiled loop's count)."""
    options = {} if loop is None else {"loop": loop}
    code = "import ctypes\nMARKS = ctypes.CDLL(MARKS_LIB)\n" \
        f"SSP = {str(ssp)!r}\n" + CASE.format(short=short, long=long, options=repr(options))
    counts = instructions(code, root=root, options=["--collect-atstart=no"] if fmus_only else (),
                          env={"ANTENNA_SERVO_LOOP_COUNT_FMU": "1"} if fmus_only else None)
    return (counts["long"] - counts["short"]) / ((long - short) * 1e3)


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m antenna_servo.bench.case_cost",
                                description=__doc__.splitlines()[0])
    p.add_argument("--ssp", default="build/antenna_servo.ssp", help="the system package")
    p.add_argument("--stock-ssp", default=None, help="(unused; kept for make bench)")
    p.add_argument("--short", type=float, default=1.0, help="simulated s of the shorter run")
    p.add_argument("--long", type=float, default=3.0, help="simulated s of the longer run")
    p.add_argument("--root", type=Path, default=None,
                   help="run the case in this source tree, its default loop, total only")
    args = p.parse_args(argv)
    if not callgrind_available():
        print("  not run: valgrind (with its headers) is not installed")
        return 0
    ssp = Path(args.ssp).resolve()
    print(f"AZ case, instructions per simulated ms (callgrind; the {args.long:g} s run less the "
          f"{args.short:g} s run)")
    if args.root is not None:
        total = per_ms(ssp, args.short, args.long, None, args.root.resolve())
        print(f"  {str(args.root) + ', its default loop':<40} {total:10.0f} in all")
        return 0
    try:
        fmus = per_ms(ssp, args.short, args.long, "c", fmus_only=True)
        totals = {loop: per_ms(ssp, args.short, args.long, loop) for loop in ("c", "python")}
    except Exception as exc:      # noqa: BLE001 - a benchmark reports, it does not fail
        print(f"  could not run: {exc}")
        return 0
    print(f"  {'loop':<20} {'total':>10} {'in FMUs':>10} {'host':>10} {'host/FMUs':>10}")
    for loop, name in (("c", "compiled"), ("python", "Python")):
        total = totals[loop]
        print(f"  {name:<20} {total:10.0f} {fmus:10.0f} {total - fmus:10.0f} "
              f"{(total - fmus) / fmus:10.1%}")
    c, py = totals["c"], totals["python"]
    host = (c - fmus) / fmus
    print(f"  compiled loop against the Python loop: {py / c:.2f}x fewer instructions in all, the "
          f"host's {py - fmus:.0f} -> {c - fmus:.0f} per ms; target host < {HOST_SHARE:.0%} of "
          f"the FMUs: {host:.1%} ({'met' if host < HOST_SHARE else 'not met'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
