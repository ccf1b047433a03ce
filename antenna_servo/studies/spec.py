"""Study files: reading, validation, and expansion into runs.

A study file (TOML, YAML or JSON; the same keys in each, see docs/studies.md)
names the parameters to vary by "<component>.<variable>", their values (a grid)
or distributions (Monte Carlo), the stimulus, the stop time and the figures to
extract from each run.  Every problem is reported as one line naming the file,
the key and what is wrong (StudyError).

Values are in the FMU variable's own unit (the unit its modelDescription
declares, e.g. motor.coulomb_friction in the motor FMU's torque unit,
valve.hysteresis in mA); times are in s.
"""
import hashlib
import itertools
import json
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..orchestrator.execution import ALGORITHMS
from .figures import METRICS, DEFAULT_FIGURES
from .store import FORMULA_START
from ..fmi.files import unfit_input

SUFFIXES = {".toml": "toml", ".json": "json", ".yaml": "yaml", ".yml": "yaml"}
TOP_KEYS = {"study", "stimulus", "parameters", "grid", "monte_carlo", "figures", "plot"}
STUDY_KEYS = {"name", "parameter_set", "stop_time", "start_time", "output_interval", "algorithm",
              "step", "timeout"}
#: a study expands to at most this many runs (each run is a row kept in memory and on disk)
MAX_RUNS = 100_000
#: a study file may be at most this large, and a truncated normal keep this much of its mass
MAX_STUDY_BYTES = 16 << 20
MIN_TRUNCATED_MASS = 1e-3
#: the wall-clock limit of one run (s) unless the study sets study.timeout
DEFAULT_TIMEOUT = 1800.0
#: times (s) are at most this (the orchestrator's bound)
MAX_SECONDS = 1e9
#: integers are stored as 64-bit values
INT_RANGE = (-(2**63), 2**63 - 1)
NAME_CHARS = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,99}")
MC_KEYS = {"samples", "seed", "parameters"}
DISTRIBUTIONS = {
    "normal": ({"mean", "std"}, {"low", "high"}),
    "uniform": ({"low", "high"}, set()),
    "triangular": ({"low", "mode", "high"}, set()),
    "lognormal": ({"median", "sigma"}, set()),
    "choice": ({"values"}, {"weights"}),
}


class StudyError(Exception):
    """A study file that cannot be used: one line naming the file, key and problem."""

    exit_code = 2


@dataclass
class Figure:
    """One scalar extracted from each run: `metric` of `signal` over [start, stop] s
    (start None: the second half of the run; stop None: the end)."""
    name: str
    metric: str
    signal: str
    start: float = None
    stop: float = None
    reference: str = None          # signal whose mean crossings define the period (period only)


@dataclass
class Run:
    """One simulation of a study: the overrides it applies and its stable key."""
    index: int
    key: str
    values: dict                   # the varied parameters {"comp.var": value}
    sample: int = None             # Monte Carlo sample number (None for a pure grid)


@dataclass
class Study:
    path: Path
    name: str
    stop_time: float               # s
    start_time: float = None       # s (None: the SSD's default)
    parameter_set: str = None
    output_interval: float = 0.01  # s
    algorithm: str = "gauss-seidel"
    step: float = None             # s (None: negotiated)
    timeout: float = DEFAULT_TIMEOUT   # wall-clock limit of one run, s (not part of run keys)
    stimulus: dict = field(default_factory=dict)      # system input -> stimulus text
    fixed: dict = field(default_factory=dict)         # "comp.var" -> value, every run
    grid: dict = field(default_factory=dict)          # "comp.var" -> list of values
    axes: list = field(default_factory=list)          # grid axes: each a list of {"comp.var": value}
    distributions: dict = field(default_factory=dict) # "comp.var" -> {"dist": ..., ...}
    samples: int = 0
    seed: int = 0
    figures: list = field(default_factory=list)
    plot: dict = field(default_factory=dict)

    @property
    def kind(self):
        if self.distributions and self.grid:
            return "grid x monte-carlo"
        return "monte-carlo" if self.distributions else "grid"

    @property
    def varied(self):
        """Names of the parameters that vary between runs, in file order."""
        return list(self.grid) + [n for n in self.distributions if n not in self.grid]

    def experiment(self):
        """What every run shares (part of each run key)."""
        return {"parameter_set": self.parameter_set, "stop_time": self.stop_time,
                "start_time": self.start_time, "output_interval": self.output_interval,
                "algorithm": self.algorithm, "step": self.step, "stimulus": self.stimulus,
                "fixed": self.fixed}

    def runs(self):
        """The study's runs in a stable order (grid points x Monte Carlo samples).

        Monte Carlo sample i draws from numpy's default_rng([seed, i]), so a
        sample's values do not depend on how many samples the study has.
        """
        points = [{k: v for p in combo for k, v in p.items()}
                  for combo in itertools.product(*self.axes)] if self.axes else [{}]
        out = []
        shared = self.experiment()
        for point in points:
            for i in (range(self.samples) if self.distributions else [None]):
                values = dict(point)
                if i is not None:
                    rng = np.random.default_rng([self.seed, i])
                    for pname, d in self.distributions.items():
                        values[pname] = draw(rng, d)
                out.append(Run(len(out), run_key(shared, values), values, i))
        return out


def run_key(experiment, values):
    """Stable 16-hex-digit key of a run: SHA-256 of its experiment and parameter values."""
    blob = json.dumps({"experiment": experiment, "values": values}, sort_keys=True,
                      separators=(",", ":"), default=repr)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def draw(rng, d):
    """One value from distribution `d` (a validated dict)."""
    kind = d["dist"]
    if kind == "normal":
        lo, hi = d.get("low", -math.inf), d.get("high", math.inf)
        for _ in range(10000):      # truncated by rejection
            x = float(rng.normal(d["mean"], d["std"]))
            if lo <= x <= hi:
                return x
        raise ValueError("normal distribution: no draw inside [low, high]")
    if kind == "uniform":
        return float(rng.uniform(d["low"], d["high"]))
    if kind == "triangular":
        return float(rng.triangular(d["low"], d["mode"], d["high"]))
    if kind == "lognormal":
        return float(d["median"] * math.exp(rng.normal(0.0, d["sigma"])))
    if kind == "choice":
        values = d["values"]
        w = d.get("weights")
        p = None if w is None else np.asarray(w, float) / sum(w)
        return values[int(rng.choice(len(values), p=p))]
    raise ValueError(kind)


# ---------------------------------------------------------------------- reading
def _read_raw(path):
    kind = SUFFIXES.get(path.suffix.lower())
    if kind is None:
        raise StudyError(f"{path}: unknown study file type '{path.suffix}' "
                         f"(use {', '.join(sorted(SUFFIXES))})")
    why = unfit_input(path, MAX_STUDY_BYTES)
    if why is not None:
        raise StudyError(f"{path}: {why}")
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise StudyError(f"{path}: file not found") from None
    except UnicodeDecodeError as exc:
        raise StudyError(f"{path}: not a UTF-8 text file (byte {exc.start})") from None
    except OSError as exc:
        raise StudyError(f"{path}: cannot read ({exc.strerror})") from None
    try:
        if kind == "toml":
            data = tomllib.loads(text)
        elif kind == "json":
            data = json.loads(text)
        else:
            import yaml
            data = yaml.safe_load(text)
    except Exception as exc:    # the parsers' messages carry line and column
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise StudyError(f"{path}: not valid {kind.upper()}: {msg}") from None
    if not isinstance(data, dict):
        raise StudyError(f"{path}: the top level must be a table of keys")
    return data


def _is_number(x):
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return False
    if isinstance(x, int):
        return INT_RANGE[0] <= x <= INT_RANGE[1]
    return math.isfinite(x)


def _is_value(x):
    return _is_number(x) or isinstance(x, (bool, str))


def _param_name(path, where, name):
    comp, dot, var = str(name).partition(".")
    if not dot or not comp or not var:
        raise StudyError(f"{path}: {where}: '{name}' is not a parameter name of the form "
                         "<component>.<variable>")
    return str(name)


def _number(path, key, value, positive=False, nonneg=False, seconds=False):
    if not _is_number(value):
        raise StudyError(f"{path}: {key}: expected a finite number, got {_short(value)}")
    if seconds and abs(value) > MAX_SECONDS:
        raise StudyError(f"{path}: {key}: {value!r} s is beyond {MAX_SECONDS:.0e} s")
    if positive and value <= 0:
        raise StudyError(f"{path}: {key}: must be > 0, got {value!r}")
    if nonneg and value < 0:
        raise StudyError(f"{path}: {key}: must be >= 0, got {value!r}")
    return value


def _short(value):
    """repr of a value from a study file, cut to one short line."""
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _table(path, key, value):
    if not isinstance(value, dict):
        raise StudyError(f"{path}: {key}: expected a table, got {type(value).__name__}")
    return value


def _unknown(path, key, table, allowed):
    extra = sorted(set(table) - set(allowed))
    if extra:
        raise StudyError(f"{path}: {key}: unknown key '{extra[0]}' (allowed: "
                         f"{', '.join(sorted(allowed))})")


def _grid_values(path, key, spec, unique=True):
    """A grid axis: a list of values, or {start, stop, num} (linspace) / {start, stop,
    num, log = true} (geomspace)."""
    if isinstance(spec, list):
        if not spec:
            raise StudyError(f"{path}: {key}: the list of values is empty")
        for i, v in enumerate(spec):
            if not _is_value(v):
                raise StudyError(f"{path}: {key}[{i}]: expected a finite number (integers within "
                                 f"64 bits), boolean or string, got {_short(v)}")
        if unique and len({json.dumps(v) for v in spec}) != len(spec):
            raise StudyError(f"{path}: {key}: repeated values")
        return list(spec)
    if isinstance(spec, dict):
        _unknown(path, key, spec, {"start", "stop", "num", "log"})
        for k in ("start", "stop", "num"):
            if k not in spec:
                raise StudyError(f"{path}: {key}: a range needs start, stop and num (missing '{k}')")
        a = _number(path, f"{key}.start", spec["start"])
        b = _number(path, f"{key}.stop", spec["stop"])
        n = spec["num"]
        if not isinstance(n, int) or isinstance(n, bool) or not 1 <= n <= MAX_RUNS:
            raise StudyError(f"{path}: {key}.num: expected a whole number from 1 to {MAX_RUNS}, "
                             f"got {_short(n)}")
        log = spec.get("log", False)
        if not isinstance(log, bool):
            raise StudyError(f"{path}: {key}.log: expected true or false, got {log!r}")
        if log and (a <= 0 or b <= 0):
            raise StudyError(f"{path}: {key}: a logarithmic range needs start and stop > 0")
        if n > 1 and a == b:
            raise StudyError(f"{path}: {key}: start equals stop with num > 1")
        vals = np.geomspace(a, b, n) if log else np.linspace(a, b, n)
        if not log and all(isinstance(x, int) for x in (a, b)) and all(float(v).is_integer() for v in vals):
            return [int(round(v)) for v in vals]      # whole-number ends and steps: integers
        return [float(v) for v in vals]
    raise StudyError(f"{path}: {key}: expected a list of values or a table {{start, stop, num}}, "
                     f"got {spec!r}")


def _distribution(path, key, spec):
    spec = _table(path, key, spec)
    kind = spec.get("dist")
    if kind not in DISTRIBUTIONS:
        raise StudyError(f"{path}: {key}.dist: expected one of {', '.join(DISTRIBUTIONS)}, "
                         f"got {kind!r}")
    need, optional = DISTRIBUTIONS[kind]
    _unknown(path, key, spec, need | optional | {"dist"})
    for k in sorted(need):
        if k not in spec:
            raise StudyError(f"{path}: {key}: a {kind} distribution needs '{k}'")
    out = {"dist": kind}
    if kind == "choice":
        vals = spec["values"]
        if not isinstance(vals, list) or not vals or len(vals) > MAX_RUNS or \
                not all(_is_value(v) for v in vals):
            raise StudyError(f"{path}: {key}.values: expected a non-empty list of values")
        out["values"] = list(vals)
        if "weights" in spec:
            w = spec["weights"]
            if not isinstance(w, list) or len(w) != len(vals) or \
                    not all(_is_number(x) and x >= 0 for x in w) or sum(w) <= 0:
                raise StudyError(f"{path}: {key}.weights: expected {len(vals)} numbers >= 0 "
                                 "with a positive sum")
            out["weights"] = list(w)
        return out
    for k in need | (optional & set(spec)):
        out[k] = float(_number(path, f"{key}.{k}", spec[k]))
    if kind == "normal":
        _number(path, f"{key}.std", out["std"], nonneg=True)
        lo, hi = out.get("low", -math.inf), out.get("high", math.inf)
        if lo >= hi:
            raise StudyError(f"{path}: {key}: low must be below high")
        mass = _normal_mass(out["mean"], out["std"], lo, hi)
        if mass < MIN_TRUNCATED_MASS:      # drawing by rejection would not end
            raise StudyError(f"{path}: {key}: the normal distribution has {mass:.3g} of its mass "
                             f"inside [low, high]; at least {MIN_TRUNCATED_MASS:g} is needed "
                             "(move the bounds towards the mean or widen std)")
    if kind == "uniform" and not out["low"] < out["high"]:
        raise StudyError(f"{path}: {key}: low must be below high")
    if kind == "triangular" and not out["low"] <= out["mode"] <= out["high"] or \
            kind == "triangular" and out["low"] == out["high"]:
        raise StudyError(f"{path}: {key}: needs low <= mode <= high and low < high")
    if kind == "lognormal":
        _number(path, f"{key}.median", out["median"], positive=True)
        _number(path, f"{key}.sigma", out["sigma"], nonneg=True)
    return out


def _normal_mass(mean, std, lo, hi):
    """The probability of [lo, hi] under a normal distribution (std 0: a point mass)."""
    if std == 0:
        return 1.0 if lo <= mean <= hi else 0.0
    cdf = lambda x: 0.5 * math.erfc(-(x - mean) / (std * math.sqrt(2)))    # noqa: E731
    return cdf(hi) - cdf(lo)


def _figures(path, spec):
    if spec is None:
        return [Figure(**f) for f in DEFAULT_FIGURES]
    spec = _table(path, "figures", spec)
    if not spec:
        raise StudyError(f"{path}: figures: the table is empty (omit it for the default figures)")
    out = []
    for name, f in spec.items():
        key = f"figures.{name}"
        if str(name).startswith(FORMULA_START):    # a column a spreadsheet would evaluate
            raise StudyError(f"{path}: {key}: a figure name may not start with "
                             "=, +, -, @, a tab or CR (a spreadsheet would read it as a formula)")
        f = _table(path, key, f)
        _unknown(path, key, f, {"metric", "signal", "from", "to", "reference"})
        if "metric" not in f or "signal" not in f:
            raise StudyError(f"{path}: {key}: needs 'metric' and 'signal'")
        if f["metric"] not in METRICS:
            raise StudyError(f"{path}: {key}.metric: unknown metric {f['metric']!r} (choose one of "
                             f"{', '.join(METRICS)})")
        if not isinstance(f["signal"], str) or not f["signal"]:
            raise StudyError(f"{path}: {key}.signal: expected a system output or component.variable")
        a = _number(path, f"{key}.from", f["from"], nonneg=True) if "from" in f else None
        b = _number(path, f"{key}.to", f["to"], positive=True) if "to" in f else None
        if a is not None and b is not None and b <= a:
            raise StudyError(f"{path}: {key}: 'to' must be after 'from'")
        ref = f.get("reference")
        if ref is not None and (not isinstance(ref, str) or f["metric"] != "period"):
            raise StudyError(f"{path}: {key}.reference: only a period has a reference signal (a name)")
        out.append(Figure(str(name), f["metric"], f["signal"], a, b, ref))
    return out


def load_study(path):
    """Read and validate a study file; returns a Study (StudyError on any problem)."""
    path = Path(path)
    data = _read_raw(path)
    _unknown(path, "top level", data, TOP_KEYS)
    st = _table(path, "study", data.get("study", {}))
    _unknown(path, "study", st, STUDY_KEYS)
    if "stop_time" not in st:
        raise StudyError(f"{path}: study.stop_time: missing (the simulated time of each run, s)")
    stop = _number(path, "study.stop_time", st["stop_time"], positive=True, seconds=True)
    start = _number(path, "study.start_time", st["start_time"], nonneg=True, seconds=True) \
        if "start_time" in st else None
    if start is not None and start >= stop:
        raise StudyError(f"{path}: study.start_time: must be before stop_time")
    interval = _number(path, "study.output_interval", st.get("output_interval", 0.01),
                       positive=True, seconds=True)
    algorithm = st.get("algorithm", "gauss-seidel")
    if algorithm not in ALGORITHMS:
        raise StudyError(f"{path}: study.algorithm: expected one of {', '.join(ALGORITHMS)}, "
                         f"got {algorithm!r}")
    step = _number(path, "study.step", st["step"], positive=True, seconds=True) \
        if "step" in st else None
    timeout = _number(path, "study.timeout", st["timeout"], positive=True, seconds=True) \
        if "timeout" in st else DEFAULT_TIMEOUT
    pset = st.get("parameter_set")
    if pset is not None and not isinstance(pset, str):
        raise StudyError(f"{path}: study.parameter_set: expected a name such as \"az\", got {pset!r}")
    name = st.get("name", path.stem)
    # the name is the default output folder's name: one plain path component
    if not isinstance(name, str) or not NAME_CHARS.fullmatch(name):
        raise StudyError(f"{path}: study.name: {_short(name)} must be 1-100 letters, digits, '.', "
                         "'_' or '-', starting with a letter or digit (it names the output folder)")

    stim = _table(path, "stimulus", data.get("stimulus", {}))
    for k, v in stim.items():
        items = v if isinstance(v, list) else [v]
        if not items or not all(isinstance(s, str) and s for s in items):
            raise StudyError(f"{path}: stimulus.{k}: expected a stimulus text such as "
                             "\"step:3counts@0\" (or a list of them)")

    fixed = {}
    for k, v in _table(path, "parameters", data.get("parameters", {})).items():
        k = _param_name(path, "parameters", k)
        if not _is_value(v):
            raise StudyError(f"{path}: parameters.{k}: expected a number, boolean or string, got {v!r}")
        fixed[k] = v

    grid, axes = {}, []
    for k, v in _table(path, "grid", data.get("grid", {})).items():
        if "." not in k and isinstance(v, dict):     # an axis of parameters that move together
            if not v:
                raise StudyError(f"{path}: grid.{k}: empty axis (give 'comp.var' = [values...])")
            cols, n = {}, None
            for pk, pv in v.items():
                pk = _param_name(path, f"grid.{k}", pk)
                if pk in grid:
                    raise StudyError(f"{path}: grid.{k}.{pk}: already on another grid axis")
                vals = _grid_values(path, f"grid.{k}.{pk}", pv, unique=False)
                if n is not None and len(vals) != n:
                    raise StudyError(f"{path}: grid.{k}.{pk}: {len(vals)} values, but the axis's "
                                     f"other parameters have {n} (parameters on one axis move "
                                     "together and need as many values)")
                n = len(vals)
                cols[pk] = vals
            grid.update(cols)
            axes.append([{pk: cols[pk][i] for pk in cols} for i in range(n)])
            continue
        k = _param_name(path, "grid", k)
        if k in grid:
            raise StudyError(f"{path}: grid.{k}: already on another grid axis")
        grid[k] = _grid_values(path, f"grid.{k}", v)
        axes.append([{k: x} for x in grid[k]])

    mc = _table(path, "monte_carlo", data.get("monte_carlo", {}))
    _unknown(path, "monte_carlo", mc, MC_KEYS)
    dists, samples, seed = {}, 0, 0
    if mc:
        samples = mc.get("samples")
        if not isinstance(samples, int) or isinstance(samples, bool) or samples < 1:
            raise StudyError(f"{path}: monte_carlo.samples: expected a whole number >= 1, "
                             f"got {_short(samples)}")
        seed = mc.get("seed", 0)
        if not isinstance(seed, int) or isinstance(seed, bool) or not 0 <= seed <= INT_RANGE[1]:
            raise StudyError(f"{path}: monte_carlo.seed: expected a whole number >= 0, got {seed!r}")
        ps = _table(path, "monte_carlo.parameters", mc.get("parameters", {}))
        if not ps:
            raise StudyError(f"{path}: monte_carlo.parameters: no distributions given")
        for k, d in ps.items():
            k = _param_name(path, "monte_carlo.parameters", k)
            if k in grid:
                raise StudyError(f"{path}: monte_carlo.parameters.{k}: also swept in [grid]")
            dists[k] = _distribution(path, f"monte_carlo.parameters.{k}", d)
    if not grid and not dists:
        raise StudyError(f"{path}: nothing to vary: give a [grid] or a [monte_carlo] table")
    total = math.prod(len(a) for a in axes) * (samples if dists else 1)
    if total > MAX_RUNS:
        raise StudyError(f"{path}: the study expands to {total:.4g} runs; at most {MAX_RUNS} "
                         f"are supported in one study file (about {total * 2e-6:.3g} GB of rows "
                         "and run keys): split it into several studies")
    for k in list(grid) + list(dists):
        if k in fixed:
            raise StudyError(f"{path}: parameters.{k}: also varied by the study")

    figures = _figures(path, data.get("figures"))
    names = [f.name for f in figures]
    clash = set(names) & (set(grid) | set(dists) | {"run_key", "run_index", "sample", "status",
                                                    "message", "wall_time", "worker"})
    if clash:
        raise StudyError(f"{path}: figures.{sorted(clash)[0]}: name clashes with a result column")

    plot = _table(path, "plot", data.get("plot", {}))
    _unknown(path, "plot", plot, {"figure", "x", "y"})
    for k in ("x", "y"):
        if k in plot and plot[k] not in grid and plot[k] not in dists:
            raise StudyError(f"{path}: plot.{k}: {plot[k]!r} is not a varied parameter")
    if "figure" in plot and plot["figure"] not in names:
        raise StudyError(f"{path}: plot.figure: {plot['figure']!r} is not one of the figures "
                         f"({', '.join(names)})")

    return Study(path=path, name=name, stop_time=float(stop),
                 start_time=None if start is None else float(start), parameter_set=pset,
                 output_interval=float(interval), algorithm=algorithm,
                 step=None if step is None else float(step), timeout=float(timeout),
                 stimulus=dict(stim), fixed=fixed,
                 grid=grid, axes=axes, distributions=dists, samples=samples, seed=seed, figures=figures,
                 plot=dict(plot))
