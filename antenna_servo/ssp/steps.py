"""Step constraints -> base step and per-component step hints (integer nanoseconds,
so that "divides the sample period" is exact)."""
import math

NS_PER_S = 1_000_000_000


def to_ns(seconds):
    return round(seconds * NS_PER_S)


def hint(info):
    """The communication step a component asks for [s], or None (memoryless: any step)."""
    if info.step.kind == "memoryless":
        return None
    if info.step.step is None or info.step.step <= 0:
        raise ValueError(f"{info.path}: step constraint '{info.step.kind}' has no positive step")
    return info.step.step


def base_step(infos):
    """Largest step not above any continuous block's limit that divides every
    sample period exactly [s]."""
    limits = [to_ns(hint(i)) for i in infos.values() if i.step.kind == "continuous"]
    periods = [to_ns(hint(i)) for i in infos.values() if i.step.kind == "sampled"]
    if not limits and not periods:
        raise ValueError("no block states a step constraint")
    limit = min(limits) if limits else min(periods)
    g = math.gcd(*periods) if periods else limit
    best = max(d for d in _divisors(g) if d <= limit)
    return best / NS_PER_S


def _divisors(n):
    small = [d for d in range(1, math.isqrt(n) + 1) if n % d == 0]
    return small + [n // d for d in small]
