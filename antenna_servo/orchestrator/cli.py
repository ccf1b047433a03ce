"""Command line: `python -m antenna_servo.orchestrator {run,plan,check} SSP ...`.

A thin layer over the Python API (system.py).  Errors print one line
`error: ...` on stderr and exit with the error's code (errors.py); --debug
shows the traceback instead.  A run that fails mid-way keeps its CSV.
What only a domain layer knows (stimulus units such as the servo's encoder
counts, summary lines, its own plot) comes from the Report it registers
(reports.py); this module imports no such layer.
"""
import argparse
import os
import sys
import traceback
from pathlib import Path

from .errors import INTERRUPTED_EXIT_CODE, OrchestratorError, OutputError, RunTimeoutError
from .guard import HANG_GRACE_S
from .outputs import PARTIAL_SUFFIX, check_path, refuse_unless_regular
from ..fmi.process import exit_now
from ..fmi.text import say

EPILOG = """exit codes: 0 ok, 1 unexpected, 2 usage, 3 file missing, 4 corrupt/invalid file,
5 unsafe archive entry, 6 unknown component/connector/parameter, 7 type/unit/interface mismatch,
8 step refused, 9 algebraic loop, 10 FMU error, 11 non-finite value, 12 bad stimulus,
13 unsupported SSP feature, 14 output file cannot be written or is in use, 15 beyond a limit
(memory, schedule length, run length), 16 wall-clock timeout, 17 unsafe archive cache folder,
18 an FMU crashed its process (segfault, abort), 19 an FMU ended its process (exit()),
20 the FMUs' process beyond --fmu-memory, 130 interrupted (Ctrl-C, SIGTERM, SIGHUP)"""

STIMULUS_HELP = """NAME=KIND:ARGS, repeatable (stimuli on one input add up). KIND: step:VALUE[@T0],
ramp:RATE[@T0][~T1], sine:AMP,FREQ_HZ[,PHASE_DEG][@T0], chirp:AMP,F0_HZ,F1_HZ,DURATION[@T0]
(linear sweep), const:VALUE, csv:FILE[:COLUMN].
Values may carry units (rad, deg, mdeg, arcsec, ft.lbf, N.m, ...; the servo's layer adds
counts = encoder counts),
e.g. position_command=step:3counts@0"""


def _key_value(text, what):
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"{what} '{text}': expected NAME=VALUE")
    k, v = text.split("=", 1)
    return k.strip(), v.strip()


def _param_value(text):
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


def _add_system_args(p):
    p.add_argument("ssp", help="system: .ssp package, unpacked folder, or .ssd file "
                               "(pkg.ssp#Other.ssd selects another SSD)")
    p.add_argument("--parameter-set", metavar="NAME",
                   help="parameter set (.ssv stem or ParameterSet name in the package, or a path) "
                        "replacing the system-level .ssv bindings")
    p.add_argument("--parameter", action="append", default=[], metavar="COMP.VAR=VALUE",
                   help="override one parameter after all bindings (repeatable); a value may "
                        "carry a unit, converted to the parameter's: motor.coulomb_friction=60ft*lbf")
    p.add_argument("--swap", action="append", default=[], metavar="COMP=FMU",
                   help="replace a component's FMU for this run; its interface must match the "
                        "SSD connectors (repeatable)")
    p.add_argument("--port-map", action="append", default=[], metavar="COMP=FILE",
                   help="a swapped component's port names: a JSON/TOML table of "
                        "\"SSD connector\" = \"FMU variable\" (repeatable)")
    p.add_argument("--step", type=float, metavar="S",
                   help="the continuous blocks' step in s (sampled blocks keep their periods; "
                        "refused, with the reason, if it breaks a block's constraint)")
    p.add_argument("--uniform", action="store_true",
                   help="step every block at the base step (no multi-rate)")
    p.add_argument("--hold", action="append", default=[], metavar="HOLD|COMP.INPUT=HOLD",
                   help="hold on continuous-to-continuous connections: zoh, foh or soh "
                        "(extrapolated; the plan allows the step the hold keeps accurate); "
                        "default soh between blocks that declare their max_step, zoh elsewhere; "
                        "COMP.INPUT=HOLD for one connection (repeatable)")
    p.add_argument("--debug", action="store_true", help="show tracebacks")


def build_parser(prog="python -m antenna_servo.orchestrator"):
    parser = argparse.ArgumentParser(
        prog=prog,
        description="Co-simulate an SSP 1.0 or 2.0 system of FMI 2.0 and 3.0 co-simulation FMUs "
                    "with a negotiated, multi-rate, fixed-step master.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", metavar="{run,plan,check,params,compare}")
    sub.required = True

    p = sub.add_parser("plan", help="print the negotiated schedule (each block, its constraint, its step)",
                       description="Print the negotiated schedule: each block, its declared step "
                                   "constraint (after parameters) and the step it will take.",
                       epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    _add_system_args(p)

    p = sub.add_parser("params", help="list every parameter: value, unit, source tag, origin",
                       description="List the parameters of every component (or one): the value "
                                   "a run would apply, its unit, its source tag ([paper], "
                                   "[assumed], [design] or [derived], from the parameter set's "
                                   "description of the value, else the FMU's), and which file "
                                   "the value comes from.",
                       epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    _add_system_args(p)
    p.add_argument("--component", metavar="NAME", help="only this component")
    p.add_argument("--format", choices=("table", "csv", "json"), default="table")

    p = sub.add_parser("compare", help="overlay two or more result CSVs with their differences",
                       description="Compare results (CSV files that `run --csv FILE` wrote; "
                                   "their JSON sidecars name the system outputs and label the "
                                   "runs): per-signal differences to the first file, each run's "
                                   "oscillation figures side by side, and a PNG of overlays and "
                                   "differences.",
                       epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("files", nargs="+", metavar="CSV", help="result files; the first is the baseline")
    p.add_argument("--signal", action="append", default=[], metavar="COMP.VAR",
                   help="a column to compare (repeatable; default: 4 columns, the system outputs "
                        "first, then the columns that differ most, never a 0/1 flag)")
    p.add_argument("--plot", metavar="PNG", help="write the overlays and differences")
    p.add_argument("--table", metavar="TXT", help="also write the table to this file")
    p.add_argument("--debug", action="store_true", help="show tracebacks")

    p = sub.add_parser("check", help="read and check a system without running it",
                       description="Validate the SSP (schema, components, connectors, units, "
                                   "parameters, swaps) and print what was found.",
                       epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    _add_system_args(p)

    p = sub.add_parser("run", help="simulate the system",
                       description="Simulate the system and write the results.",
                       epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    _add_system_args(p)
    p.add_argument("--stop-time", type=float, metavar="S", help="stop time in s (default: the SSD's)")
    p.add_argument("--start-time", type=float, metavar="S", help="start time in s (default: the SSD's or 0)")
    p.add_argument("--algorithm", choices=("gauss-seidel", "jacobi"), default="gauss-seidel",
                   help="coupling scheme (default gauss-seidel: feedthrough evaluated in dependency order)")
    p.add_argument("--input", action="append", default=[], metavar="NAME=KIND:ARGS", help=STIMULUS_HELP)
    p.add_argument("--input-file", metavar="CSV",
                   help="CSV with a time column (s) and columns named after system inputs "
                        "(optionally 'name [unit]'); linear interpolation")
    p.add_argument("--output-interval", type=float, default=0.01, metavar="S",
                   help="time between recorded rows in s (default 0.01)")
    p.add_argument("--csv", metavar="FILE", help="stream results to this CSV (time,<comp>.<var>,...)")
    p.add_argument("--parquet", metavar="FILE", help="also write the kept rows as Parquet")
    p.add_argument("--mat", metavar="FILE", help="also write the kept rows as a MATLAB .mat file")
    p.add_argument("--record", action="append", default=[], metavar="PATTERN",
                   help="record these 'comp.var' (glob) or system outputs (default: all outputs)")
    p.add_argument("--plot", metavar="PNG", help="write a PNG of the run: the registered layer's figure (the servo's Fig. 9) "
                        "or one panel per system output")
    p.add_argument("--summary", action="store_true",
                   help="print step, wall time, real-time factor and the registered layer's lines "
                        "(the servo's limit-cycle amplitude/period) "
                        "(the default when neither --csv nor --plot is given)")
    p.add_argument("--coupling-tolerance", type=float, default=None, metavar="REL",
                   help="warn when a connection's largest per-step defect exceeds this fraction of "
                        "its peak value (default 0.2, and only on runs without the coupling-error "
                        "estimate, which judges the run's error)")
    p.add_argument("--check-step", type=float, nargs="?", const=1.0, metavar="WINDOW_S",
                   help="the coupling-error estimate over the first WINDOW_S s (default 1) "
                        "instead of the run's first fortieth, on the recorded signals too; reports "
                        "the estimated error of the chosen step")
    p.add_argument("--error-tolerance", type=float, default=0.05, metavar="REL",
                   help="warn when a connection's estimated coupling error (step doubling over "
                        "the run's first fortieth, at most 1 s) exceeds REL of the signal's range "
                        "there (default 0.05)")
    p.add_argument("--no-error-estimate", action="store_true",
                   help="skip that estimate (it costs about 5 %% of a run)")
    p.add_argument("--real-time", type=float, nargs="?", const=1.0, metavar="FACTOR",
                   help="pace the run at FACTOR x wall clock (default 1); reports overruns")
    p.add_argument("--keep", type=float, metavar="S",
                   help="keep only the last S seconds of rows in memory (the CSV gets them all; "
                        "the summary and plot use what is kept), so long runs use bounded memory")
    p.add_argument("--timeout", type=float, metavar="S",
                   help="wall-clock limit in s: the run stops there, keeps its rows and exits 16")
    p.add_argument("--max-memory", type=float, metavar="MIB",
                   help="memory the rows kept for the summary and plot may take (default 1024 "
                        "MiB); a longer run keeps the last rows that fit if it writes --csv, "
                        "else it is refused before it starts")
    p.add_argument("--isolate", action="store_true",
                   help="run the FMUs in a supervised child process: a crash, exit(), hang or "
                        "runaway memory in an FMU call ends the run with one line naming the "
                        "component and the call, the rows so far kept (exit 18, 19, 20, 16, "
                        "130); Ctrl-C, SIGTERM and --timeout stop it within 2 s whatever the "
                        "FMUs do")
    p.add_argument("--fmu-memory", type=float, metavar="MIB",
                   help="with --isolate: memory the FMUs' child process may take (default 4096 "
                        "MiB, or half the machine's memory if less); beyond it the run stops, "
                        "exit 20")
    p.add_argument("--error-control", action="append", default=[], metavar="COMP.INPUT=TOL",
                   help="variable step: the master picks the continuous blocks' step so that "
                        "the held input's estimated per-step defect on this connection (named by "
                        "either end) stays within TOL (the input's unit, or with a unit); it bounds "
                        "that local defect, not the run's error (docs/orchestrator.md); "
                        "repeatable, one per connection")
    p.add_argument("--profile", action="store_true",
                   help="measure time inside FMU calls and report the master's overhead")
    p.add_argument("--loop", choices=("auto", "c", "python"), default="auto",
                   help="what runs the ticks: the compiled loop (c), the generated Python "
                        "(python), or auto (default: c where it can, else Python); the same bits")
    p.add_argument("--quiet", action="store_true", help="no progress bar, no warnings")
    p.add_argument("--log-level", choices=("error", "warning", "info", "debug"), default="warning",
                   help="messages printed after the run: error (none), warning (default: the "
                        "FMUs' and the master's warnings), info or debug (also every other "
                        "message an FMU logged)")
    return parser


def _hold(args):
    """--hold values as System.plan/run take them."""
    spec = {}
    for h in args.hold:
        k, v = _key_value(h, "--hold") if "=" in h else ("*", h)
        spec[k] = v
    return spec or None


def _load(args):
    from .reports import units_of
    from .system import load
    swaps = dict(_key_value(s, "--swap") for s in args.swap)
    params = {k: _param_value(v) for k, v in (_key_value(s, "--parameter") for s in args.parameter)}
    port_maps = dict(_key_value(s, "--port-map") for s in args.port_map)
    return load(args.ssp, parameter_set=args.parameter_set, swaps=swaps, parameters=params,
                port_maps=port_maps, units=units_of(args.reports))


def cmd_plan(args, out):
    system = _load(args)
    plan = system.plan(step=args.step, uniform=args.uniform, hold=_hold(args))
    print(f"system '{system.name}': {args.ssp}", file=out)
    print(plan.describe(), file=out)
    if system.delayed_links:
        print("  Gauss-Seidel delays by one step: " + ", ".join(system.delayed_links)
              + " (loops through undeclared output dependencies)", file=out)
    return 0


def cmd_params(args, out):
    from . import params
    from .errors import UnknownReferenceError
    system = _load(args)
    if args.component is not None and args.component not in system.components:
        raise UnknownReferenceError(f"--component {args.component}: no such component (components: "
                                    f"{', '.join(system.components)})")
    print(params.text(system, args.component, args.format), file=out)
    return 0


def cmd_compare(args, out):
    from . import compare
    from .errors import StimulusError
    if len(args.files) < 2:
        raise StimulusError("compare needs at least two result files")
    check_path(args.plot, "--plot", (".png",))
    check_path(args.table, "--table")
    runs = [compare.Run(f) for f in args.files]
    names = compare.choose_signals(runs, args.signal or None)
    lines = compare.table(runs, names)
    print("\n".join(lines), file=out)
    if args.table:
        Path(args.table).write_text("\n".join(lines) + "\n", encoding="utf-8")
    if args.plot:
        compare.figure(runs, names, args.plot)
        print(f"wrote {args.plot}", file=out)
    return 0


def cmd_check(args, out):
    system = _load(args)
    print(system.describe(), file=out)
    print(f"  connections: {len(system.links)} into components, {len(system.system_outputs)} to "
          f"system outputs", file=out)
    print(f"  system inputs: {', '.join(system.system_inputs) or 'none'}; outputs: "
          f"{', '.join(system.system_outputs) or 'none'}", file=out)
    n = sum(len(p) for p in system.parameters.values())
    print(f"  parameters applied: {n}", file=out)
    if system.algebraic_loop:
        print("  algebraic loop: " + system.algebraic_loop + " (Jacobi only)", file=out)
    if system.delayed_links:
        print("  delayed one step under Gauss-Seidel (they close loops through outputs whose "
              "dependencies the FMUs do not declare): " + ", ".join(system.delayed_links), file=out)
    print(f"  Gauss-Seidel order: {', '.join(system.order)}", file=out)
    print(system.plan(step=args.step, uniform=args.uniform).describe(), file=out)
    return 0


def _summary(system, result, args, out, report):
    plan = result.plan
    print(f"{system.name}: {result.simulated_time:g} s simulated in {result.wall_time:.3f} s wall "
          f"({result.realtime_factor:.1f}x real time), {result.algorithm}", file=out)
    print(f"  step chosen: base {plan.base_step * 1e3:g} ms; " + ", ".join(
        f"{b.name} {plan.step_of(b.name) * 1e3:g} ms" for b in plan.blocks.values()), file=out)
    from . import holds
    used = {}
    for order in plan.holds.values():
        used[order] = used.get(order, 0) + 1
    if used:
        print("  holds: " + ", ".join(f"{holds.NAMES[o]} on {n} connection{'s' * (n > 1)}"
                                      for o, n in sorted(used.items(), reverse=True)), file=out)
    if result.fmu_time is not None:
        print(f"  time inside FMU calls {result.fmu_time:.3f} s, master overhead "
              f"{100 * result.master_overhead:.1f}% ({result.loop} loop)", file=out)
    for line in report.summary(system, result):      # the domain layer's own lines
        print("  " + line, file=out)
    checked = [c for c in result.coupling if c.checked]
    if checked:
        worst = max(checked, key=lambda c: c.relative)
        judged = (f"tolerance {100 * result.coupling_tolerance:.2g}%"
                  if args.coupling_tolerance is not None or result.error_estimate is None
                  else "a per-step figure: the estimate below judges the run")
        print(f"  largest coupling defect (continuous-to-continuous): {worst.label} "
              f"{worst.max_defect:.3g} {worst.unit} ({100 * worst.relative:.2g}% of its peak; "
              f"{judged})", file=out)
    if result.step_stats is not None:
        print(f"  {result.step_stats.describe()}", file=out)
    est = result.error_estimate
    if est is not None and est.links:
        label, e, r, u = est.worst()
        print(f"  coupling error estimate over the first {est.window:g} s (step doubling, "
              f"{est.step * 1e3:g} ms against {est.half_step * 1e3:g} ms): largest {e:.3g} {u} "
              f"in {label} ({100 * r:.2g}% of its range; tolerance "
              f"{100 * est.tolerance:.2g}%)", file=out)
    elif result.error_estimate_note:
        print(f"  no coupling error estimate: {result.error_estimate_note}", file=out)
    if result.step_check:
        sc = result.step_check
        items = [(n, e, sc["range"].get(n, 0.0)) for n, e in sc["error"].items()]
        rel = [(n, e / r if r > 0 else 0.0, e) for n, e, r in items]
        n, r, e = max(rel, key=lambda x: x[1])
        print(f"  step-doubling check over {sc['window']:g} s (step {sc['step'] * 1e3:g} ms vs "
              f"{sc['half_step'] * 1e3:g} ms): largest estimated error {e:.3g} "
              f"{result.units.get(n) or ''} in {n} ({100 * r:.2g}% of its range)", file=out)
    if args.real_time:
        print(f"  real-time pacing x{args.real_time:g}: {result.overruns} overruns"
              + (f", worst {result.max_lateness * 1e3:.3g} ms late" if result.overruns else ""), file=out)
    files = [f for f in (args.csv, args.plot) if f]
    if files:
        print("  wrote " + ", ".join(files), file=out)


def _plot_title(system, result, args):
    """The run in one line: system, parameter set, stimuli, swaps, algorithm and step."""
    parts = [f"{system.name}" + (f" [{args.parameter_set}]" if args.parameter_set else "")]
    if args.input:
        parts.append(", ".join(args.input))
    if args.swap:
        parts.append("swapped " + ", ".join(f"{c}={Path(f).name}" for c, f in
                                             (s.split("=", 1) for s in args.swap)))
    parts.append(f"{result.algorithm}, base step {result.plan.base_step * 1e3:g} ms")
    return "; ".join(parts[:-1]) + "\n" + parts[-1]


def _meta(system, result, inputs, status="complete", message=""):
    from .results import metadata
    return metadata(system, result, inputs, status, message)


def _write_sidecars(system, result, args, inputs, status="complete", message=""):
    """One JSON sidecar beside each result file (out.csv -> out.json), saying what made it."""
    from .results import sidecar_path, write_sidecar
    files = [f for f in (args.csv, args.plot, args.parquet, args.mat) if f]
    if not files:
        return
    meta = _meta(system, result, inputs, status, message)
    for target in dict.fromkeys(sidecar_path(f) for f in files):
        write_sidecar(target, meta)


def cmd_run(args, out):
    from .execution import RunOptions, execute
    system = _load(args)
    inputs = {}
    for spec in args.input:
        name, value = _key_value(spec, "--input")
        inputs.setdefault(name, []).append(value)
    progress = False if args.quiet else True
    check_path(args.plot, "--plot", (".png",))
    check_path(args.csv, "--csv")
    check_path(args.parquet, "--parquet", (".parquet",))
    check_path(args.mat, "--mat", (".mat",))
    from .results import sidecar_path
    for f in (args.csv, args.plot, args.parquet, args.mat):
        if f:
            refuse_unless_regular(sidecar_path(f), f"the sidecar of {f}")

    def on_hang(guard):     # an FMU call that never returns: report, keep the rows, leave
        kept = ""
        if args.csv:
            partial = Path(args.csv + PARTIAL_SUFFIX)
            if os.path.isfile(partial) and not os.path.islink(partial):
                os.replace(partial, args.csv)
                kept = f" (rows so far kept in {args.csv})"
        where = guard.hung_call()
        say("error", f"wall-clock limit of {guard.timeout:g} s reached and an FMU call "
                     f"{'(' + where + ') ' if where else ''}has not returned for "
                     f"{HANG_GRACE_S:g} s more{kept}")
        exit_now(RunTimeoutError.exit_code)

    max_memory = None if args.max_memory is None else args.max_memory * (1 << 20)
    try:
        options = RunOptions(stop_time=args.stop_time, start_time=args.start_time, inputs=inputs,
                             input_file=args.input_file, step=args.step, uniform=args.uniform,
                             algorithm=args.algorithm, output_interval=args.output_interval,
                             csv=args.csv, record=args.record or None,
                             coupling_tolerance=args.coupling_tolerance, check_step=args.check_step,
                             error_estimate=not args.no_error_estimate,
                             error_tolerance=args.error_tolerance,
                             real_time=args.real_time, progress=progress, timing=args.profile,
                             keep=args.keep, timeout=args.timeout, max_memory=max_memory,
                             on_hang=on_hang, hold=_hold(args),
                             isolate=args.isolate, loop=args.loop,
                             fmu_memory=None if args.fmu_memory is None
                             else args.fmu_memory * (1 << 20),
                             error_control=dict(_key_value(e, "--error-control")
                                                for e in args.error_control) or None)
        result = execute(system, options)
    except OrchestratorError as exc:
        if exc.result is not None:
            try:
                _write_sidecars(system, exc.result, args, inputs, "failed", str(exc))
            except OutputError:         # a full disk: the run's own error is the one to give
                pass
        if exc.result is not None and args.csv and not isinstance(exc, OutputError):
            exc.args = (f"{exc.args[0]} (results up to t={exc.result.time[-1] if len(exc.result.time) else exc.result.start_time:g} s "
                        f"kept in {args.csv})",)
        raise
    if args.parquet:
        result.write_parquet(args.parquet, _meta(system, result, inputs))
    if args.mat:
        result.write_mat(args.mat)
    _write_sidecars(system, result, args, inputs)
    if not args.quiet and args.log_level != "error":
        for w in result.warnings:
            say("warning", w)
    if not args.quiet and args.log_level in ("info", "debug"):
        for component, messages in result.messages.items():
            for status, text in messages:
                if status == "ok":        # warnings and errors are reported above or as errors
                    say("info", f"{component}: {text}")
    from .reports import choose
    report = choose(system, args.reports)
    if args.plot:
        report.plot(system, result, args.plot, title=_plot_title(system, result, args))
    if args.summary or not (args.csv or args.plot or args.parquet or args.mat):
        _summary(system, result, args, out, report)    # a bare run still reports what it did
    return 0


def main(argv=None, out=None, prog="python -m antenna_servo.orchestrator", reports=None):
    """Exit code of one command.  reports: the domain layers' Report objects (reports.py;
    default: those registered as entry points)."""
    out = out or sys.stdout
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(prog)
    args = parser.parse_args(argv)
    try:
        from .reports import registered
        args.reports = registered() if reports is None else list(reports)
        return {"run": cmd_run, "plan": cmd_plan, "check": cmd_check,
                "params": cmd_params, "compare": cmd_compare}[args.command](args, out)
    except argparse.ArgumentTypeError as exc:     # a malformed NAME=VALUE: a usage error
        say("error", exc)
        return 2
    except OrchestratorError as exc:
        if args.debug:
            traceback.print_exc()
        say("error", exc)
        return exc.exit_code
    except KeyboardInterrupt:
        say("error", "interrupted")
        return INTERRUPTED_EXIT_CODE
    except Exception as exc:   # a bug, not bad input: say so briefly
        if args.debug:
            traceback.print_exc()
        else:
            say("error", f"unexpected {type(exc).__name__}: {exc} (rerun with --debug for the "
                         "traceback)")
        return 1
