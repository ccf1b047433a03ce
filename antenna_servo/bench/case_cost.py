"""Instructions per simulated millisecond of the AZ limit-cycle case in the orchestrator, split
into the FMUs' share and the host's: the compiled loop and the Python loop on our native layer,
and the compiled loop on pythonfmu's stock binary.

Wall times on a shared machine drift by up to 1.7x; callgrind's instruction counts repeat
exactly, so this is the figure to compare loops and binaries by.  In one interpreter under
callgrind the case (3-count step, Gauss-Seidel, the default step and hold) runs three times: a
short warm-up (imports, the first compile), then SHORT and LONG simulated seconds, each between
counter marks (bench/callgrind_marks.c).  The per-millisecond cost is the difference of the
two measured runs over the difference of their lengths, so what a run pays once (instantiating
the six FMUs, initialization, compiling the schedule) cancels out.  "in FMUs" is what runs
inside ctypes' foreign calls (libffi's ffi_call, inclusive: the FMUs' functions with their
Python code, and libffi's own few instructions per call) in the Python loop.  The compiled
loop makes the same calls with the same arguments (the same bits), so its FMUs' share is the
Python loop's and its host is its total less that: ffi_call cannot separate them there (ctypes
calls the loop, which calls the FMUs), nor can the FMUs' functions be counted by name (the six
FMUs carry the same stripped library, which callgrind names in one of them only).  "host" is the
schedule loop, its links and monitor, recording, and, in the Python loop, ctypes' work around
each call.  Target: the compiled loop's host below 10 % of the FMUs.

`--root DIR` runs the cases in another source tree (an older checkout: `git archive main`),
without the loop choice where that tree has none: the "before" of a change.

    python -m antenna_servo.bench.case_cost [--ssp build/antenna_servo.ssp]
        [--stock-ssp build/antenna_servo_stock.ssp] [--short 1] [--long 3] [--root DIR]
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


def per_ms(ssp, short, long, loop=None, root=ROOT):
    """(total, in FMUs) instructions per simulated ms of the case on package `ssp` (loop: 'c',
    'python', None: the tree's default)."""
    options = {} if loop is None else {"loop": loop}
    code = "import ctypes\nMARKS = ctypes.CDLL(MARKS_LIB)\n" \
        f"SSP = {str(ssp)!r}\n" + CASE.format(short=short, long=long, options=repr(options))
    counts = instructions(code, root=root)
    span_ms = (long - short) * 1e3
    return ((counts["long"] - counts["short"]) / span_ms,
            (counts["long in FMU"] - counts["short in FMU"]) / span_ms)


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m antenna_servo.bench.case_cost",
                                description=__doc__.splitlines()[0])
    p.add_argument("--ssp", default="build/antenna_servo.ssp", help="package with our native layer")
    p.add_argument("--stock-ssp", default="build/antenna_servo_stock.ssp",
                   help="the same package with pythonfmu's stock binary in the FMUs")
    p.add_argument("--short", type=float, default=1.0, help="simulated s of the shorter run")
    p.add_argument("--long", type=float, default=3.0, help="simulated s of the longer run")
    p.add_argument("--root", type=Path, default=None,
                   help="run the cases in this source tree (default: this one), its default loop")
    args = p.parse_args(argv)
    if not callgrind_available():
        print("  not run: valgrind (with its headers) is not installed")
        return 0
    print(f"AZ case, instructions per simulated ms (callgrind; the {args.long:g} s run less the "
          f"{args.short:g} s run)")
    print(f"  {'case':<40} {'total':>10} {'in FMUs':>10} {'host':>10} {'host/FMUs':>10}")
    if args.root is not None:
        cases = ((f"{args.root}, its default loop", args.ssp, None, None),)
    else:
        cases = (("native layer, Python loop", args.ssp, "python", None),
                 ("native layer, compiled loop", args.ssp, "c", "native layer, Python loop"),
                 ("stock pythonfmu binary, Python loop", args.stock_ssp, "python", None))
    figures = {}
    for name, ssp, loop, fmus_of in cases:
        try:
            total, fmu = per_ms(Path(ssp).resolve(), args.short, args.long, loop,
                                (args.root or ROOT).resolve())
        except Exception as exc:      # noqa: BLE001 - one case failing must not stop the others
            print(f"  {name:<40} could not run: {exc}")
            continue
        if fmus_of:                   # the same FMU calls as that case (see above)
            fmu = figures[fmus_of][1] if fmus_of in figures else float("nan")
        figures[name] = total, fmu
        print(f"  {name:<40} {total:10.0f} {fmu:10.0f} {total - fmu:10.0f} "
              f"{(total - fmu) / fmu:10.1%}", flush=True)
    py, c = figures.get("native layer, Python loop"), figures.get("native layer, compiled loop")
    if c and py:
        host = (c[0] - c[1]) / c[1]
        print(f"  compiled loop against the Python loop: {py[0] / c[0]:.2f}x fewer instructions in "
              f"all, the host's {py[0] - py[1]:.0f} -> {c[0] - c[1]:.0f} per ms; target host "
              f"< {HOST_SHARE:.0%} of the FMUs: {host:.1%} "
              f"({'met' if host < HOST_SHARE else 'not met'})")
    stock = figures.get("stock pythonfmu binary, Python loop")
    if py and stock:
        print(f"  stock/native binary: {stock[0] / py[0]:.2f}x in all, {stock[1] / py[1]:.2f}x "
              "inside the FMUs")
    return 0


if __name__ == "__main__":
    sys.exit(main())
