"""Accuracy per cost of the holds and the error-controlled step on the 40 s AZ limit cycle,
against the monolithic reference (validation/hold_study.py): pressure amplitude and period
error, FMU steps and wall time per configuration.

    python -m antenna_servo.bench.accuracy [--stop-time 40]
"""
import argparse
import sys
from pathlib import Path

from antenna_servo.validation import hold_study


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m antenna_servo.bench.accuracy", description=__doc__.splitlines()[0])
    p.add_argument("--stop-time", type=float, default=40.0, help="simulated s per run (default 40)")
    p.add_argument("--ssp", default=str(hold_study.SSP), help="the system package")
    args = p.parse_args(argv)
    if not Path(args.ssp).is_file():
        print(f"error: {args.ssp} not built; run `make ssp`", file=sys.stderr)
        return 2
    print(f"accuracy per cost: {args.stop_time:g} s AZ limit cycle against the reference model "
          "(0.1 ms); limit cycle after 20 s")
    for line in hold_study.table_lines([])[:2]:
        print(line, flush=True)
    hold_study.study(stop_time=args.stop_time, ssp=args.ssp,
                     progress=lambda r: print(hold_study.table_row(r), flush=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
