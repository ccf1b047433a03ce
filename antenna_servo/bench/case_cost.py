"""Instructions per simulated millisecond of the AZ limit-cycle case in the orchestrator, with
our native layer and with pythonfmu's stock binary, split into the FMUs' share and the host's.

Wall times on a shared machine drift by up to 1.7x; callgrind's instruction counts repeat
exactly, so this is the figure to compare the two binaries by.  In one interpreter under
callgrind the case (3-count step, Gauss-Seidel, negotiated step) runs three times: a short
warm-up (imports, the first compile), then SHORT and LONG simulated seconds, each between
counter marks (bench/callgrind_marks.c).  The per-millisecond cost is the difference of the
two measured runs over the difference of their lengths, so what a run pays once (instantiating
the six FMUs, initialization, compiling the schedule) cancels out.  "in FMUs" is the part
inside the FMUs' functions (libffi's ffi_call, inclusive); "host" is the rest: the master's
schedule loop, its links and monitor, recording, and fmpy's ctypes calls.

    python -m antenna_servo.bench.case_cost [--ssp build/antenna_servo.ssp]
        [--stock-ssp build/antenna_servo_stock.ssp] [--short 1] [--long 3]
"""
import argparse
import sys
from pathlib import Path

from antenna_servo.bench.fmu_step_cost import callgrind_available, instructions

CASE = """
from antenna_servo.servo import system as servo_system
s = servo_system.load(SSP)
STEP = {{"position_command": "step:3counts@0"}}
s.run(stop_time=0.2, inputs=STEP)
MARKS.bench_zero()
s.run(stop_time={short!r}, inputs=STEP)
MARKS.bench_dump(b"short")
MARKS.bench_zero()
s.run(stop_time={long!r}, inputs=STEP)
MARKS.bench_dump(b"long")
print("RESULT {{}}")
"""


def per_ms(ssp, short, long):
    """(total, in FMUs) instructions per simulated ms of the case on package `ssp`."""
    code = "import ctypes\nMARKS = ctypes.CDLL(MARKS_LIB)\n" \
        f"SSP = {str(ssp)!r}\n" + CASE.format(short=short, long=long)
    counts = instructions(code)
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
    args = p.parse_args(argv)
    if not callgrind_available():
        print("  not run: valgrind (with its headers) is not installed")
        return 0
    print(f"AZ case, instructions per simulated ms (callgrind; the {args.long:g} s run less the "
          f"{args.short:g} s run)")
    print(f"  {'FMUs':<28} {'total':>10} {'in FMUs':>10} {'host':>10}")
    figures = {}
    for name, ssp in (("native layer", args.ssp), ("stock pythonfmu binary", args.stock_ssp)):
        try:
            total, fmu = figures[name] = per_ms(Path(ssp).resolve(), args.short, args.long)
        except Exception as exc:      # noqa: BLE001 - one case failing must not stop the other
            print(f"  {name:<28} could not run: {exc}")
            continue
        print(f"  {name:<28} {total:10.0f} {fmu:10.0f} {total - fmu:10.0f}", flush=True)
    if len(figures) == 2:
        (nt, nf), (st, sf) = figures["native layer"], figures["stock pythonfmu binary"]
        print(f"  stock/native: {st / nt:.2f}x in all, {sf / nf:.2f}x inside the FMUs; with the "
              f"FMUs free the host's {nt - nf:.0f} per ms would remain "
              f"(at most {nt / (nt - nf):.2f}x faster than now)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
