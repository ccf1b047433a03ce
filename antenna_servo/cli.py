"""`antenna-servo [--version] [--log-level LEVEL] COMMAND [ARGS]`: dispatch to the modules.

Each subcommand's arguments are parsed by the module that owns them (`antenna-servo run --help`
is `python -m antenna_servo.orchestrator run --help`); nothing is parsed twice.  Exit codes are the modules'
own (docs/orchestrator.md; 2 for a usage error everywhere).
"""
import argparse
import os
import sys
from pathlib import Path

from . import __version__

PROG = "antenna-servo"
LOG_LEVELS = ("error", "warning", "info", "debug")


def _fmus(argv):
    from antenna_servo.fmus.build import main
    return main(argv, prog=f"{PROG} build-fmus")


def _ssp(argv):
    from antenna_servo.servo_package.build import main
    return main(argv, prog=f"{PROG} build-ssp")


def _orchestrator(command):
    def go(argv):
        from antenna_servo.orchestrator.cli import main
        return main([command, *argv], prog=PROG)
    return go


def _sweep(argv):
    # studies build on the master; the console command, above both, joins them
    from antenna_servo.studies.cli import main
    return main(argv, prog=f"{PROG} sweep")


def _diagnose(argv):
    from antenna_servo.studies.diagnose import main
    return main(argv, prog=f"{PROG} diagnose")


def _validate(argv):
    # validation finds the built FMUs and package under ./build, as the other commands do
    os.environ.setdefault("ANTENNA_SERVO_BUILD", str(Path("build").resolve()))
    from antenna_servo.validation.__main__ import main
    return main(argv, prog=f"{PROG} validate")


def _linearize(argv):
    os.environ.setdefault("ANTENNA_SERVO_BUILD", str(Path("build").resolve()))
    from antenna_servo.validation.linearize import main
    return main(argv, prog=f"{PROG} linearize")


def _ecos_tool(argv):
    from antenna_servo.servo_package.ecos_tool import main
    return main(argv)


def _bench(argv):
    from antenna_servo.bench.__main__ import main
    return main(argv, prog=f"{PROG} bench")


# command -> (what it does, function(argv) -> exit code)
COMMANDS = {
    "build-fmus": ("build the six block FMUs and the variants into build/fmus "
                   "(--fmi 3: the FMI 3.0 edition, build/fmus3)", _fmus),
    "build-ssp": ("package the FMUs as build/antenna_servo.ssp", _ssp),
    "plan": ("print the negotiated schedule of a system", _orchestrator("plan")),
    "check": ("read and check a system without running it", _orchestrator("check")),
    "params": ("list every parameter: value, unit, [paper]/[assumed]/[design]/[derived] tag, origin",
               _orchestrator("params")),
    "run": ("simulate a system (CSV, Fig. 9 plot, summary)", _orchestrator("run")),
    "compare": ("overlay two or more results with their differences and limit-cycle figures",
                _orchestrator("compare")),
    "sweep": ("run a parameter sweep or Monte Carlo study on Dask", _sweep),
    "diagnose": ("estimate out-of-tolerance hardware parameters from a measured trace",
                 _diagnose),
    "validate": ("cross-checks and controller design: results/validation/report.md",
                 _validate),
    "linearize": ("rate- and position-loop frequency responses and margins from the coupled FMUs",
                  _linearize),
    "bench": ("benchmarks: FMU step cost, engines, studies", _bench),
    "ecos-tool": ("ecos's own command-line tool (from the ecospy wheel), runnable as installed",
                  _ecos_tool),
}


def build_parser():
    epilog = "commands:\n" + "\n".join(f"  {name:<11} {what}" for name, (what, _)
                                      in COMMANDS.items())
    epilog += f"\n\n`{PROG} COMMAND --help` shows a command's options."
    p = argparse.ArgumentParser(
        prog=PROG, formatter_class=argparse.RawDescriptionHelpFormatter, epilog=epilog,
        description="FMI co-simulation of the NASA/JPL 70-m antenna axis servo "
                    "(Hill 1988, TDA 42-95).")
    p.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    p.add_argument("--log-level", choices=LOG_LEVELS, default="warning",
                   help="messages `run` prints after the run, the FMUs' own included: error "
                        "(none), warning (default), info or debug (every message an FMU logged)")
    p.add_argument("command", choices=COMMANDS, metavar="COMMAND", help="one of the commands below")
    p.add_argument("args", nargs=argparse.REMAINDER, help="the command's own arguments")
    return p


def main(argv=None):
    """Exit code of one command (argparse exits 2 itself on a usage error)."""
    args = build_parser().parse_args(sys.argv[1:] if argv is None else list(argv))
    rest = list(args.args)
    if args.command == "run" and "--log-level" not in rest:
        rest = ["--log-level", args.log_level, *rest]
    return COMMANDS[args.command][1](rest) or 0


def run():
    """Console-script entry point."""
    argv = sys.argv[1:]
    try:
        code = main(argv)
    except SystemExit as exc:               # argparse: --help, --version, usage errors
        if isinstance(exc.code, str):
            print(exc.code, file=sys.stderr)
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    sys.exit(code)
