"""Exact zero-order-hold discretization of linear time-invariant blocks.

Every continuous block in this project holds its inputs constant over a
communication step (the master's zero-order hold), so the exact solution of
x' = A x + B u over a step of length h is x+ = Ad x + Bd u with
[Ad Bd; 0 I] = expm([A B; 0 0] h).  Computing it once per distinct step
length and reusing it keeps doStep free of integration error and of
per-step matrix exponentials.
"""
import numpy as np
from scipy.linalg import expm


def discretize(a, b, h):
    """Return (Ad, Bd) for x' = a x + b u held constant over a step h [s]."""
    a = np.atleast_2d(np.asarray(a, dtype=float))
    b = np.asarray(b, dtype=float).reshape(a.shape[0], -1)
    n, m = b.shape
    aug = np.zeros((n + m, n + m))
    aug[:n, :n] = a * h
    aug[:n, n:] = b * h
    e = expm(aug)
    return np.ascontiguousarray(e[:n, :n]), np.ascontiguousarray(e[:n, n:])


class DiscretizationCache:
    """(Ad, Bd) per step length, for a fixed continuous (a, b).

    Step lengths are keyed to the nanosecond, which is finer than any step a
    master uses and coarse enough that 0.001 and 0.1*0.01 share one entry.
    The cache keeps the few most recent lengths only: a master uses one or
    two step lengths, event splitting produces arbitrary ones.
    """

    def __init__(self, a, b, size=8):
        self.a = np.asarray(a, dtype=float)
        self.b = np.asarray(b, dtype=float)
        self.size = size
        self._entries = {}

    def get(self, h):
        key = round(h * 1e9)
        hit = self._entries.get(key)
        if hit is None:
            hit = discretize(self.a, self.b, h)
            if len(self._entries) >= self.size:
                self._entries.pop(next(iter(self._entries)))
            self._entries[key] = hit
        return hit
