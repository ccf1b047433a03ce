"""Position-loop controller design at T = 50 ms, and its outputs for the parameter sets.

Design model (reduced): the rate loop as k / (tau s + 1) from rate command U
[deg/s] to axis rate [deg/s] (k, tau from linear_model.reduced_rate_loop:
closed-loop DC gain, and the phase of the full rate loop at 1 rad/s), then an
integrator to the axis angle [deg]; zero-order hold at T (the DAC holds U).

(a) PID linear-feedback equivalent (what Hill ran for the limit cycle): on an
    ideal integrator plant, U = kp e + ki int(e) places the closed-loop poles at
    s^2 + kp s + ki = 0; kp = 2 zeta wn, ki = wn^2 with wn = 1 rad/s, zeta = 0.5
    gives kp = 1 /s, ki = 1 /s^2, kd = 0 (the rate loop's own lag is the
    damping a derivative would add).

(b) Estimator and state feedback of Hill's eqs. (1)-(5), designed here by LQG
    on the reduced model.  Estimator state E = [E1, E2, E3]:
      E1 integral of the position error E2 - R [deg.sample] (eq. 1b),
      E2 position estimate [deg], E3 axis-rate estimate [deg/s];
    padded with zeros to the paper's six states.  Phi, Gamma: the reduced model
    at T with E1(n+1) = E1(n) + E2(n) - R(n); H = [0 1 0]; U = -K E + N R.
      K: discrete LQR with weights Q = diag(Q_INT, Q_POS, Q_RATE), R = R_U;
      N = K2 (the command enters like the measured position).
      L: current-estimator (filtered) Kalman gain for a process noise on the
      axis rate (friction and torque disturbances, W_RATE) and the encoder
      quantization noise (1 count^2 / 12); L1 = 0.
    Mapped to the controller block: inputs w = [Y(n), R(n-1), R(n)] (deg),
    outputs [U (deg/s), E2 (deg)]:
      A = [I - L H][Phi - Gamma K]
      B = [L, [I - L H] Gamma N + M, 0],  M = [-1 0 0 0 0 0]^T (eq. 1b's -R(n))
      C = [-K A; H A],  D = [-K B + [0 0 N]; H B]
    and the rate-limit feedback that keeps the estimator consistent with the
    clamped command: G = [I - L H] Gamma, F = [-K G; H G].

The design is a build input of the controller block: `--write` writes it to
fmus/controller/controller_gains.json (see write_gains for the format), the file the
controller FMU and the SSP's parameter sets are built from; without `--write` the design is
printed and compared with that file.  Nothing else writes the file.

    python -m antenna_servo.validation.controller_design [--write]
"""
import argparse
import json
import sys
from pathlib import Path

from antenna_servo.fmus.blocks import CONTROLLER_GAINS

import numpy as np
from scipy.linalg import expm, solve_discrete_are

from . import linear_model, physics

T = 0.05                    # s, controller sample period [paper]
STATES = 6                  # the paper's estimator dimension
COUNT_DEG = 360.0 / 2 ** 20

PID_WN, PID_ZETA = 1.0, 0.5            # rad/s, 1

# LQR weights on E1 [(deg.sample)^-2], E2 [deg^-2], E3 [(deg/s)^-2] and on U [(deg/s)^-2]
Q_INT, Q_POS, Q_RATE, R_U = 0.005, 1.0, 0.0, 2.0
N_FRAC = 1.0                           # N = N_FRAC * K2
W_RATE = 0.002 ** 2                    # (deg/s)^2 per sample: axis-rate process noise
V_ENC = COUNT_DEG ** 2 / 12.0          # deg^2: encoder quantization noise

GAINS_FILE = Path(__file__).resolve().parents[1] / "fmus" / CONTROLLER_GAINS


def pid_gains(wn=PID_WN, zeta=PID_ZETA):
    """(kp [1/s], ki [1/s^2], kd [1]) of the PID equivalent."""
    return 2.0 * zeta * wn, wn ** 2, 0.0


def reduced_plant(k=None, tau=None):
    """(Phi_p, Gamma_p, k, tau): ZOH model at T of x_p = [angle deg, rate deg/s] driven by U."""
    if k is None or tau is None:
        k, tau = linear_model.reduced_rate_loop()
    a = np.array([[0.0, 1.0], [0.0, -1.0 / tau]])
    b = np.array([[0.0], [k / tau]])
    m = expm(np.block([[a, b], [np.zeros((1, 3))]]) * T)
    return m[:2, :2], m[:2, 2:], k, tau


def lqg(k=None, tau=None, q=(Q_INT, Q_POS, Q_RATE), r=R_U, w_rate=W_RATE, v=V_ENC,
        n_frac=None):
    """Design (b): returns dict with Phi, Gamma, H, K, L, N and the 6-state A, B, C, D."""
    phi_p, gam_p, k, tau = reduced_plant(k, tau)
    phi = np.zeros((3, 3))
    phi[0, :] = [1.0, 1.0, 0.0]
    phi[1:, 1:] = phi_p
    gam = np.zeros((3, 1))
    gam[1:] = gam_p
    h = np.array([[0.0, 1.0, 0.0]])
    qm, rm = np.diag(q), np.array([[r]])
    p = solve_discrete_are(phi, gam, qm, rm)
    kk = np.linalg.solve(rm + gam.T @ p @ gam, gam.T @ p @ phi)            # 1 x 3
    # current estimator on the plant part: a priori covariance from the DARE, L = P H' / (H P H' + V)
    hp = np.array([[1.0, 0.0]])
    wq = np.diag([0.0, w_rate])
    pp = solve_discrete_are(phi_p.T, hp.T, wq + 1e-18 * np.eye(2), np.array([[v]]))
    lp = pp @ hp.T / (hp @ pp @ hp.T + v)
    ll = np.zeros((3, 1))
    ll[1:] = lp
    n = float(kk[0, 1]) * (N_FRAC if n_frac is None else n_frac)
    i_lh = np.eye(3) - ll @ h
    a3 = i_lh @ (phi - gam @ kk)
    m = np.array([[-1.0], [0.0], [0.0]])
    b3 = np.hstack([ll, i_lh @ gam * n + m, np.zeros((3, 1))])
    c3 = np.vstack([-kk @ a3, h @ a3])
    d3 = np.vstack([-kk @ b3 + np.array([[0.0, 0.0, n]]), h @ b3])
    g3 = i_lh @ gam
    f = np.vstack([-kk @ g3, h @ g3])
    a6, b6 = np.zeros((STATES, STATES)), np.zeros((STATES, 3))
    c6, g6 = np.zeros((2, STATES)), np.zeros((STATES, 1))
    a6[:3, :3], b6[:3], c6[:, :3], g6[:3] = a3, b3, c3, g3
    return {"Phi": phi, "Gamma": gam, "H": h, "K": kk, "L": ll, "N": n, "k": k, "tau": tau,
            "A": a6, "B": b6, "C": c6, "D": d3, "G": g6, "F": f,
            "regulator_poles": np.linalg.eigvals(phi - gam @ kk),
            "estimator_poles": np.linalg.eigvals(phi_p - lp @ hp @ phi_p)}


def pid_matrices(kp, ki, kd):
    """The PID law in the same (A, B, C, D) form: the controller block's own realization."""
    return physics.module("controller_law").pid_state_space(kp, ki, kd, T)


def write_gains(path=GAINS_FILE):
    """Write the design (`design()`) to `path`; returns it."""
    data = design()
    Path(path).write_text(gains_text(data))
    return data


def gains_text(data):
    """The design as the gains file holds it (JSON)."""
    return json.dumps(data, indent=1) + "\n"


def design():
    """The design outputs, as the gains file holds them:
      {"sample_period": 0.05,
       "units": {...},
       "pid": {"kp": .., "ki": .., "kd": .., "wn": .., "zeta": ..},
       "state_space": {"mode": 1, "A": 6x6, "B": 6x3, "C": 2x6, "D": 2x3,   (row-major lists)
                       "G": 6x1, "F": 2x1 (rate-limit feedback),
                       "K": .., "L": .., "N": .., "Phi": .., "Gamma": .., "H": ..,
                       "weights": {...}, "reduced_model": {"k": .., "tau": ..},
                       "regulator_poles": [[re, im], ..], "estimator_poles": [[re, im], ..]}}
    The controller FMU parameter A[i,j] (1-based) is state_space["A"][i-1][j-1]; likewise B, C,
    D, G, F.
    """
    kp, ki, kd = pid_gains()
    d = lqg()
    pair = lambda z: [[float(x.real), float(x.imag)] for x in z]  # noqa: E731
    data = {
        "sample_period": T,
        "units": {"pid": "kp deg/s per deg, ki deg/s per deg.s, kd deg/s per deg/s",
                  "state_space": "inputs [Y(n) deg, R(n-1) deg, R(n) deg], outputs "
                                 "[U deg/s, E2 deg], states E1 deg.sample, E2 deg, E3 deg/s"},
        "pid": {"kp": kp, "ki": ki, "kd": kd, "wn": PID_WN, "zeta": PID_ZETA},
        "state_space": {
            "mode": 1,
            **{name: d[name].tolist() for name in ("A", "B", "C", "D", "G", "F", "K", "L",
                                                    "Phi", "Gamma", "H")},
            "N": d["N"],
            "weights": {"Q": [Q_INT, Q_POS, Q_RATE], "R": R_U, "W_rate": W_RATE, "V_enc": V_ENC},
            "reduced_model": {"k": d["k"], "tau": d["tau"]},
            "regulator_poles": pair(d["regulator_poles"]),
            "estimator_poles": pair(d["estimator_poles"]),
        },
    }
    return data


def load_gains(path=GAINS_FILE):
    return json.loads(Path(path).read_text())


# The design is recomputed on every machine: LAPACK's kernels differ in the last digits from one
# CPU to another (measured 7.5e-14 relative between two), so numbers compare within this.
DESIGN_RTOL = 1e-9


def same_design(a, b, rtol=DESIGN_RTOL):
    """Whether two designs (JSON trees) have the same structure, the same texts and numbers
    within rtol of each other (relative to the larger, and to 1e-3 near zero)."""
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(
            same_design(a[k], b[k], rtol) for k in a)
    if isinstance(a, list):
        return isinstance(b, list) and len(a) == len(b) and all(
            same_design(x, y, rtol) for x, y in zip(a, b))
    if isinstance(a, bool) or not isinstance(a, (int, float)):
        return a == b
    return (isinstance(b, (int, float)) and not isinstance(b, bool)
            and abs(a - b) <= rtol * max(abs(a), abs(b), 1e-3))


def gains_file_matches(data, path=GAINS_FILE):
    """Whether the gains file holds the design `data` to DESIGN_RTOL (False if it is missing
    or unreadable)."""
    path = Path(path)
    try:
        stored = json.loads(path.read_text())
    except (OSError, ValueError):
        return False
    return same_design(json.loads(gains_text(data)), stored)


def main(argv=None, prog=None):
    parser = argparse.ArgumentParser(prog=prog, description="The controller designs (PID "
                                     "equivalent, LQG): print them, or write the gains file.")
    parser.add_argument("--write", action="store_true",
                        help=f"write the design to {GAINS_FILE} (then rebuild: make fmus ssp)")
    args = parser.parse_args(argv)
    out = write_gains(GAINS_FILE) if args.write else design()
    ss = out["state_space"]
    print("PID", out["pid"])
    print("K", ss["K"], "N", ss["N"], "L", ss["L"])
    print("regulator poles (z)", ss["regulator_poles"])
    print("estimator poles (z)", ss["estimator_poles"])
    if args.write:
        print(f"wrote {GAINS_FILE}")
    elif gains_file_matches(out, GAINS_FILE):
        print(f"{GAINS_FILE} holds this design")
    else:
        print(f"{GAINS_FILE} differs from this design (--write to replace it)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
