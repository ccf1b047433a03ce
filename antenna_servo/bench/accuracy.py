"""Accuracy per cost of the default, the holds and the error-controlled step on the 40 s limit
cycle of the AZ, EL and Fig. 9 sets, against two judges: the monolithic reference (AZ) and a
converged run of the same FMUs (validation/hold_study.py): pressure amplitude and period error,
the largest pointwise pressure error, FMU steps and wall time per configuration.

    python -m antenna_servo.bench.accuracy [--stop-time 40] [--sets az,el,fig9]
"""
import argparse
import os
import platform
import sys
from pathlib import Path

from antenna_servo.validation import hold_study


def machine():
    """The CPU and core count the figures were measured on."""
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{model}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}"


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m antenna_servo.bench.accuracy", description=__doc__.splitlines()[0])
    p.add_argument("--stop-time", type=float, default=40.0, help="simulated s per run (default 40)")
    p.add_argument("--ssp", default=str(hold_study.SSP), help="the system package")
    p.add_argument("--sets", default=",".join(hold_study.PARAMETER_SETS),
                   help="parameter sets, comma-separated (default az,el,fig9)")
    args = p.parse_args(argv)
    if not Path(args.ssp).is_file():
        print(f"error: {args.ssp} not built; run `make ssp`", file=sys.stderr)
        return 2
    print(f"accuracy per cost: {args.stop_time:g} s limit cycle (3-count step) against the "
          f"reference model (AZ, 0.1 ms) and a converged run (zoh at "
          f"{hold_study.CONVERGED_STEP * 1e6:g} us, every block); limit cycle after 20 s; "
          f"on {machine()}")
    for line in hold_study.table_lines([])[:2]:
        print(line, flush=True)
    hold_study.study(stop_time=args.stop_time, ssp=args.ssp, with_converged=True,
                     parameter_sets=tuple(s for s in args.sets.split(",") if s),
                     progress=lambda r: print(hold_study.table_row(r), flush=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
