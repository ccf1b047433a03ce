"""`python -m antenna_servo.studies SSP --study FILE` (also `antenna-servo sweep SSP --study FILE`;
`--example NAME` runs one of the example studies installed with the package)."""
import argparse
import re
import sys
from pathlib import Path
from . import interrupt

EXAMPLES = Path(__file__).resolve().parent / "examples"

EXIT_FAILED_RUNS = 1       # the study ran, but some runs failed
EXIT_BAD_INPUT = 2         # a bad study file, package, scheduler or output folder
EXIT_INTERRUPTED = 130
EXIT_UNEXPECTED = 3        # a bug: reported in one line (--debug shows the traceback)
EXIT_OUTPUT = 14           # an output file that is not a regular file, or cannot be written (as the master's)
# 75: the scheduler was lost, or runs could not be run; resumable (studies.losses.ClusterLost)


def parser(prog="python -m antenna_servo.studies"):
    p = argparse.ArgumentParser(
        prog=prog, description="Run a parameter sweep or Monte Carlo study of an SSP system on "
        "Dask: one row per run (parameters, figures, status, wall time) in OUT/runs.csv and "
        "OUT/runs.parquet, written as runs finish; a rerun resumes, skipping finished runs.")
    p.add_argument("ssp", nargs="?", help="the system package (.ssp)")
    which = p.add_mutually_exclusive_group(required=True)
    which.add_argument("--study", help="study file (.toml, .yaml or .json)")
    which.add_argument("--example", metavar="NAME",
                       help=f"an example study shipped with the package: {', '.join(examples())} "
                            "(--list-examples shows what each does)")
    which.add_argument("--list-examples", action="store_true",
                       help="list the example studies and exit")
    p.add_argument("--scheduler", help="address of an existing Dask scheduler (tcp://host:port); "
                   "default: start a local cluster")
    p.add_argument("--workers", type=int, help="worker processes of the local cluster "
                   "(default: one per core)")
    p.add_argument("--out", help="output folder (default: results/studies/<study name>)")
    p.add_argument("--retry-failed", action="store_true", help="rerun runs stored as failed")
    p.add_argument("--allowed-failures", type=int, default=1,
                   help="worker deaths one run may cause before it is recorded as failed "
                   "(local cluster; default 1)")
    p.add_argument("--no-plot", action="store_true", help="do not write summary.png")
    p.add_argument("--progress", action="store_true", default=None,
                   help="show the progress bar even when stderr is not a terminal")
    p.add_argument("--check", action="store_true",
                   help="check the study against the system, list its runs and exit")
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    return p


def examples():
    """{name: file} of the example studies (studies/examples/*.toml)."""
    return {f.stem: f for f in sorted(EXAMPLES.glob("*.toml"))}


def example(name):
    """The example study file called `name` ('monte_carlo' and 'monte-carlo' find montecarlo)."""
    key = name.lower().replace("_", "").replace("-", "")
    for stem, f in examples().items():
        if stem.replace("_", "").replace("-", "") == key:
            return f
    from .spec import StudyError
    raise StudyError(f"--example {name}: no such example study (examples: "
                     f"{', '.join(examples())})")


def _describe_examples():
    for stem, f in examples().items():
        first = next((line.lstrip("# ").strip() for line in f.read_text().splitlines()
                      if line.startswith("#")), "")
        print(f"{stem:<12} {re.split(r' [(]|[.] ', first)[0].rstrip('.')}")


def main(argv=None, prog="python -m antenna_servo.studies"):
    """Command-line entry point; returns the process exit code."""
    p = parser(prog)
    args = p.parse_args(argv)
    if args.list_examples:
        _describe_examples()
        return 0
    if args.ssp is None:
        p.error("the system package (.ssp) is required")
    interrupt.install()      # Ctrl-C, SIGTERM and SIGHUP stop a study: 130, resumable
    from .losses import ClusterLost
    from .spec import StudyError, load_study
    from .store import StoreError
    from .study import check_against_system, run_study
    from antenna_servo import orchestrator
    from antenna_servo.orchestrator.errors import OutputError
    from antenna_servo.fmi.text import one_line, say
    try:
        if args.workers is not None and args.workers < 1:
            raise StudyError(f"--workers {args.workers}: must be at least 1")
        if args.allowed_failures < 0:
            raise StudyError(f"--allowed-failures {args.allowed_failures}: must be >= 0")
        study = load_study(args.study or example(args.example))
        if args.check:
            check_against_system(study, args.ssp)
            runs = study.runs()
            print(f"study '{study.name}' ({study.kind}): {len(runs)} runs of {study.stop_time:g} s; "
                  f"varied: {', '.join(study.varied)}; figures: "
                  f"{', '.join(f.name for f in study.figures)}")
            return 0
        report = run_study(study, args.ssp, out=args.out, scheduler=args.scheduler,
                           workers=args.workers, progress=args.progress,
                           retry_failed=args.retry_failed, allowed_failures=args.allowed_failures,
                           plot=not args.no_plot, log=lambda m: print(one_line(m), file=sys.stderr))
    except KeyboardInterrupt:
        print("interrupted: the finished runs are stored; run the same command again to resume",
              file=sys.stderr)
        return EXIT_INTERRUPTED
    except ClusterLost as exc:
        say("error", exc)
        return exc.exit_code
    except (StudyError, StoreError) as exc:
        if args.debug:
            raise
        say("error", exc)
        return EXIT_BAD_INPUT
    except orchestrator.OrchestratorError as exc:
        if args.debug:
            raise
        say("error", exc)
        return EXIT_OUTPUT if isinstance(exc, OutputError) else EXIT_BAD_INPUT
    except Exception as exc:    # a bug, not bad input: one line all the same
        if args.debug:
            raise
        say("error", f"unexpected {type(exc).__name__}: {exc} (rerun with --debug for the "
                     "traceback)")
        return EXIT_UNEXPECTED
    n = len(report.executed)
    print(f"{report.total} runs: {report.skipped} already done, {n} run now "
          f"({report.ok} ok, {report.failed} failed)" +
          (f" in {report.elapsed:.1f} s on {report.workers} workers "
           f"({report.runs_per_minute:.1f} runs/min)" if n else ""))
    print(f"results: {report.out / 'runs.csv'}, {report.out / 'runs.parquet'}"
          + (f"; plot: {report.plot}" if report.plot else ""))
    if report.stored_failed:      # skipped, but not successful: a resume must not look clean
        say("error", f"{len(report.stored_failed)} of the runs already done had failed (first: "
                     f"{report.stored_failed[0]}); --retry-failed runs them again")
    return EXIT_FAILED_RUNS if report.failed or report.stored_failed else 0
