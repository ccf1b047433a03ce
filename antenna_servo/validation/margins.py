"""Stability margins of a loop from its frequency responses: the one implementation every margin
in the project goes through (the validation report, `antenna-servo linearize`, the studies of the
damping and the alidade).

Lightly damped structural modes (Hill 1988 Table 1's pedestal/alidade modes carry no damping of
their own) make the loop gain L(jw) a needle a few 1e-3 rad/s wide, far narrower than a log
grid's spacing: a plain grid steps over the phase crossover on it and reports the wrong worst
margin.  loop_margins() therefore refines its grid across each pole's half-power width (the
poles are passed in as `modes`), then places every crossing by brentq.

Reported for each loop: the worst gain margin over all phase crossovers, the gain margin at the
first (lowest-frequency) phase crossover (the classical figure of a Bode plot read from the
left: AZ 11.0 dB at 71 rad/s), the phase margin at every gain crossover, bandwidth, DC gains.
"""
import math

import numpy as np
from scipy.optimize import brentq

W_DC = 1e-5                     # rad/s: 'DC'


class Response:
    """z -> c (zI - a)^-1 b (SISO) at an array of complex z, in a's modal form (computed once).
    For a continuous system pass z = jw, for a sampled one z = exp(jwT)."""

    def __init__(self, a, b, c):
        self.lam, v = np.linalg.eig(a)
        self.r = (np.asarray(c) @ v)[0] * np.linalg.solve(v, np.asarray(b))[:, 0]

    def __call__(self, z):
        z = np.atleast_1d(np.asarray(z))[:, None]
        return (self.r / (z - self.lam)).sum(axis=1)

    def modes(self, period):
        """(frequency [rad/s], decay rate [1/s]) of the poles of this sampled response."""
        lam = self.lam[np.abs(self.lam) > 0]
        return [(abs(np.angle(z)) / period, math.log(abs(z)) / period) for z in lam]


def continuous_modes(a):
    """(frequency [rad/s], decay rate [1/s]) of the eigenvalues of a continuous system matrix."""
    return [(abs(x.imag), x.real) for x in np.linalg.eigvals(a)]


def refined_grid(w_min, w_max, points, modes=()):
    """A log grid w_min..w_max [rad/s] of `points`, plus 49 points across +-6 half-power widths
    of each mode (frequency [rad/s], decay rate [1/s]) inside it."""
    w = np.logspace(math.log10(w_min), math.log10(w_max), points)
    fine = [wk + abs(sk) * np.linspace(-6, 6, 49) for wk, sk in modes if w_min < wk < w_max]
    if fine:
        w = np.unique(np.clip(np.concatenate([w, *fine]), w_min, w_max))
    return w


def crossings(f, w, values=None):
    """Roots of the real function f on the grid w (values: f on w, if known), each refined by
    brentq."""
    v = np.array([f(x) for x in w]) if values is None else np.asarray(values)
    k = np.where(np.sign(v[:-1]) * np.sign(v[1:]) < 0)[0]
    return [brentq(f, w[i], w[i + 1], xtol=1e-12) for i in k]


def loop_margins(L, cl, w_min, w_max, points=8000, modes=()):
    """Margins of a loop from its loop gain L and closed-loop response cl (complex functions of
    an array of w [rad/s]; negative feedback) on the grid refined_grid(w_min, w_max, points,
    modes); modes: (frequency [rad/s], decay rate [1/s]) of both responses' poles.

    Returns dict (frequencies rad/s, phases deg, gains dB):
      dc_loop_gain          |L| at 1e-5 rad/s
      crossovers            every frequency where |L| falls through 1, phase_margins at each
      crossover             the last of them (beyond it |L| < 1 for good)
      phase_margin          the smallest phase margin over them
      phase_crossovers      every w with Im L = 0, Re L < 0, |L| < 1; gain_margins_db at each
      gain_margin_db        the worst (smallest) of them, phase_crossover its frequency
      gain_margin_first_db  the one at the first (lowest) phase crossover, phase_crossover_first
      bandwidth             last frequency where |cl| is within -3 dB of its DC value;
                            bandwidth_first the first -3 dB crossing
      closed_loop_dc        |cl| at 1e-5 rad/s; closed_loop_peak max |cl| on the grid / DC
    """
    w = refined_grid(w_min, w_max, points, modes)
    at = lambda f: (lambda x: f(np.array([x]))[0])  # noqa: E731  (scalar form, for brentq)
    Ls, cls = at(L), at(cl)
    Lw, clw = np.asarray(L(w)), np.abs(np.asarray(cl(w)))
    # gain crossovers where |L| falls through 1 (the rising ones are the far sides of the
    # narrow dips at the structural antiresonances)
    wc = [x for x in crossings(lambda x: abs(Ls(x)) - 1.0, w, np.abs(Lw) - 1.0)
          if abs(Ls(x * 1.0001)) < 1.0]
    pms = [((math.degrees(np.angle(Ls(x))) + 180.0) % 360.0) for x in wc]
    pms = [m - 360.0 if m > 180.0 else m for m in pms]
    wp = [x for x in crossings(lambda x: Ls(x).imag, w, Lw.imag)
          if Ls(x).real < 0 and abs(Ls(x)) < 1]
    gms = [-20 * math.log10(abs(Ls(x))) for x in wp]
    cl_dc = abs(cls(W_DC))
    bw = crossings(lambda x: abs(cls(x)) / cl_dc - 1 / math.sqrt(2), w, clw / cl_dc - 1 / math.sqrt(2))
    kg = int(np.argmin(gms)) if gms else None
    return {"dc_loop_gain": abs(Ls(W_DC)), "crossovers": wc, "phase_margins": pms,
            "phase_crossovers": wp, "gain_margins_db": gms,
            "crossover": wc[-1] if wc else math.nan, "phase_margin": min(pms) if pms else math.nan,
            "gain_margin_db": gms[kg] if gms else math.inf,
            "phase_crossover": wp[kg] if gms else math.inf,
            "gain_margin_first_db": gms[0] if gms else math.inf,
            "phase_crossover_first": wp[0] if gms else math.inf,
            "bandwidth": bw[-1] if bw else math.nan, "bandwidth_first": bw[0] if bw else math.nan,
            "closed_loop_peak": float(clw.max()) / cl_dc, "closed_loop_dc": cl_dc}
