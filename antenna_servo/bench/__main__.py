"""`make bench`: every benchmark of the project, one after another (figures, not assertions)."""
import argparse
import sys

from antenna_servo.bench import (accuracy, case_cost, diagnosis, diagnosis_coverage, engines,
                                 fmu_step_cost, isolation, portable_cost, sweep)

PARTS = ("steps", "portable", "case", "isolation", "engines", "studies", "accuracy", "diagnosis",
         "coverage")


def main(argv=None, prog="python -m antenna_servo.bench"):
    p = argparse.ArgumentParser(prog=prog, description=__doc__.split(":", 1)[1].strip())
    p.add_argument("--fmus", default="build/fmus", help="folder of the built FMUs (default build/fmus)")
    p.add_argument("--ssp", default="build/antenna_servo.ssp",
                   help="the system package (default build/antenna_servo.ssp)")
    p.add_argument("--portable-fmus", default="build/portable/fmus",
                   help="folder of the portable FMUs (default build/portable/fmus)")
    p.add_argument("--stock-ssp", default="build/antenna_servo_stock.ssp",
                   help="the package on pythonfmu's stock binary (default build/antenna_servo_stock.ssp)")
    p.add_argument("--only", choices=PARTS, action="append",
                   help="run only this part (repeatable): steps = per-block FMU step cost, "
                        "portable = portable against lean FMUs and the child process for a "
                        "host on another Python (start-up and per step), "
                        "case = the AZ case's instructions per ms (FMUs' and host's), compiled "
                        "and Python loop, native and stock binary, "
                        "isolation = the AZ case in-process against supervised, "
                        "engines = orchestrator against libcosim, ecos and fmpy, studies = Dask, "
                        "accuracy = the default, holds and error-controlled step against the reference and a converged run, "
                        "diagnosis = one six-parameter diagnosis on 2 workers, "
                        "coverage = 30 random fault cases diagnosed (seed 1)")
    args = p.parse_args(argv)
    parts = (("steps", "Per-block FMU step cost", lambda: fmu_step_cost.main(["--fmus", args.fmus])),
             ("portable", "Portable against lean FMUs, and the child process for another Python",
              lambda: portable_cost.main(["--fmus", args.fmus, "--portable", args.portable_fmus])),
             ("case", "The AZ case in instructions: compiled and Python loop, native and stock binary",
              lambda: case_cost.main(["--ssp", args.ssp, "--stock-ssp", args.stock_ssp])),
             ("isolation", "The AZ case with its FMUs in-process and supervised in a child process",
              lambda: isolation.main(["--ssp", args.ssp])),
             ("engines", "Orchestrator against libcosim, ecos and fmpy",
              lambda: engines.main(["--ssp", args.ssp, "--stock-ssp", args.stock_ssp])),
             ("studies", "Studies on Dask", lambda: sweep.main(["--ssp", args.ssp])),
             ("accuracy", "Accuracy per cost: the default, holds and error-controlled step",
              lambda: accuracy.main(["--ssp", args.ssp])),
             ("diagnosis", "Diagnosis from a trace: six parameters, 2 workers",
              lambda: diagnosis.main(["--ssp", args.ssp, "--workers", "2"])),
             ("coverage", "Diagnosis coverage: 30 random fault cases, six parameters, 2 workers",
              lambda: diagnosis_coverage.main(["--ssp", args.ssp, "--workers", "2",
                                               "--cases", "30", "--seed", "1"])))
    for key, title, run in parts:
        if args.only and key not in args.only:
            continue
        print(f"\n== {title}", flush=True)
        run()
    return 0


if __name__ == "__main__":
    sys.exit(main())
