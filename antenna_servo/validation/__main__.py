"""python -m antenna_servo.validation [--out results/validation]: run the validation and write the report."""
import argparse
import sys

from . import report


def main(argv=None, prog="python -m antenna_servo.validation"):
    ap = argparse.ArgumentParser(prog=prog, description=__doc__)
    ap.add_argument("--out", default="results/validation", help="output folder")
    args = ap.parse_args(argv)
    path = report.write(args.out, log=lambda text: print(text, file=sys.stderr, flush=True))
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
