"""Negotiate the communication step from the blocks' declared constraints.

Time is kept in integer ticks of a base step `base` (an exact Fraction of a
second, resolution 1 ns): tick k is at time start + k*base, computed as
(k*num)/den in one correctly rounded division, never by accumulating floats.

Rule: with G the greatest common divisor of all sample periods and L the
smallest continuous block's largest accurate step, the base step is G/n for
the smallest integer n with G/n <= L, i.e. the largest step not above any
limit that divides every sample period exactly.  Each block then steps at
its own multiple ("factor") of the base step:
  sampled     its period / base;
  continuous  the largest m with m*base <= its limit that divides G/base
              (so every sample instant is one of its communication points);
  memoryless  the gcd of the factors of the blocks that feed it (its output
              can only change when they do); 1 if a system input feeds it;
  none        1 (no declared constraint: the base step).
`uniform=True` steps every block at the base step.
"""
import math
from dataclasses import dataclass, field
from fractions import Fraction

from .errors import LimitError, StepError

RESOLUTION = 10**9   # denominators are limited to 1 ns
#: times and steps are at most this many seconds (about 31.7 years)
MAX_SECONDS = 10**9
#: a schedule must repeat within this many base steps (it is compiled one pattern per phase)
MAX_HYPERPERIOD = 10**6


def to_fraction(seconds, what="time"):
    """`seconds` as an exact Fraction (1 ns resolution); StepError naming `what` if it is not
    a finite number within +-MAX_SECONDS."""
    try:
        x = float(seconds)
    except (TypeError, ValueError):
        raise StepError(f"{what} = {seconds!r}: not a number") from None
    if not math.isfinite(x) or abs(x) > MAX_SECONDS:
        raise StepError(f"{what} = {seconds!r}: must be a finite number of seconds within "
                        f"+-{MAX_SECONDS:.0e} s")
    return Fraction(x).limit_denominator(RESOLUTION)


def _largest_divisor_at_most(n, m):
    """The largest divisor of the positive integer n that is <= m (m >= 1)."""
    if m >= n:
        return n
    best = 1
    d = 1
    while d * d <= n:
        if n % d == 0:
            if d <= m and d > best:
                best = d
            q = n // d
            if q <= m and q > best:
                best = q
        d += 1
    return best


def fmt_time(x):
    """A step or period in s or ms, compactly."""
    x = float(x)
    if x == 0:
        return "0 s"
    if abs(x) < 1:
        return f"{x * 1e3:.6g} ms"
    return f"{x:.6g} s"


def _gcd(fracs):
    den = math.lcm(*(f.denominator for f in fracs))
    return Fraction(math.gcd(*(int(f * den) for f in fracs)), den)


@dataclass
class BlockPlan:
    name: str
    kind: str
    value: object            # Fraction or None
    parameter: object        # parameter name or None
    factor: int = 1
    note: str = ""

    def constraint_text(self):
        src = f" ({self.parameter})" if self.parameter else ""
        if self.kind == "sampled":
            return f"sampled, period {fmt_time(self.value)}{src}"
        if self.kind == "continuous":
            return f"continuous, step <= {fmt_time(self.value)}{src}"
        if self.kind == "memoryless":
            return f"memoryless{(' (' + self.note + ')') if self.note else ''}"
        return "none declared"


@dataclass
class Plan:
    base: Fraction
    blocks: dict                     # name -> BlockPlan (SSD order)
    reason: str
    forced: bool = False
    uniform: bool = False
    hyperperiod: int = 1             # lcm of the factors (ticks)
    sources: dict = field(default_factory=dict)   # memoryless rate rule input
    holds: dict = field(default_factory=dict)     # link index -> hold order (0 zoh, 1 foh, 2 soh)
    hold_lines: list = field(default_factory=list)  # what the hold negotiation says (describe)

    @property
    def base_step(self):
        return float(self.base)

    def step_of(self, name):
        return float(self.base * self.blocks[name].factor)

    def why(self, b):
        """Why block b steps as it does, in a few words."""
        if self.uniform:
            return "every block every base step (--uniform)"
        if b.kind == "sampled":
            return "its sample period"
        if b.kind == "memoryless":
            return b.note or "follows its sources"
        if b.kind == "continuous":
            return b.note or "its limit"
        return "no constraint declared: the base step"

    def describe(self):
        lines = [f"base step {fmt_time(self.base)} ({self.base} s): {self.reason}"]
        width = max([len(n) for n in self.blocks] + [9])
        cw = max([len(b.constraint_text()) for b in self.blocks.values()] + [44])
        lines.append(f"  {'component':<{width}}  {'constraint':<{cw}}  {'step':>10}  factor  why")
        for b in self.blocks.values():
            lines.append(f"  {b.name:<{width}}  {b.constraint_text():<{cw}}  "
                         f"{fmt_time(self.base * b.factor):>10}  {b.factor:>6}  {self.why(b)}")
        lines.append(f"  schedule repeats every {self.hyperperiod} base steps "
                     f"({fmt_time(self.base * self.hyperperiod)})")
        return "\n".join(lines + self.hold_lines)


def negotiate(blocks, sources=None, step=None, uniform=False, fallback=None):
    """Plan the schedule.

    blocks: {name: (kind, value_s or None, parameter or None)} in SSD order.
    sources: {name: set of component names feeding its inputs ('' = a system input)},
        used for memoryless blocks.
    step: a forced base step (s); refused with StepError if it breaks a constraint.
    fallback: base step (s) when no block declares a limit or period.
    """
    sources = sources or {}
    plans = {}
    for n, (k, v, p) in blocks.items():
        what = f"{n}: {k} step constraint {p or 'annotation'}"
        plans[n] = BlockPlan(n, k, None if v is None else to_fraction(v, what), p)
    for b in plans.values():
        if b.kind in ("sampled", "continuous") and (b.value is None or b.value <= 0):
            raise StepError(f"{b.name}: {b.kind} step constraint has no positive value "
                            f"({b.parameter or 'annotation'} = {b.value})")
    periods = {n: b.value for n, b in plans.items() if b.kind == "sampled"}
    limits = {n: b.value for n, b in plans.items() if b.kind == "continuous"}
    G = _gcd(list(periods.values())) if periods else None
    forced = step is not None
    if forced:
        base = to_fraction(step, "--step")
        if base <= 0:
            raise StepError(f"--step {step!r}: the step must be > 0")
        for n, lim in limits.items():
            if base > lim:
                raise StepError(f"step {fmt_time(base)} exceeds {n}'s largest accurate step "
                                f"{fmt_time(lim)} ({plans[n].parameter or 'declared'})")
        for n, per in periods.items():
            if (per / base).denominator != 1:
                raise StepError(f"step {fmt_time(base)} does not divide {n}'s sample period "
                                f"{fmt_time(per)} ({plans[n].parameter or 'declared'}) exactly")
        reason = "forced with --step; it satisfies every declared constraint"
    elif periods:
        lim_name = min(limits, key=limits.get) if limits else None
        L = limits[lim_name] if lim_name else G
        n = math.ceil(G / L)
        base = G / n
        per_text = ", ".join(f"{k} {fmt_time(v)}" for k, v in periods.items())
        reason = (f"the largest step <= {fmt_time(L)} ({lim_name}) that divides every sample period "
                  f"({per_text})" if lim_name else f"the gcd of the sample periods ({per_text})")
    elif limits:
        lim_name = min(limits, key=limits.get)
        base = limits[lim_name]
        reason = f"the smallest largest-accurate-step, {lim_name}'s"
    else:
        if fallback is None:
            raise StepError("no block declares a step constraint; give --step")
        base = to_fraction(fallback)
        reason = "no block declares a constraint; from the FMUs' default experiment"

    ticks_G = int(G / base) if G is not None else None
    for b in plans.values():
        if uniform:
            b.factor = 1
        elif b.kind == "sampled":
            b.factor = int(b.value / base)
        elif b.kind == "continuous" and forced:
            b.factor, b.note = 1, "the step asked for (--step)"
        elif b.kind == "continuous":
            m = max(1, int(b.value / base))
            if ticks_G is not None:      # every sample instant must be one of its points
                m = _largest_divisor_at_most(ticks_G, m)
            b.factor = m
            b.note = "its limit" + (", on the sample grid" if ticks_G is not None else "")
    if ticks_G is None and not uniform:
        # Without sample periods, nest the continuous factors (powers of two times the
        # smallest) when their lcm would make the schedule too long to compile.
        cont = [b for b in plans.values() if b.kind == "continuous"]
        if cont and math.lcm(*(b.factor for b in cont)) > MAX_HYPERPERIOD:
            for b in cont:
                b.factor = 1 << min(b.factor.bit_length() - 1, 19)
    # memoryless blocks follow their sources (sources resolved first where possible)
    pending = [b for b in plans.values() if b.kind == "memoryless" and not uniform]
    for _ in range(len(pending) + 1):
        for b in pending:
            srcs = sources.get(b.name, set())
            if "" in srcs or not srcs:
                b.factor, b.note = 1, ("fed by a system input" if srcs else "unfed")
                continue
            b.factor = math.gcd(*(plans[s].factor for s in srcs if s in plans))
            b.note = "follows " + ", ".join(sorted(srcs))
    for b in plans.values():
        if b.kind == "memoryless" and uniform:
            b.note = "uniform schedule"
    hyper = math.lcm(*(b.factor for b in plans.values())) if plans else 1
    if hyper > MAX_HYPERPERIOD:
        per = ", ".join(f"{n} {fmt_time(b.value)}" for n, b in plans.items() if b.kind == "sampled")
        raise LimitError(f"the schedule would repeat only every {hyper} base steps of "
                         f"{fmt_time(base)} (sample periods {per}); at most {MAX_HYPERPERIOD} "
                         "are supported: use sample periods with a larger common divisor")
    return Plan(base, plans, reason, forced, uniform, hyper, sources)


def halve(plan):
    """The plan with every communication step halved, sample periods kept (step doubling)."""
    blocks = {}
    for n, b in plan.blocks.items():
        f = b.factor * 2 if b.kind == "sampled" and not plan.uniform else b.factor
        blocks[n] = BlockPlan(n, b.kind, b.value, b.parameter, f, b.note)
    for b in blocks.values():
        if b.kind == "memoryless" and not plan.uniform:
            srcs = [s for s in plan.sources.get(b.name, ()) if s in blocks]
            if srcs and "" not in plan.sources.get(b.name, ()):
                b.factor = math.gcd(*(blocks[s].factor for s in srcs))
    hyper = math.lcm(*(b.factor for b in blocks.values())) if blocks else 1
    return Plan(plan.base / 2, blocks, "half of " + plan.reason, plan.forced, plan.uniform, hyper,
                plan.sources, dict(plan.holds))
