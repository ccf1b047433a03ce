"""A run's Result (recorded signals and statistics; CouplingDefect per connection), and what a
run leaves beside its rows: a JSON sidecar saying what produced them, and the rows
as a pandas DataFrame, a Parquet file or a MATLAB .mat file.

The sidecar of `out.csv` is `out.json`: the package and its SHA-256, the parameter set, the
overrides and swaps, the stimuli, the step plan, the algorithm, start and stop time, whether
the run completed (or why not), and the versions of Python, numpy, fmpy and this project.
"""
import json
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .outputs import replace_with
from .holds import NAMES as HOLD_NAMES


@dataclass
class CouplingDefect:
    """Largest coupling defect of one connection over a run (units of its destination)."""
    label: str
    destination_kind: str          # the destination block's step-constraint kind
    max_defect: float
    peak: float                    # largest |value| carried
    unit: str
    checked: bool                  # held inputs of continuous blocks are checked against the tolerance

    @property
    def relative(self):
        return self.max_defect / self.peak if self.peak > 0 else 0.0


@dataclass
class Result:
    """Recorded signals and run statistics.  Index with a column name ('comp.var') or a
    system output connector name; `time` is in s."""
    time: np.ndarray
    columns: list
    data: np.ndarray
    plan: object
    algorithm: str
    start_time: float
    stop_time: float
    aliases: dict = field(default_factory=dict)   # system output -> (column, factor, offset)
    units: dict = field(default_factory=dict)     # column or output -> unit
    wall_time: float = 0.0
    coupling: list = field(default_factory=list)
    coupling_tolerance: float = 0.0
    warnings: list = field(default_factory=list)
    messages: dict = field(default_factory=dict)  # component -> [(status, message)]
    step_check: object = None
    error_estimate: object = None   # error_estimate.Estimate of the run's first window, or None
    error_estimate_note: str = ""   # why a run has no estimate
    step_stats: object = None    # adaptive.StepStats of an error-controlled run, else None
    overruns: int = 0
    max_lateness: float = 0.0
    complete: bool = False
    csv_path: object = None
    fmu_time: object = None      # s inside FMU calls during the run (timing=True), else None
    loop: str = ""               # what ran the ticks: 'c', or 'python (why)'
    ended_by: object = None      # the component that ended the simulation itself, if one did

    @property
    def master_overhead(self):
        """Fraction of the run's wall time spent outside FMU calls (timing=True), else None."""
        if self.fmu_time is None or self.wall_time <= 0:
            return None
        return max(0.0, 1.0 - self.fmu_time / self.wall_time)

    def __getitem__(self, name):
        if name in self.aliases:
            col, f, o = self.aliases[name]
            return self.data[:, self.columns.index(col)] * f + o
        if name in self.columns:
            return self.data[:, self.columns.index(name)]
        raise KeyError(f"no recorded signal '{name}' (columns: {', '.join(self.columns)})")

    @property
    def simulated_time(self):
        return (self.time[-1] - self.start_time) if len(self.time) else 0.0

    @property
    def realtime_factor(self):
        return self.simulated_time / self.wall_time if self.wall_time > 0 else float("inf")

    def to_dataframe(self):
        """The kept rows as a pandas DataFrame indexed by time (units in .attrs['units'])."""
        return to_dataframe(self)

    def write_parquet(self, path, meta=None):
        return write_parquet(self, path, meta)

    def write_mat(self, path):
        return write_mat(self, path)

    def coupling_warnings(self):
        return [c for c in self.coupling if c.checked and c.relative > self.coupling_tolerance]


def project_version():
    try:
        from importlib.metadata import version
        return version("antenna-servo")
    except Exception:
        return "unknown"


def _sha256(path):
    p = Path(path)
    if p.is_dir():
        p = p / "SystemStructure.ssd"
    import hashlib     # imported where used: the Result is imported by every run, these not
    h = hashlib.sha256()
    try:
        with open(p, "rb") as f:
            for chunk in iter(lambda: f.read(1 << 20), b""):
                h.update(chunk)
    except OSError:
        return None
    return h.hexdigest()


def metadata(system, result, inputs=None, status="complete", message=""):
    """The sidecar's content for `result` of `system` (a dict of JSON types)."""
    import platform
    import fmpy
    import numpy
    plan = result.plan
    return {
        "system": system.name,
        "package": str(system.spec.source or system.spec.ssd_file),
        "package_sha256": _sha256(system.spec.source or system.spec.ssd_file),
        "parameter_set": getattr(system, "parameter_set", None),
        "overrides": {k: v for k, v in (getattr(system, "overrides", None) or {}).items()},
        "swaps": {k: str(v) for k, v in system.swaps.items()},
        "stimuli": {k: [str(s) for s in (v if isinstance(v, (list, tuple)) else [v])]
                    for k, v in (inputs or {}).items()},
        "algorithm": result.algorithm,
        "start_time_s": result.start_time, "stop_time_s": result.stop_time,
        "plan": {"base_step_s": plan.base_step, "reason": plan.reason,
                 "blocks": {n: {"constraint": b.constraint_text(), "step_s": plan.step_of(n),
                                "factor": b.factor} for n, b in plan.blocks.items()},
                 "holds": {l.label: HOLD_NAMES[plan.holds.get(l.index, 0)]
                           for l in system.links if l.src is not None}},
        "columns": {c: result.units.get(c) or "" for c in result.columns},
        "error_estimate": (result.error_estimate.as_dict() if result.error_estimate is not None
                           else {"none": result.error_estimate_note}),
        # the system's outputs as the CSV columns that carry them (compare shows these first)
        "system_outputs": {name: f"{comp}.{var}" for name, (comp, var, *_)
                           in system.system_outputs.items()},
        "status": status, "message": message, "ended_by": result.ended_by,
        "rows_in_memory": int(len(result.time)), "wall_time_s": result.wall_time,
        "warnings": list(result.warnings),
        "versions": {"antenna-servo": project_version(), "python": sys.version.split()[0],
                     "platform": platform.platform(), "numpy": numpy.__version__,
                     "fmpy": fmpy.__version__},
    }


def sidecar_path(path):
    return Path(path).with_suffix(".json")


def write_sidecar(path, meta):
    """Write `meta` as the sidecar of the result file `path` (atomic); returns its path."""
    target = sidecar_path(path)
    text = json.dumps(meta, indent=2, default=str) + "\n"
    replace_with(target, lambda f: f.write(text.encode("utf-8")), "sidecar")
    return target


def labelled(result):
    """Column labels with units: 'motor.pressure [psi]' (no brackets when unitless)."""
    return [f"{c} [{result.units[c]}]" if result.units.get(c) else c for c in result.columns]


def to_dataframe(result):
    """The kept rows as a pandas DataFrame indexed by time (s); column names as recorded, their
    units in `DataFrame.attrs['units']`."""
    import pandas as pd
    df = pd.DataFrame(result.data, columns=list(result.columns))
    df.index = pd.Index(result.time, name="time")
    df.attrs["units"] = {c: result.units.get(c) or "" for c in result.columns}
    return df


def write_parquet(result, path, meta=None):
    """The kept rows as Parquet (a time column, one per recorded variable; units and the
    sidecar's content in the schema metadata)."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    arrays = [pa.array(result.time)] + [pa.array(result.data[:, i]) for i in range(len(result.columns))]
    fields = [pa.field("time", pa.float64(), metadata={"unit": "s"})] + [
        pa.field(c, pa.float64(), metadata={"unit": result.units.get(c) or ""}) for c in result.columns]
    schema = pa.schema(fields, metadata={"run": json.dumps(meta or {}, default=str)})
    table = pa.Table.from_arrays(arrays, schema=schema)
    replace_with(path, lambda f: pq.write_table(table, f), "--parquet")
    return Path(path)


def write_mat(result, path):
    """The kept rows as a MATLAB .mat file: `time` and one matrix `data` (rows x columns), with
    `columns` and `units` as cell arrays of strings."""
    import numpy as np
    from scipy.io import savemat
    content = {"time": np.asarray(result.time), "data": np.asarray(result.data),
               "columns": np.array(list(result.columns), dtype=object),
               "units": np.array([result.units.get(c) or "" for c in result.columns], dtype=object)}
    replace_with(path, lambda f: savemat(f, content, do_compression=True), "--mat")
    return Path(path)
