"""Linear sampled position loop: the analytic rate loop under a 50 ms controller, and metrics.

The plant is linear_model.rate_loop (V_RC -> encoder angle) discretized exactly
with a zero-order hold at T; the controller is any law in the block's
(A, B, C, D) form with inputs [Y(n), R(n-1), R(n)] (deg) and output U (deg/s),
applied through the DAC scale (19.48 V per deg/s) without quantization or
rate limit.  Closed-loop state z(n) = [x_plant(n), x_ctrl(n-1), R(n-1)].
"""
import math

import numpy as np
from scipy.linalg import expm
from scipy.optimize import brentq

from . import linear_model

T = 0.05


def plant(p=linear_model.SPEC_AZ):
    """(Phi, Gamma, Cy): x(n+1) = Phi x + Gamma U [deg/s]; Y = Cy x [deg]."""
    a, b, c, _ = linear_model.rate_loop(p)
    n = a.shape[0]
    b = b * p["dac_scale"]
    m = expm(np.block([[a, b], [np.zeros((1, n + 1))]]) * T)
    return m[:n, :n], m[:n, n:], math.degrees(1.0) * c[3:4]


def closed_loop(a_c, b_c, c_c, d_c, p=linear_model.SPEC_AZ, sampled_plant=None):
    """(Az, Bz, Cz): z(n+1) = Az z + Bz R(n), Y(n) = Cz z(n)  (deg).  sampled_plant: another
    (Phi, Gamma, Cy) in plant()'s form (the coupled FMUs', linearize.py) instead of p's."""
    return _closed_loop(a_c, b_c, c_c, d_c, p, sampled_plant)


def growth_rates(a_c, b_c, c_c, d_c, p=linear_model.SPEC_AZ):
    """Continuous-equivalent growth rates log|z| / T [1/s] of the closed loop's modes."""
    az = closed_loop(a_c, b_c, c_c, d_c, p)[0]
    z = np.linalg.eigvals(az)
    z = z[np.abs(z) > 1e-12]
    return np.log(np.abs(z)) / T


def _closed_loop(a_c, b_c, c_c, d_c, p, sampled_plant=None):
    """(Az, Bz, Cz): z(n+1) = Az z + Bz R(n), Y(n) = Cz z(n)  (deg)."""
    phi, gam, cy = sampled_plant or plant(p)
    a_c, b_c, c_c, d_c = (np.asarray(m, dtype=float) for m in (a_c, b_c, c_c, d_c))
    npl, nc = phi.shape[0], a_c.shape[0]
    n = npl + nc + 1
    az = np.zeros((n, n))
    bz = np.zeros((n, 1))
    xp, xc, rp = slice(0, npl), slice(npl, npl + nc), npl + nc
    c0, d0 = c_c[0], d_c[0]
    az[xp, xp] = phi + gam * d0[0] @ cy
    az[xp, xc] = gam @ c0[None, :]
    az[xp, rp] = gam[:, 0] * d0[1]
    bz[xp, 0] = gam[:, 0] * d0[2]
    az[xc, xp] = np.outer(b_c[:, 0], cy[0])
    az[xc, xc] = a_c
    az[xc, rp] = b_c[:, 1]
    bz[xc, 0] = b_c[:, 2]
    bz[rp, 0] = 1.0
    cz = np.zeros((1, n))
    cz[0, xp] = cy[0]
    return az, bz, cz


def response(sys_, r):
    """Y(n) for the command sequence r(n) [deg] (zero initial state)."""
    az, bz, cz = sys_
    z = np.zeros(az.shape[0])
    y = np.empty(len(r))
    for k, rk in enumerate(r):
        y[k] = cz[0] @ z
        z = az @ z + bz[:, 0] * rk
    return y


def bandwidth(sys_):
    """-3 dB bandwidth [rad/s] of R -> Y (first crossing below Nyquist), and the peak |Y/R|."""
    az, bz, cz = sys_
    eye = np.eye(az.shape[0])
    g = lambda w: abs((cz @ np.linalg.solve(np.exp(1j * w * T) * eye - az, bz)).item())  # noqa
    dc = g(1e-6)
    w = np.logspace(-3, math.log10(math.pi / T * 0.999), 1500)
    mag = np.array([g(x) for x in w]) / dc
    k = np.where(mag < 1 / math.sqrt(2))[0]
    bw = brentq(lambda x: g(x) / dc - 1 / math.sqrt(2), w[k[0] - 1], w[k[0]]) if len(k) else math.inf
    return bw, float(mag.max())


def step_metrics(t, y, step, band=0.02, start=0.0):
    """Overshoot [%] and settling time [s] (last exit from +-band*step around the final value
    `step`), of a response y(t) to a step of size `step` applied at `start`."""
    t, y = np.asarray(t), np.asarray(y)
    sel = t >= start
    t, y = t[sel] - start, y[sel]
    overshoot = max(0.0, (y.max() - step) / step * 100.0)
    outside = np.where(np.abs(y - step) > band * abs(step))[0]
    settle = 0.0 if len(outside) == 0 else (t[outside[-1] + 1] if outside[-1] + 1 < len(t)
                                            else math.inf)
    rise = np.where(y >= 0.9 * step)[0]
    return {"overshoot_pct": overshoot, "settling_time": settle,
            "rise_time_90": float(t[rise[0]]) if len(rise) else math.inf}


def linear_metrics(a_c, b_c, c_c, d_c, step_deg=0.01, duration=20.0):
    """Linear predictions of the position loop: bandwidth, step and ramp-tracking metrics."""
    sys_ = closed_loop(a_c, b_c, c_c, d_c)
    n = int(round(duration / T))
    t = T * np.arange(n)
    y = response(sys_, np.full(n, step_deg))
    m = step_metrics(t, y, step_deg)
    bw, peak = bandwidth(sys_)
    out = {"bandwidth": bw, "peak": peak, **m}
    for rate in (0.004, 0.25):
        r = rate * t
        e = r - response(sys_, r)
        late = t >= duration / 2
        out[f"ramp_{rate}"] = {"max_abs_error_deg": float(np.abs(e[late]).max()),
                               "peak_error_deg": float(np.abs(e).max())}
    return out


#: rad/s: the position loop's frequency band, up to just below the 50 ms Nyquist frequency
BAND = (1e-3, 0.999 * math.pi / T)


def loop_responses(plant_maps, controller):
    """(L, cl, modes) of the sampled position loop: the loop gain broken at the encoder
    L(w) = -K_Y(z) P(z) at z = exp(jwT) (K_Y [deg/s per deg] the controller from Y, P [deg per
    deg/s] the plant), the closed loop R -> Y, as functions of an array of w [rad/s], and the
    poles of both as (frequency [rad/s], decay rate [1/s]).  plant_maps: (Phi, Gamma, Cy) of
    plant()'s form; controller: a dict with the law's a, b, c, d (cases.pid_controller())."""
    from .margins import Response
    a_c, b_c, c_c, d_c = (np.asarray(controller[k], float) for k in ("a", "b", "c", "d"))
    phi, gam, cy = plant_maps
    k_y, p_y = Response(a_c, b_c[:, :1], c_c[:1]), Response(phi, gam, cy)

    def L(ws):
        z = np.exp(1j * np.asarray(ws) * T)
        return -(k_y(z) + d_c[0, 0]) * p_y(z)
    closed = Response(*closed_loop(a_c, b_c, c_c, d_c, sampled_plant=plant_maps))
    cl = lambda ws: closed(np.exp(1j * np.asarray(ws) * T))                            # noqa: E731
    return L, cl, k_y.modes(T) + p_y.modes(T) + closed.modes(T)


def margins(p=linear_model.SPEC_AZ, controller=None, points=4000):
    """margins.loop_margins of the position loop: the controller (default the PID equivalent,
    cases.pid_controller()) around the analytic rate loop of the spec p."""
    from .cases import pid_controller
    from .margins import loop_margins
    L, cl, modes = loop_responses(plant(p), controller or pid_controller())
    return loop_margins(L, cl, *BAND, points, modes)
