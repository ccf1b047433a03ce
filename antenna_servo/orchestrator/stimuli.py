"""Stimuli for system inputs: step, ramp, sine, constant and CSV (manipulators).

Command-line form NAME=KIND:ARGS, with values that may carry a unit
(converted to the input connector's unit):

  step:VALUE[@T0]             0 before T0 (default 0 s), VALUE from T0 on
  ramp:RATE[@T0][~T1]         RATE (e.g. 0.01deg/s) from T0, held after T1
  sine:AMP,FREQ_HZ[,PHASE_DEG][@T0]   AMP*sin(2*pi*f*(t-T0) + phase) from T0
  chirp:AMP,F0_HZ,F1_HZ,DURATION[@T0]   linear sweep from F0 to F1 Hz over DURATION
                              (s, or with a time unit: 20s, 500ms) from T0:
                              AMP*sin(2*pi*(F0*tau + (F1-F0)*tau^2/(2*DURATION))),
                              tau = t-T0, instantaneous frequency F0 + (F1-F0)*tau/DURATION;
                              0 before T0 and after T0+DURATION
  const:VALUE                 VALUE at all times
  csv:FILE[:COLUMN]           linear interpolation in a CSV file (first column
                              time in s; COLUMN defaults to NAME); held
                              beyond its ends

Several stimuli on one input add up.  Units: anything defined in the SSD or
the FMUs, plus rad, deg, mdeg, arcsec, mrad, s, ms, N.m, ft.lbf, psi, V, mA,
and the units the caller of `load` defines (the antenna servo's layer adds
'counts', an encoder count as an angle: antenna_servo.servo.units).
"""
import math
import re
from dataclasses import dataclass

import numpy as np

from ..fmi.tables import read_csv_columns
from ..fmi.units import make_unit
from .errors import StimulusError

_NUMBER = re.compile(r"^\s*([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)\s*(.*?)\s*$")


class Converter:
    """Converts 'value+unit' text to a target unit, using a lookup for unit names."""

    def __init__(self, lookup, extra=None):
        self.lookup = lookup
        self.extra = dict(extra or {})      # the caller's units: {name: Unit}

    def unit(self, name, target):
        u = self.extra.get(name)
        if u is not None and target is not None and u.compatible(target):
            return u
        return self.lookup(name)

    def quantity(self, text, target, what, per_second=False):
        """The number in `text` converted to unit `target` (a Unit or None); `per_second`
        for rates (the unit must end in /s)."""
        m = _NUMBER.match(text)
        if not m:
            raise StimulusError(f"{what}: '{text}' is not a number with an optional unit")
        value, unit_name = float(m.group(1)), m.group(2)
        if not unit_name:
            return value
        if per_second:
            if not unit_name.endswith("/s"):
                raise StimulusError(f"{what}: rate '{text}' needs a unit per second (e.g. deg/s)")
            unit_name = unit_name[:-2]
        if target is None:
            raise StimulusError(f"{what}: '{text}' has a unit but the input has none")
        unit = self.unit(unit_name, target)
        if unit is None:
            raise StimulusError(f"{what}: unknown unit '{unit_name}'")
        if not unit.compatible(target):
            raise StimulusError(f"{what}: unit '{unit_name}' cannot be converted to '{target.name}'")
        if per_second:
            return value * unit.factor / target.factor
        return unit.convert(value, target)


@dataclass
class Stimulus:
    """A time function (s -> value in the input connector's unit)."""
    name: str
    kind: str
    spec: str
    fn: object

    def __call__(self, t):
        return self.fn(np.asarray(t, dtype=float))


def _split_at(text):
    """'body@t0~t1' -> (body, t0 text or None, t1 text or None)."""
    t1 = None
    if "~" in text:
        text, t1 = text.rsplit("~", 1)
    t0 = None
    if "@" in text:
        text, t0 = text.rsplit("@", 1)
    return text, t0, t1


def _time(text, what, conv):
    if text is None:
        return None
    return conv.quantity(text, make_unit("s", s=1), what) if text.strip() else None


def parse(name, spec, target_unit, conv):
    """A Stimulus for input `name` from `spec` (KIND:ARGS), in unit `target_unit` (Unit or None)."""
    what = f"--input {name}={spec}"
    if ":" not in spec:
        raise StimulusError(f"{what}: expected KIND:ARGS with KIND step, ramp, sine, chirp, const or csv")
    kind, args = spec.split(":", 1)
    kind = kind.strip().lower()
    if kind == "csv":
        path, column = args, name
        if re.match(r"^.*\.csv:[^/\\]+$", args):
            path, column = args.rsplit(":", 1)
        return from_csv(name, path, column, target_unit, conv)
    body, t0s, t1s = _split_at(args)
    t0 = _time(t0s, what, conv) or 0.0
    t1 = _time(t1s, what, conv)
    if kind == "step":
        a = conv.quantity(body, target_unit, what)
        return Stimulus(name, kind, spec, lambda t: np.where(t >= t0 - 1e-12, a, 0.0))
    if kind == "const":
        a = conv.quantity(body, target_unit, what)
        return Stimulus(name, kind, spec, lambda t: np.full_like(t, a))
    if kind == "ramp":
        rate = conv.quantity(body, target_unit, what, per_second=True)
        end = math.inf if t1 is None else t1
        return Stimulus(name, kind, spec, lambda t: rate * (np.clip(t, t0, end) - t0))
    if kind == "sine":
        parts = [p for p in body.split(",")]
        if len(parts) not in (2, 3):
            raise StimulusError(f"{what}: sine needs AMP,FREQ_HZ[,PHASE_DEG]")
        amp = conv.quantity(parts[0], target_unit, what)
        freq = conv.quantity(parts[1].replace("Hz", ""), None, what)
        phase = math.radians(conv.quantity(parts[2].replace("deg", ""), None, what)) if len(parts) == 3 else 0.0
        w = 2 * math.pi * freq
        return Stimulus(name, kind, spec,
                        lambda t: np.where(t >= t0 - 1e-12, amp * np.sin(w * (t - t0) + phase), 0.0))
    if kind == "chirp":
        return chirp(name, spec, body, t0, target_unit, conv, what)
    raise StimulusError(f"{what}: unknown stimulus kind '{kind}' (step, ramp, sine, chirp, const, csv)")


def _hz(text, what, conv):
    t = text.strip()
    return conv.quantity(t[:-2] if t.endswith("Hz") else t, None, what)


def chirp(name, spec, body, t0, target_unit, conv, what):
    """A linear frequency sweep (module docstring): the stimulus for measuring a frequency
    response in the time domain (antenna_servo.validation.linearize)."""
    parts = body.split(",")
    if len(parts) != 4:
        raise StimulusError(f"{what}: chirp needs AMP,F0_HZ,F1_HZ,DURATION")
    amp = conv.quantity(parts[0], target_unit, what)
    f0, f1 = _hz(parts[1], what, conv), _hz(parts[2], what, conv)
    dur = conv.quantity(parts[3], make_unit("s", s=1), what)
    if not all(math.isfinite(v) for v in (amp, f0, f1, dur)) or f0 < 0 or f1 < 0 or dur <= 0:
        raise StimulusError(f"{what}: chirp frequencies must be >= 0 Hz and its duration > 0 s")
    k = (f1 - f0) / dur                                   # Hz/s

    def fn(t):
        tau = t - t0
        on = (tau >= -1e-12) & (tau <= dur + 1e-12)
        return np.where(on, amp * np.sin(2 * math.pi * (f0 * tau + 0.5 * k * tau * tau)), 0.0)
    return Stimulus(name, "chirp", spec, fn)


def from_csv(name, path, column, target_unit, conv):
    names, units, data = read_csv_columns(path)
    if column not in names[1:]:
        raise StimulusError(f"{path}: no column '{column}' (columns: {', '.join(names[1:])})")
    j = names.index(column)
    t, y = data[:, 0].copy(), data[:, j].copy()
    if units[j]:
        y = np.array([conv.quantity(f"{float(v)!r}{units[j]}", target_unit, f"{path} column {column}") for v in y])
    return Stimulus(name, "csv", f"csv:{path}:{column}", lambda tt: np.interp(tt, t, y))
