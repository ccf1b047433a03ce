"""The Python API: load a system, plan its schedule, run it.

This module resolves a system: spec and FMUs -> checked interfaces, links (with their
transformations and units), parameters, step constraints, plan, holds, recorded columns and
stimuli on the tick grid.  Running it is execution.py's job (`System.run` hands over to it).

    from antenna_servo import orchestrator
    system = orchestrator.load("build/antenna_servo.ssp", parameter_set="az",
                               swaps={"valve": "variant.fmu"})
    result = system.run(stop_time=40, inputs={"position_command": "step:3counts@0"},
                        csv="out.csv")
    result["pressure"]          # a system output, numpy array over result.time
    result["motor.pressure"]    # a component variable

A System can run many times in one process; each run instantiates its FMUs
and frees them at the end (the FMU files are extracted once per process).
"""
import copy
import fnmatch
import math
from pathlib import Path

import numpy as np

from ..fmi import steps
from ..fmi.files import require_file
from ..fmi.model_description import FMI3_INTEGERS, read_fmu
from ..fmi.tables import read_port_map
from . import holds as holds_mod
from ..ssp import read as ssp
from .algorithm import Link
from .errors import (FileMissingError, MismatchError, StimulusError, UnknownReferenceError,
                     UnsupportedError)
from .execution import RunOptions, execute
from .error_estimate import DEFAULT_TOLERANCE
from .graph import break_undeclared_loops, component_order, cycle_text
from .stimuli import Converter, Stimulus, parse as parse_stimulus

#: value classes of real numbers (unit-checked, transformable): FMI 2.0 Real and FMI 3.0
#: Float64 ("Real"), FMI 3.0 Float32 (passed on the typed path, engine._typed_exchange)
REALS = ("Real", "Float32")
#: variable types a connection can carry (both ends of the same type)
CONNECTABLE = REALS + ("Integer", "Boolean", "Enumeration") + tuple(FMI3_INTEGERS)
#: variable types a run can record (Booleans as 0/1)
RECORDABLE = CONNECTABLE
#: the values an fmi2Integer (a 32-bit C int) can hold
INT32 = (-(1 << 31), (1 << 31) - 1)
KIND_OF_CAUSALITY = {"input": "input", "output": "output", "parameter": "parameter",
                     "calculatedParameter": "calculatedParameter"}


class TickStimulus:
    """A system input's values on the tick grid, computed a chunk of ticks at a time.

    The generated loop reads `S[k]`, the C loop a block (`block`); only the current chunk is
    held, so memory does not grow with the length of the run.  The grid is start + k * base
    (base a Fraction, in s).  Chunks start at multiples of CHUNK whatever the ticks asked
    for, so a value never depends on which loop asked for it.
    """

    CHUNK = 1 << 15

    def __init__(self, name, stimuli, start, base):
        self.name, self.stimuli = name, list(stimuli)
        self.start, self.num, self.den = start, base.numerator, base.denominator
        self.lo, self.values = 0, []

    def times(self, k0, k1):
        return self.start + (np.arange(k0, k1) * self.num) / self.den

    def __getitem__(self, k):
        i = k - self.lo
        if 0 <= i < len(self.values):
            return self.values[i]
        self.lo = k - k % self.CHUNK
        t = self.times(self.lo, self.lo + self.CHUNK)
        total = np.zeros_like(t)
        for stim, spec in self.stimuli:
            values = np.broadcast_to(np.asarray(stim(t), dtype=float), t.shape)
            if not np.all(np.isfinite(values)):
                bad = t[~np.isfinite(values)][0]
                raise StimulusError(f"--input {self.name}={spec}: non-finite value at t={bad:.6g} s")
            total = total + values
        self.array, self.values = total, total.tolist()
        return self.values[k - self.lo]

    def block(self, k0, k1):
        """The values at ticks k0 .. k1-1 (a float64 array)."""
        out = np.empty(k1 - k0)
        k = k0
        while k < k1:
            self[k]
            i = k - self.lo
            n = min(k1 - k, len(self.values) - i)
            out[k - k0:k - k0 + n] = self.array[i:i + n]
            k += n
        return out


class System:
    """A loaded, checked system (see module docstring)."""

    def __init__(self, spec, swaps, extra_parameters):
        self.spec = spec
        self.name = spec.name
        self.swaps = dict(swaps or {})
        self.components = list(spec.components)
        self.infos = {}
        self.unit_conversions = {}   # (component, connector) -> (system unit, swapped FMU's unit)
        for name, comp in spec.components.items():
            try:
                found = Path(comp.source).is_file()
            except OSError as exc:      # e.g. a name longer than the file system allows
                raise FileMissingError(f"{spec.ssd_file}: component '{name}' source: "
                                       f"{exc.strerror or exc}") from None
            if not found:
                raise FileMissingError(f"{spec.ssd_file}: component '{name}' source "
                                       f"{comp.source}: file not found")
            self.infos[name] = read_fmu(comp.source)
        self.load_notes = []
        self.stimulus_units = {}     # name -> Unit the caller defines for stimulus values
        for name, comp in spec.components.items():
            problems = self._interface_problems(comp, self.infos[name], name in self.swaps)
            if problems:
                what = (f"{name}: swapped FMU {comp.source} does not match the SSD connectors"
                        if name in self.swaps else f"{spec.ssd_file}: component '{name}' ({comp.source.name}) "
                        "does not match its FMU")
                raise MismatchError(f"{what}: " + "; ".join(problems))
        self.system_inputs, self.system_outputs, self.links, self.output_aliases = {}, {}, [], {}
        self._resolve_connections()
        self._notes_before_parameters = list(self.load_notes)
        self._apply_parameters(extra_parameters)
        self.feedthrough = {n: dict(self.infos[n].feedthrough) for n in self.components}
        internal = [l for l in self.links if l.src is not None]
        pairs = [(l.src, l.src_var, l.dst, l.dst_var) for l in internal]
        declared = {n: self.infos[n].declared for n in self.components}
        # Gauss-Seidel: a loop closed only through undeclared dependencies is run with a
        # one-step delay on one link per loop (named in `check`); true loops need Jacobi.
        cut, loop = break_undeclared_loops(pairs, self.feedthrough, declared)
        self.delayed_links = [internal[i].label for i in cut]
        self.algebraic_loop = None if loop is None else cycle_text(loop)
        kept = [p for i, p in enumerate(pairs) if i not in cut]
        self.order, _ = component_order(self.components, kept, self.feedthrough)
        self.constraints = {n: self._constraint(n) for n in self.components}

    def _apply_parameters(self, extra):
        self.load_notes = list(self._notes_before_parameters)
        self.parameter_origins = {}      # 'comp.var' -> where its applied value came from
        self.parameter_notes = {}        # 'comp.var' -> the applied binding's description
        self.parameters = self._resolve_parameters(extra or {})

    def with_parameters(self, parameters):
        """This system with `parameters` {'comp.var': value} as its overrides: what
        load(..., parameters=parameters) with the same other arguments gives, without reading
        the package and its FMUs again (a study's runs).  This system is not changed."""
        other = copy.copy(self)
        other._apply_parameters(parameters)
        other.constraints = {n: other._constraint(n) for n in other.components}
        other.overrides = dict(parameters or {})
        units = getattr(self, "_units", None)
        other.stimulus_units = dict((units(other) if callable(units) else units) or {})
        return other

    # ------------------------------------------------------------------ checks
    def unit(self, comp, name):
        """Unit object for unit `name` as seen from component `comp` (None = system)."""
        if name is None:
            return None
        if comp is not None:
            u = self.infos[comp].units.get(name)
            if u is not None:
                return u
        return self.spec.units.get(name)

    def _interface_problems(self, comp, info, swapped=False):
        """What differs between the SSD's connectors and the FMU.

        A swapped-in variant must match every input and output; it may have parameters of its
        own instead of the original's (a different structure), so a parameter connector it lacks
        is not a mismatch: values bound to it are skipped, with a note.
        """
        problems = []
        for c in comp.connectors.values():
            v = info.variables.get(c.name)
            if v is None and swapped and c.kind == "parameter":
                continue
            if v is None:
                problems.append(f"connector '{c.name}': no such variable in the FMU")
                continue
            if c.kind == "inout" or KIND_OF_CAUSALITY.get(c.kind) != v.causality:
                problems.append(f"connector '{c.name}': kind {c.kind} but the FMU's causality is {v.causality}")
            if c.type is not None and c.type != v.type:
                problems.append(f"connector '{c.name}': type {c.type} but the FMU's is {v.type}")
            if c.unit is not None and c.unit != v.unit:
                a, b = self.spec.units.get(c.unit), info.units.get(v.unit) if v.unit else None
                if swapped and a is not None and b is not None and a.compatible(b) and \
                        not a.same(b) and v.type == "Real":
                    # a swapped block with another but compatible unit: converted on its links
                    self.unit_conversions[(comp.name, c.name)] = (a, b)
                    self.load_notes.append(f"{comp.name}: swapped FMU's '{c.name}' is in {v.unit}, "
                                           f"the system's in {c.unit}: converted")
                elif v.unit is None or a is None or b is None or not a.same(b):
                    problems.append(f"connector '{c.name}': unit {c.unit} but the FMU's is {v.unit or 'none'}")
        return problems

    def _convert_for_swap(self, src, dst, factor, offset):
        """(factor, offset) of a link dst = factor * src + offset, extended by the unit
        conversions of swapped blocks at either end (system unit <-> the FMU's own)."""
        conv = self.unit_conversions.get(src)
        if conv is not None:          # the swapped FMU's output, in its unit -> the system's
            fmu_u, sys_u = conv[1], conv[0]
            a = fmu_u.convert(1.0, sys_u) - fmu_u.convert(0.0, sys_u)
            b = fmu_u.convert(0.0, sys_u)
            factor, offset = factor * a, factor * b + offset
        conv = self.unit_conversions.get(dst)
        if conv is not None:          # the system's unit -> the swapped FMU's input unit
            sys_u, fmu_u = conv
            a = sys_u.convert(1.0, fmu_u) - sys_u.convert(0.0, fmu_u)
            b = sys_u.convert(0.0, fmu_u)
            factor, offset = a * factor, a * offset + b
        return factor, offset

    def _effective_unit(self, element, connector):
        if element is None:
            c = self.spec.connectors[connector]
            if c.unit:
                return c.unit
            for conn in self.spec.connections:   # from what it is connected to
                for a, b, x, y in ((conn.start_element, conn.start_connector, conn.end_element, conn.end_connector),
                                   (conn.end_element, conn.end_connector, conn.start_element, conn.start_connector)):
                    if a is None and b == connector and x is not None:
                        return self.infos[x].variables[y].unit
            return None
        c = self.spec.components[element].connectors[connector]
        return c.unit or self.infos[element].variables[connector].unit

    def _kind(self, element, connector):
        if element is None:
            return self.spec.connectors[connector].kind
        return self.spec.components[element].connectors[connector].kind

    def _type(self, element, connector):
        if element is None:
            return self.spec.connectors[connector].type or "Real"
        return self.infos[element].variables[connector].type

    def _resolve_connections(self):
        where = self.spec.ssd_file
        fed = {}
        for conn in self.spec.connections:
            a = (conn.start_element, conn.start_connector)
            b = (conn.end_element, conn.end_connector)
            ka, kb = self._kind(*a), self._kind(*b)
            if "parameter" in ka.lower() or "parameter" in kb.lower():
                raise UnsupportedError(f"{where}: connection {conn.label}: parameter connections "
                                       "are not supported")
            # direction: component-to-component output -> input; system input -> component input;
            # component output -> system output (SSP: start/end do not imply direction)
            if a[0] is not None and b[0] is not None:
                if (ka, kb) == ("input", "output"):
                    a, b = b, a
                elif (ka, kb) != ("output", "input"):
                    raise MismatchError(f"{where}: connection {conn.label}: connects a {ka} to a {kb}; "
                                        "one end must be an output and the other an input")
            elif a[0] is None and b[0] is None:
                raise UnsupportedError(f"{where}: connection {conn.label}: system-to-system "
                                       "connections are not supported")
            else:
                sys_end, comp_end = (a, b) if a[0] is None else (b, a)
                ks, kc = self._kind(*sys_end), self._kind(*comp_end)
                if ks != kc:
                    raise MismatchError(f"{where}: connection {conn.label}: system connector is "
                                        f"{ks} but component connector is {kc}")
                a, b = (sys_end, comp_end) if ks == "input" else (comp_end, sys_end)
            ta, tb = self._type(*a), self._type(*b)
            if ta != tb:
                raise MismatchError(f"{where}: connection {conn.label}: type {ta} -> {tb}")
            if ta not in CONNECTABLE:
                raise UnsupportedError(f"{where}: connection {conn.label}: {ta} connections "
                                       f"are not supported ({', '.join(CONNECTABLE)})")
            tr = conn.transformation
            real = ta in REALS
            if not real and tr is not None:
                raise UnsupportedError(f"{where}: connection {conn.label}: a linear transformation "
                                       f"on a {ta} connection (SSP applies them to real numbers)")
            ua, ub = (self._effective_unit(*a), self._effective_unit(*b)) if real else (None, None)
            if real and (ua is None) != (ub is None) and tr is None:
                # one end declares no unit at all (common in third-party FMUs): FMI reads
                # that as "unknown", so it cannot be checked; say so rather than refuse
                self.load_notes.append(f"connection {conn.label}: no unit on the "
                                       f"{'start' if ua is None else 'end'} side, so the unit "
                                       f"{ua or ub} is not checked")
            elif ua != ub and tr is None:
                Ua, Ub = self.unit(a[0], ua), self.unit(b[0], ub)
                if Ua is None or Ub is None or not Ua.same(Ub):
                    hint = (f"; add an ssc:LinearTransformation factor="
                            f"{Ua.convert(1.0, Ub) - Ua.convert(0.0, Ub):.10g} to convert"
                            if Ua is not None and Ub is not None and Ua.compatible(Ub) else
                            " (incompatible dimensions)")
                    raise MismatchError(f"{where}: connection {conn.label}: unit {ua or 'none'} -> "
                                        f"{ub or 'none'}{hint}")
            factor, offset = (tr.factor, tr.offset) if tr else (1.0, 0.0)
            factor, offset = self._convert_for_swap(a, b, factor, offset)
            if b[0] is None:       # component output -> system output
                self.system_outputs[b[1]] = (a[0], a[1], factor, offset, ub)
                self.output_aliases[b[1]] = (f"{a[0]}.{a[1]}", factor, offset)
                continue
            key = b
            if key in fed:
                raise MismatchError(f"{where}: input {b[0]}.{b[1]} is fed by two connections "
                                    f"({fed[key]} and {conn.label})")
            fed[key] = conn.label
            if a[0] is None:
                self.system_inputs.setdefault(a[1], []).append((b[0], b[1], factor, offset))
            self.links.append(Link(len(self.links), conn.label, a[0], a[1], b[0], b[1], factor,
                                   offset, ta))
        for name, c in self.spec.connectors.items():
            if c.kind == "input":
                self.system_inputs.setdefault(name, [])

    def _resolve_parameters(self, extra):
        params = {n: {} for n in self.components}
        ordered = []
        for name, comp in self.spec.components.items():      # component level first
            for b in comp.bindings:
                ordered += [(f"{name}.{v.name}", v) for v in b.values]
        for b in self.spec.bindings:                         # then system level (overrides)
            ordered += [(v.name, v) for v in b.values]
        from ..ssp.model import ParameterValue
        for name, value in extra.items():                    # then the caller's overrides
            unit = None
            if isinstance(value, str):                       # "60 ft*lbf": a value with a unit
                q = _quantity(value)
                if q is not None:
                    value, unit = q
            t = "Real" if isinstance(value, float) else "Integer" if isinstance(value, int) and \
                not isinstance(value, bool) else "Boolean" if isinstance(value, bool) else "String"
            ordered.append((name, ParameterValue(name, t, value, unit, "parameter override")))
        for full, v in ordered:
            comp, _, var = full.partition(".")
            if comp not in params or not var:
                raise UnknownReferenceError(f"{v.origin}: parameter '{full}': no component "
                                            f"'{comp}' in system '{self.name}'")
            info = self.infos[comp]
            fv = info.variables.get(var)
            if fv is None and comp in self.swaps and v.origin != "parameter override":
                self.load_notes.append(f"{comp}: swapped FMU {info.path.name} has no parameter "
                                       f"'{var}'; the value from {v.origin} is not applied")
                continue
            if fv is None:
                raise UnknownReferenceError(f"{v.origin}: parameter '{full}': component '{comp}' "
                                            f"({info.path.name}) has no variable '{var}'")
            if fv.causality not in ("parameter", "input"):
                raise MismatchError(f"{v.origin}: parameter '{full}': the variable's causality is "
                                    f"{fv.causality}; only parameters and inputs can be set")
            value = v.value
            if v.origin == "parameter override" and fv.type == "Real" and v.type == "Integer":
                value, vtype = float(value), "Real"
            elif fv.type == "Enumeration" and v.type in ("Enumeration", "String"):
                value, vtype = _enumeration_value(v, full, fv, info), "Integer"
            elif (fv.type, v.type) == ("Float32", "Real") or (fv.type in FMI3_INTEGERS and
                                                              v.type == "Integer"):
                vtype = fv.type           # an SSP 1.0 Real/Integer for an FMI 3.0 type
            else:
                vtype = v.type
            if fv.type in FMI3_INTEGERS and not FMI3_INTEGERS[fv.type][0] <= int(value) <= \
                    FMI3_INTEGERS[fv.type][1]:
                raise MismatchError(f"{v.origin}: parameter '{full}': {value} is outside the range "
                                    f"of an FMI {fv.type}")
            if fv.type != vtype and not (fv.type == "Enumeration" and vtype == "Integer"):
                raise MismatchError(f"{v.origin}: parameter '{full}': value of type {vtype} for a "
                                    f"{fv.type} variable")
            if fv.type in ("Integer", "Enumeration") and not INT32[0] <= int(value) <= INT32[1]:
                # fmi2Integer is a C int: a larger value would wrap to another (dac.bits=2**32+12 is 12)
                raise MismatchError(f"{v.origin}: parameter '{full}': {value} is outside the range "
                                    f"of an FMI {fv.type} ({INT32[0]} to {INT32[1]})")
            if vtype in REALS and v.unit and v.unit != fv.unit:
                us = self.spec.units.get(v.unit) or info.units.get(v.unit)
                ut = (info.units.get(fv.unit) or self.spec.units.get(fv.unit)) if fv.unit else None
                if us is None:
                    raise MismatchError(f"{v.origin}: parameter '{full}': unknown unit '{v.unit}'")
                if ut is None or not us.compatible(ut):
                    raise MismatchError(f"{v.origin}: parameter '{full}': unit {v.unit} cannot be "
                                        f"converted to the variable's unit {fv.unit or 'none'}")
                value = us.convert(value, ut)
            params[comp][var] = value
            self.parameter_origins[full] = v.origin
            self.parameter_notes[full] = v.description
        return params

    def _constraint(self, comp):
        """(kind, value s, where it came from) of a component's step constraint: the FMU's own
        annotation (its parameter's applied value); else the SSD's annotations of the
        component; else the SSD's osp:FixedStepAlgorithm base step as a largest step."""
        info = self.infos[comp]
        c = info.constraint
        if c.kind == "none":
            own = self.spec.components[comp].step_constraint
            if own is not None:
                return own
            if self.spec.base_step is not None:
                return ("continuous", self.spec.base_step, "osp:FixedStepAlgorithm in the SSD")
            return (c.kind, c.value, c.parameter)
        value = c.value
        if c.parameter:
            if c.parameter in self.parameters[comp]:
                value = float(self.parameters[comp][c.parameter])
            elif c.parameter in info.variables and info.variables[c.parameter].start is not None:
                value = float(info.variables[c.parameter].start)
        return (c.kind, value, c.parameter)

    # ------------------------------------------------------------------ planning
    def hold_eligible(self, link):
        """None if `link` may take an extrapolating hold, else why it stays zero-order."""
        if link.src is None:
            return "fed by a system input"
        if getattr(link, "type", "Real") != "Real":
            return f"it carries {link.type} values"
        for comp, var in ((link.src, link.src_var), (link.dst, link.dst_var)):
            kind = self.constraints[comp][0]
            if kind != "continuous":
                return f"{comp} is {kind} (its signal is the model's own hold)"
            if self.infos[comp].variables[var].variability != "continuous":
                return f"{comp}.{var} is {self.infos[comp].variables[var].variability}"
        return None

    def declares_budget(self, comp):
        """Whether the component's FMU declares its largest accurate step itself (our step
        annotation, kind continuous): the zero-order-hold budget the default hold's step is
        scaled from.  A step from the SSD or a default experiment says nothing of the kind."""
        return self.infos[comp].constraint.kind == "continuous"

    def default_hold(self, link):
        """The hold a link takes when none is asked for (holds.DEFAULT where both ends
        declare their budget, else zoh): the higher-order hold measured best per cost on this
        servo is not assumed for other systems' couplings (a stiff effort/flow bond may not
        bear extrapolation)."""
        if self.hold_eligible(link) is None and self.declares_budget(link.src) \
                and self.declares_budget(link.dst):
            return holds_mod.ORDERS[holds_mod.DEFAULT]
        return 0

    def holds(self, hold=None):
        """{link index: hold order} for `hold`: None (each link's default_hold), 'zoh'/'foh'/
        'soh' for every eligible link, or {destination 'comp.input' or '*': hold name} per
        link."""
        spec = {"*": hold} if hold is None or isinstance(hold, str) else dict(hold)
        by_dst = {f"{l.dst}.{l.dst_var}": l for l in self.links}
        out = {l.index: 0 for l in self.links}
        everywhere = spec.pop("*", None)
        default = None if everywhere is None else holds_mod.parse(everywhere, "--hold")
        for l in self.links:
            if default is None:
                out[l.index] = self.default_hold(l)
            elif default and self.hold_eligible(l) is None:
                out[l.index] = default
        for dst, name in spec.items():
            order = holds_mod.parse(name, f"--hold {dst}={name}")
            if dst not in by_dst:
                raise UnknownReferenceError(f"--hold {dst}={name}: no connection into '{dst}' "
                                            f"(connected inputs: {', '.join(by_dst)})")
            why = self.hold_eligible(by_dst[dst])
            if order and why:
                raise MismatchError(f"--hold {dst}={name}: connection {by_dst[dst].label} must "
                                    f"stay zero-order: {why}")
            out[by_dst[dst].index] = order
        return out

    def plan(self, step=None, uniform=False, hold=None):
        """The negotiated schedule (steps.Plan); `step` forces the base step (s); `hold` as
        in `holds` (a continuous block whose coupled inputs all take a higher-order hold is
        allowed the larger step that hold keeps within the zero-order hold's error)."""
        sources = {n: set() for n in self.components}
        for l in self.links:
            sources[l.dst].add(l.src or "")
        fallback = min([i.default_step for i in self.infos.values() if i.default_step] or [None]) \
            if any(i.default_step for i in self.infos.values()) else None
        orders = self.holds(hold)
        constraints = dict(self.constraints)
        notes = []
        # every continuous block takes the step of the lowest-order hold among the coupled
        # connections: a block's input is only as good as its source's step
        coupled = [orders[l.index] for l in self.links if self.hold_eligible(l) is None]
        for n, (kind, value, param) in self.constraints.items():
            if kind == "continuous" and value and coupled and min(coupled) > 0:
                ratio = holds_mod.step_ratio(min(coupled))
                constraints[n] = (kind, value * ratio, f"{param or 'declared'} "
                                  f"{steps.fmt_time(value)} x {ratio:.3g}, {holds_mod.NAMES[min(coupled)]}")
        plan = steps.negotiate(constraints, sources, step, uniform, fallback)
        # a hold extrapolates only what its source renews at least as often as it is sampled
        for l in self.links:
            if orders[l.index] and plan.blocks[l.dst].factor % plan.blocks[l.src].factor:
                notes.append(f"{l.label}: zero-order ({l.src} steps every "
                             f"{steps.fmt_time(plan.base * plan.blocks[l.src].factor)}, "
                             f"{l.dst} every {steps.fmt_time(plan.base * plan.blocks[l.dst].factor)})")
                orders[l.index] = 0
        plan.holds = orders
        plan.hold_lines = self._hold_lines(plan, orders, notes)
        plan.limits = {n: v for n, (k, v, _) in constraints.items() if k == "continuous"}
        return plan

    def _hold_lines(self, plan, orders, notes):
        """What `plan` prints about holds: each hold's allowed step and why, and each link's."""
        b = math.radians(holds_mod.PHASE_BUDGET_DEG)
        limits = {n: v for n, (k, v, _) in self.constraints.items() if k == "continuous" and v}
        lines = [f"holds (a block's max_step is the zero-order hold's Jacobs limit; foh/soh "
                 f"step <= {holds_mod.step_ratio(2):g} x max_step, the ratio measured against "
                 "converged runs; the frequency criterion, |H(jwh) - 1| within the zero-order "
                 f"hold's at w = 2 * {holds_mod.PHASE_BUDGET_DEG:g} deg / max_step, would allow "
                 "the bound in brackets; FMUs take one constant input per step, so foh/soh give "
                 "the extrapolant's step average)"]
        for order in (0, 1, 2):
            ratio = holds_mod.step_ratio(order)
            allowed = ", ".join(f"{n} {steps.fmt_time(v * ratio)}" for n, v in limits.items())
            lines.append(f"  {holds_mod.NAMES[order]}  {holds_mod.SERIES[order]}: step <= "
                         f"{ratio:.3g} x max_step [{holds_mod.allowed_ratio(order):.3g}]: "
                         f"{allowed or 'no continuous block'}")
        if limits:
            n, v = min(limits.items(), key=lambda kv: kv[1])
            lines.append(f"  (at {n}'s max_step {steps.fmt_time(v)}: w = {2 * b / v:.3g} rad/s, "
                         f"error budget {holds_mod.error(0, 2 * b):.3g})")
        for l in self.links:
            if l.src is None:
                continue
            why = self.hold_eligible(l)
            lines.append(f"  {l.label}: {holds_mod.NAMES[orders[l.index]]}"
                         + (f" ({why})" if why else ""))
        return lines + [f"  {x}" for x in notes]

    def describe(self):
        lines = [f"system '{self.name}' ({self.spec.source or self.spec.ssd_file})"]
        for n in self.components:
            swapped = " [swapped]" if n in self.swaps else ""
            lines.append(f"  {n}: {self.spec.components[n].source.name} "
                         f"(FMI {self.infos[n].fmi_version}){swapped}")
        return "\n".join(lines)

    def default_columns(self):
        cols = []
        stim_fed = {(c, v) for targets in self.system_inputs.values() for c, v, _, _ in targets}
        for n in self.components:
            for v in self.infos[n].variables.values():
                if v.type in RECORDABLE and (v.causality == "output" or (n, v.name) in stim_fed):
                    cols.append(f"{n}.{v.name}")
        return cols

    def columns(self, record):
        if not record:
            return self.default_columns()
        cols = []
        for pattern in record:
            hits = [f"{n}.{v.name}" for n in self.components for v in self.infos[n].variables.values()
                    if v.type in RECORDABLE and v.causality in ("output", "input") and
                    fnmatch.fnmatchcase(f"{n}.{v.name}", pattern)]
            if pattern in self.system_outputs:
                hits = [self.output_aliases[pattern][0]]
            if not hits:
                raise UnknownReferenceError(f"--record {pattern}: matches no input or output that can be recorded")
            cols += [h for h in hits if h not in cols]
        for col, _, _ in self.output_aliases.values():   # system outputs are always available
            if col not in cols:
                cols.append(col)
        return cols

    def check_inputs(self, inputs, start_time=0.0, step=None):
        """Parse and evaluate stimuli (as run() takes them) without running: raises the error
        a run would (unknown input, unit that cannot be converted, unreadable CSV)."""
        self.stimuli(inputs, float(start_time), self.plan(step=step).base)

    def converter(self):
        return Converter(lambda name: self.spec.units.get(name) or next(
            (i.units.get(name) for i in self.infos.values() if i.units.get(name)), None),
            self.stimulus_units)

    def stimuli(self, inputs, start, base):
        """{system input: TickStimulus on the grid start + k base}, and extra links for
        component inputs."""
        conv = self.converter()
        out, extra_links = {}, []
        items = []
        for name, spec in (inputs or {}).items():
            for s in (spec if isinstance(spec, (list, tuple)) else [spec]):
                items.append((name, s))
        for name, spec in items:
            if name in self.system_inputs:
                unit_name = self._effective_unit(None, name)
                unit = self.unit(None, unit_name) if unit_name else None
                if unit is None and unit_name:
                    targets = self.system_inputs[name]
                    unit = self.unit(targets[0][0], unit_name) if targets else None
            elif "." in name and name.split(".", 1)[0] in self.components:
                comp, var = name.split(".", 1)
                v = self.infos[comp].variables.get(var)
                if v is None or v.causality != "input":
                    raise UnknownReferenceError(f"--input {name}: component '{comp}' has no input '{var}'")
                if any(l.dst == comp and l.dst_var == var for l in self.links):
                    raise StimulusError(f"--input {name}: this input is already fed by a connection")
                unit = self.unit(comp, v.unit)
            else:
                known = ", ".join(sorted(self.system_inputs)) or "none"
                raise UnknownReferenceError(f"--input {name}: no system input '{name}' "
                                            f"(system inputs: {known})")
            targets = self.system_inputs[name] if name in self.system_inputs else \
                [tuple(name.split(".", 1))]
            for comp, var, *_ in targets:
                t = self.infos[comp].variables[var].type
                if t != "Real":         # the compiled loop writes stimuli as Float64 values
                    raise StimulusError(f"--input {name}: {comp}.{var} is a {t} input; stimuli "
                                        "drive Real (FMI 3.0 Float64) inputs only")
            stim = spec if isinstance(spec, Stimulus) or callable(spec) else \
                parse_stimulus(name, str(spec), unit, conv)
            key = name      # a system input's own name (names may hold any character)
            out.setdefault(key, TickStimulus(name, [], start, base)).stimuli.append((stim, spec))
            if name not in self.system_inputs and not any(l.dst == name.split(".")[0] and
                                                          l.dst_var == name.split(".", 1)[1] and
                                                          l.src_var == key for l in extra_links):
                comp, var = name.split(".", 1)
                extra_links.append((key, comp, var))
        for series in out.values():
            series[0]          # evaluate the first chunk now: a bad stimulus fails before the run
        return out, extra_links

    # ------------------------------------------------------------------ running
    def run(self, stop_time=None, inputs=None, step=None, algorithm="gauss-seidel",
            output_interval=0.01, csv=None, record=None, coupling_tolerance=None,
            check_step=None, real_time=None, uniform=False, progress=False, start_time=None,
            input_file=None, timing=False, keep=None, timeout=None, max_memory=None,
            on_hang=None, hold=None, error_control=None, observe_steps=None,
            error_estimate=True, error_tolerance=DEFAULT_TOLERANCE, isolate=False,
            fmu_memory=None, loop="auto", pool=None):
        """Simulate and return a Result: execution.execute with execution.RunOptions made
        of these keywords (their meaning and units: RunOptions), and the supervised runs'
        instance pool (supervisor.InstancePool) `pool`."""
        return execute(self, RunOptions(
            stop_time=stop_time, inputs=inputs, step=step, algorithm=algorithm,
            output_interval=output_interval, csv=csv, record=record,
            coupling_tolerance=coupling_tolerance, check_step=check_step, real_time=real_time,
            uniform=uniform, progress=progress, start_time=start_time, input_file=input_file,
            timing=timing, keep=keep, timeout=timeout, max_memory=max_memory, on_hang=on_hang,
            hold=hold, error_control=error_control, observe_steps=observe_steps,
            error_estimate=error_estimate, error_tolerance=error_tolerance,
            isolate=isolate, fmu_memory=fmu_memory, loop=loop), pool)

    TICKS_PER_BASE = 4    # error-controlled runs: the smallest step is a quarter of the base

    def tick_plan(self, plan, zoh_base):
        """The plan on a tick of base / TICKS_PER_BASE: sampled blocks at their periods,
        memoryless ones with their sources, continuous ones at the tick (the step controller
        decides their actual steps)."""
        tick = zoh_base / self.TICKS_PER_BASE
        blocks = {}
        for n, b in plan.blocks.items():
            f = int(b.factor * plan.base / tick) if b.kind in ("sampled", "memoryless") else 1
            blocks[n] = steps.BlockPlan(n, b.kind, b.value, b.parameter, f,
                                        b.note if b.kind == "memoryless" else "error-controlled")
        hyper = math.lcm(*(b.factor for b in blocks.values()))
        out = steps.Plan(tick, blocks, f"error-controlled steps of whole {steps.fmt_time(tick)} "
                         f"ticks (a quarter of the zero-order hold's {steps.fmt_time(zoh_base)})",
                         plan.forced, False, hyper, plan.sources, dict(plan.holds),
                         list(plan.hold_lines))
        # the step controller, not the fixed criterion, bounds the steps: up to a sample period
        frames = [b.factor for b in blocks.values() if b.kind != "continuous"]
        longest = tick * (math.lcm(*frames) if frames else 1)
        out.limits = {n: max(v, float(longest)) for n, v in getattr(plan, "limits", {}).items()}
        return out

    def step_parameters(self, plan):
        """Parameters per component, with a continuous block's step parameter raised to what
        the plan's hold allows (the block's own value is the zero-order hold's limit)."""
        out = {}
        for n in self.components:
            out[n] = self.parameters[n]
            kind, value, param = self.constraints[n]
            limit = getattr(plan, "limits", {}).get(n)
            if kind == "continuous" and param and limit and value and limit > value:
                out[n] = dict(self.parameters[n], **{param: float(limit)})
        return out


def _enumeration_value(v, full, fv, info):
    """The value of the item an SSV (or --parameter) names for an Enumeration variable: SSP 1.0
    binds enumerations by item name, resolved through the FMU's declared type."""
    value = fv.item_value(str(v.value))
    if value is None:
        kind = f"enumeration type '{fv.declared_type}'" if fv.declared_type else "the enumeration"
        raise UnknownReferenceError(
            f"{v.origin}: parameter '{full}': '{v.value}' is not an item of {kind} of "
            f"{info.path.name} (items: {', '.join(fv.items or {}) or 'none declared'})")
    return value


def _quantity(text):
    """(value, unit name) of '60 ft*lbf' or '81.3N.m' ('*' spelled '.'), else None."""
    import re
    from ..fmi.units import ascii_name
    m = re.fullmatch(r"\s*([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)\s*([A-Za-zµμ°][\w.*·/^³²-]*)\s*", text)
    if not m or m.group(2).lower() in ("nan", "inf", "infinity", "e"):
        return None
    return float(m.group(1)), ascii_name(m.group(2))


def _rename_ports(spec, comp, mapping, where):
    """Rename a component's SSD connectors (and the connections that name them) to the
    swapped FMU's variable names: mapping {SSD connector: FMU variable}."""
    connectors = spec.components[comp].connectors
    for old, new in mapping.items():
        if old not in connectors:
            raise UnknownReferenceError(f"{where}: component '{comp}' has no connector '{old}' "
                                        f"(connectors: {', '.join(connectors)})")
    renamed = {}
    for name, c in connectors.items():
        c.name = mapping.get(name, name)
        renamed[c.name] = c
    spec.components[comp].connectors = renamed
    for conn in spec.connections:
        if conn.start_element == comp:
            conn.start_connector = mapping.get(conn.start_connector, conn.start_connector)
        if conn.end_element == comp:
            conn.end_connector = mapping.get(conn.end_connector, conn.end_connector)


def load(path, parameter_set=None, swaps=None, parameters=None, port_maps=None, units=None):
    """Read, validate and check a system; returns a System ready to run.

    path: .ssp file, unpacked SSP folder, or .ssd file.
    parameter_set: name (file stem or ssv:ParameterSet name) or path of an .ssv that
        replaces the system-level .ssv bindings.
    swaps: {component: path of a replacement FMU}; its interface is checked against the
        component's SSD connectors (names, kinds, types, units).
    parameters: {'comp.var': value} applied after all bindings.
    port_maps: {component: {SSD connector: FMU variable} or the path of a JSON/TOML file of
        them}, for a swapped FMU whose ports have other names.  A swapped FMU whose port has
        another but compatible unit (mA for A, ...) is converted on its connections.
    units: units the caller defines for stimulus values, beyond those of the SSD and FMUs:
        {name: Unit}, or a function(System) -> {name: Unit} for units that depend on the
        loaded system's parameters (the servo's encoder count, antenna_servo.servo.units).
    """
    spec = ssp.read_system(path)
    if parameter_set:
        ssp.select_parameter_set(spec, parameter_set)
    for comp, fmu in (swaps or {}).items():
        if comp not in spec.components:
            raise UnknownReferenceError(f"--swap {comp}={fmu}: no component '{comp}' in "
                                        f"{spec.ssd_file} (components: {', '.join(spec.components)})")
        require_file(fmu, f"--swap {comp}")
        spec.components[comp].source = Path(fmu).resolve()
    for comp, mapping in (port_maps or {}).items():
        if comp not in (swaps or {}):
            raise UnknownReferenceError(f"--port-map {comp}: only a swapped component's ports "
                                        "can be renamed (give --swap too)")
        where = f"--port-map {comp}"
        if not isinstance(mapping, dict):
            where, mapping = str(mapping), read_port_map(mapping)
        _rename_ports(spec, comp, mapping, where)
    system = System(spec, swaps, parameters)
    system.parameter_set, system.overrides = parameter_set, dict(parameters or {})
    system.stimulus_units = dict((units(system) if callable(units) else units) or {})
    system._units = units
    return system
