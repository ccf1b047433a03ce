"""Exact zero-order-hold discretization of linear time-invariant blocks.

Every continuous block in this project holds its inputs constant over a
communication step (the master's zero-order hold), so the exact solution of
x' = A x + B u over a step of length h is x+ = Ad x + Bd u with
[Ad Bd; 0 I] = expm([A B; 0 0] h).  Computing it once per distinct step
length and reusing it keeps doStep free of integration error and of
per-step matrix exponentials.
"""
import numpy as np

# Scaling and squaring with the diagonal Pade approximant of degree 3, 5, 7, 9 or 13 chosen by
# the 1-norm (Higham, "The scaling and squaring method for the matrix exponential revisited",
# SIAM J. Matrix Anal. Appl. 26, 2005, Algorithm 2.3): numpy only, so an FMU carries no scipy
# (two thirds of a portable FMU's size was scipy and its second OpenBLAS).
_THETA = ((3, 1.495585217958292e-2), (5, 2.539398330063230e-1), (7, 9.504178996162932e-1),
          (9, 2.097847961257068e0))
_THETA_13 = 5.371920351148152
_PADE = {
    3: (120.0, 60.0, 12.0, 1.0),
    5: (30240.0, 15120.0, 3360.0, 420.0, 30.0, 1.0),
    7: (17297280.0, 8648640.0, 1995840.0, 277200.0, 25200.0, 1512.0, 56.0, 1.0),
    9: (17643225600.0, 8821612800.0, 2075673600.0, 302702400.0, 30270240.0, 2162160.0,
        110880.0, 3960.0, 90.0, 1.0),
    13: (64764752532480000.0, 32382376266240000.0, 7771770303897600.0, 1187353796428800.0,
         129060195264000.0, 10559470521600.0, 670442572800.0, 33522128640.0, 1323241920.0,
         40840800.0, 960960.0, 16380.0, 182.0, 1.0),
}


def _pade(a, m):
    """(U, V) of the degree-m approximant: exp(a) ~ (V - U)^-1 (V + U)."""
    b = _PADE[m]
    ident = np.eye(a.shape[0])
    a2 = a @ a
    if m == 13:
        a4 = a2 @ a2
        a6 = a2 @ a4
        u = a @ (a6 @ (b[13] * a6 + b[11] * a4 + b[9] * a2)
                 + b[7] * a6 + b[5] * a4 + b[3] * a2 + b[1] * ident)
        v = a6 @ (b[12] * a6 + b[10] * a4 + b[8] * a2) + b[6] * a6 + b[4] * a4 + b[2] * a2 \
            + b[0] * ident
        return u, v
    powers = [ident, a2]
    for _ in range(2, (m + 1) // 2):
        powers.append(powers[-1] @ a2)
    u = a @ sum(b[2 * k + 1] * p for k, p in enumerate(powers))
    v = sum(b[2 * k] * p for k, p in enumerate(powers))
    return u, v


def expm(a):
    """The matrix exponential of a square float matrix."""
    a = np.asarray(a, dtype=float)
    norm = np.linalg.norm(a, 1)
    for m, theta in _THETA:
        if norm <= theta:
            u, v = _pade(a, m)
            return np.linalg.solve(v - u, v + u)
    s = max(0, int(np.ceil(np.log2(norm / _THETA_13))))
    u, v = _pade(a / 2.0 ** s, 13)
    r = np.linalg.solve(v - u, v + u)
    for _ in range(s):
        r = r @ r
    return r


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
