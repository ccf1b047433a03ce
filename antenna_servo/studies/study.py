"""run_study: check a study against its system, then run what is not yet done."""
import hashlib
from pathlib import Path

from .execute import Progress, Report, close_client, execute, start_client
from ..orchestrator.outputs import refuse_unless_regular
from .plot import summary_plot
from .spec import Study, StudyError, load_study
from .store import ResultStore


def check_against_system(study, package):
    """Load the system once here to check the study's names, types and signals.

    Returns {column: unit} for the varied parameters and figures.  Raises
    StudyError naming the study file and key at fault.
    """
    from antenna_servo import orchestrator
    from antenna_servo.servo import system as servo_system
    where = study.path
    try:
        base = servo_system.load(package, parameter_set=study.parameter_set)
    except orchestrator.OrchestratorError as exc:
        key = " (study.parameter_set)" if study.parameter_set else ""
        raise StudyError(f"{where}: the system cannot be loaded{key}: {exc}") from None
    # every parameter name and every kind of value it takes, on top of the parameter set
    samples = {}
    for name, v in study.fixed.items():
        samples.setdefault(name, {})[type(v)] = ("parameters", v)
    for name, values in study.grid.items():
        for v in values:
            samples.setdefault(name, {}).setdefault(type(v), ("grid", v))
    for name, d in study.distributions.items():
        vals = d["values"] if d["dist"] == "choice" else [0.0]
        for v in vals:
            samples.setdefault(name, {}).setdefault(type(v), ("monte_carlo.parameters", v))
    for name, kinds in samples.items():
        for table, value in kinds.values():
            try:
                servo_system.load(package, parameter_set=study.parameter_set,
                                  parameters={name: value})
            except orchestrator.OrchestratorError as exc:
                msg = str(exc).split(": ", 1)[-1] if "parameter override" in str(exc) else str(exc)
                raise StudyError(f"{where}: {table}.{name} = {value!r}: {msg}") from None
    for name in study.stimulus:
        comp = name.split(".", 1)[0]
        if name not in base.system_inputs and comp not in base.components:
            raise StudyError(f"{where}: stimulus.{name}: no system input '{name}' (system inputs: "
                             f"{', '.join(sorted(base.system_inputs))})")
        try:      # parsed against the input's unit and evaluated, as each run will
            base.check_inputs({name: study.stimulus[name]}, step=study.step)
        except orchestrator.OrchestratorError as exc:
            raise StudyError(f"{where}: stimulus.{name} = {study.stimulus[name]!r}: "
                             f"{str(exc).split(': ', 1)[-1]}") from None
    signals = set(base.system_outputs) | set(base.default_columns())
    for f in study.figures:
        for key, sig in (("signal", f.signal), ("reference", f.reference)):
            if sig is not None and sig not in signals:
                raise StudyError(f"{where}: figures.{f.name}.{key}: no recorded signal '{sig}' "
                                 f"(system outputs: {', '.join(sorted(base.system_outputs))}; "
                                 "or a component output such as structure.encoder_counts)")
    units = {}
    for name in study.varied:
        comp, var = name.split(".", 1)
        v = base.infos[comp].variables.get(var)
        units[name] = (v.unit or "") if v is not None else ""
    for f in study.figures:
        if f.metric == "period":
            units[f.name] = "s"
        elif f.metric == "sustained":
            units[f.name] = "1"
        else:
            sig = f.signal
            if sig in base.system_outputs:
                units[f.name] = base.system_outputs[sig][4] or ""
            else:
                comp, var = sig.split(".", 1)
                units[f.name] = base.infos[comp].variables[var].unit or ""
    return units


def _types(study):
    out = {}
    for name in study.varied:
        vals = study.grid.get(name) or (study.distributions[name].get("values")
                                        if study.distributions[name]["dist"] == "choice" else [0.0])
        if all(isinstance(v, bool) for v in vals):
            out[name] = "bool"
        elif all(isinstance(v, int) and not isinstance(v, bool) for v in vals):
            out[name] = "int"
        elif all(isinstance(v, str) for v in vals):
            out[name] = "str"
        else:
            out[name] = "float"
    return out


def default_out(study):
    return Path("results") / "studies" / study.name


def run_study(study, package, out=None, scheduler=None, workers=None, progress=None,
              retry_failed=False, allowed_failures=1, client=None, plot=True, log=None):
    """Run (or resume) a study; returns a Report.

    study: a Study or the path of a study file; package: path of the .ssp;
    out: output folder (default results/studies/<study name>); scheduler:
    tcp://host:port of an existing Dask scheduler (None: a local cluster of
    `workers` processes, default one per core); client: an existing
    distributed.Client to use instead; progress: progress bar (None: on a
    terminal); retry_failed: rerun runs stored as failed; allowed_failures:
    worker deaths a run may cause before it is recorded as failed (local
    cluster); plot: write summary.png at the end.
    """
    if not isinstance(study, Study):
        study = load_study(study)
    package = Path(package)
    if not package.is_file():
        raise StudyError(f"{package}: system package not found")
    units = check_against_system(study, package)
    runs = study.runs()
    out = Path(out) if out else default_out(study)
    figures = [f.name for f in study.figures]
    digest = hashlib.sha256(package.read_bytes()).hexdigest()
    meta = {"study": study.name, "kind": study.kind, "study_file": str(study.path),
            "study_text": study.path.read_text(encoding="utf-8"), "package": str(package),
            "package_sha256": digest, "runs": len(runs), "units": units,
            "experiment": study.experiment()}
    if plot:
        refuse_unless_regular(out / "summary.png", "study output")
    store = ResultStore(out, study.varied, figures, _types(study), meta)
    old_meta = store.meta_path
    previous = None
    if old_meta.exists():
        import json
        try:
            previous = json.loads(old_meta.read_text(encoding="utf-8")).get("package_sha256")
        except ValueError:
            previous = None
    done = store.open(retry_failed=retry_failed)
    known = {r.key for r in runs}
    pending = [r for r in runs if r.key not in done]
    report = Report(out=out, total=len(runs), skipped=len(runs) - len(pending))
    report.stored_failed = [store.rows[r.key]["message"] for r in runs
                            if r.key in done and store.rows[r.key]["status"] != "ok"]
    say = log or (lambda m: None)
    if previous and previous != digest and done & known:
        say(f"note: {out} holds runs made with another build of the package "
            f"(sha256 {previous[:12]}, now {digest[:12]})")
    if store.recovered:
        say(f"note: dropped {store.recovered} partly written row(s) from {store.csv_path}")
    bar = Progress(len(runs), report.skipped, enabled=progress)
    cluster = None
    own = client is None
    try:
        if pending:
            if own:
                client, cluster = start_client(scheduler, workers, allowed_failures)
            prefix = f"study-{hashlib.sha256(study.name.encode()).hexdigest()[:8]}"
            execute(study, package, store, pending, client, bar, report, prefix)
    except KeyboardInterrupt:
        report.interrupted = True
        raise
    finally:
        bar.close()
        store.close()
        close_client(client if own else None, cluster)
        if plot and not report.interrupted:
            report.plot = _plot(study, store, units, out)
    return report


def _plot(study, store, units, out):
    spec = study.plot
    figure = spec.get("figure") or study.figures[0].name
    x = spec.get("x") or study.varied[0]
    y = spec.get("y")
    if y is None and "x" not in spec and len(study.axes) >= 2:
        others = [a for a in study.axes if x not in a[0]]
        y = next(iter(others[0][0])) if others else None
    rows = [r for k, r in store.rows.items()]
    if not rows:
        return None
    try:
        float(rows[0][x])
        if y is not None:
            float(rows[0][y])
    except (TypeError, ValueError):
        return None
    others = [n for n in study.varied if n not in (x, y)]
    axis_of_x = next((a for a in study.axes if x in a[0]), [{}])
    others = [n for n in others if n not in axis_of_x[0]]
    note = f" (mean over {', '.join(others)})" if others and study.grid else ""
    return summary_plot(rows, figure, x, y, out / "summary.png", units,
                        title=f"{study.name}: {figure}{note}")
