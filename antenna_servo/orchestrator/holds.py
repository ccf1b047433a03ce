"""Holds on coupling signals: what a block is given over a communication step, and what step
each hold allows (Jacobs 1949, first criterion).

A block's input is sampled from its source at the communication points t_k = k h.  FMI 2.0
co-simulation FMUs take a constant input over a step unless they can interpolate inputs
(canInterpolateInputs, fmi2SetRealInputDerivatives); ours (pythonfmu) cannot, so the master
gives each input one value per step:

  zoh  u_k                                     (zero-order hold)
  foh  u_k + (u_k - u_{k-1}) / 2               (the linear extrapolant's value at the step's
                                                midpoint = its average over the step)
  soh  u_k + (u_k - u_{k-1}) / 2 + 5/12 (u_k - 2 u_{k-1} + u_{k-2})
                                               (the quadratic extrapolant's average over the step)

Sub-stepping (several constant pieces per step) was not chosen: it multiplies the FMU calls,
which are what a run costs.  With one constant value per step the local error of a block
driven by a ramp is O(h^3) whatever the extrapolant (the ramp's first moment over the step is
lost), so foh and soh both converge at second order in h; soh only changes the constant.

Frequency response.  For u = exp(j w t) the value given over step k is E(exp(-j theta))
exp(j w t_k), theta = w h, with E(z) = sum_i c_i z^i the weights above, and a constant
piece over the step has the fundamental (1 - exp(-j theta)) / (j theta) of its value.  The
input the block sees is therefore H(theta) = E(exp(-j theta)) (1 - exp(-j theta))/(j theta)
times the true one.  Expanding:

  zoh  H = 1 - j theta/2 - ...          |H - 1| ~ theta/2     (the phase lag w h / 2)
  foh  H = 1 + theta^2/3 + O(theta^3)   |H - 1| ~ theta^2/3   (a gain error; the phase lag
                                                               is only ~theta^3/4)
  soh  H = 1 - theta^2/12 + O(theta^3)  |H - 1| ~ theta^2/12  (the exact step average's own
                                                               error: no constant-per-step
                                                               input does better)

Jacobs' first criterion bounds the coupling error at the fastest mode the loop couples
through.  Each continuous block declares the largest step at which the zero-order hold
stays accurate (its max_step): the blocks' documented budget is a phase lag of
PHASE_BUDGET_DEG at the mode w = 2 * budget / max_step (1.1 deg at 38 rad/s for 1 ms).  A
higher-order hold is allowed the largest step whose |H - 1| at that same w stays within the
zero-order hold's |H - 1| at max_step (`allowed_ratio`).
"""
import cmath
import math

ORDERS = {"zoh": 0, "foh": 1, "soh": 2}
NAMES = {v: k for k, v in ORDERS.items()}

#: weights on (u_k, u_{k-1}, u_{k-2}) of the value given over a step of the last step's length
WEIGHTS = {0: (1.0, 0.0, 0.0), 1: (1.5, -0.5, 0.0), 2: (23 / 12, -16 / 12, 5 / 12)}

#: soh's coefficient on the second difference (the quadratic extrapolant's mean over [0, 1]
#: of x (x + 1) / 2, x in steps)
SOH_CURVATURE = 5 / 12

#: the coupling-error budget the blocks' max_step is documented with (fmus/common/servo_block.py,
#: max_step_parameter): a zero-order-hold phase lag of 1.1 deg at the fastest coupled mode
PHASE_BUDGET_DEG = 1.1

SERIES = {0: "|H-1| ~ wh/2 (phase lag)", 1: "|H-1| ~ (wh)^2/3 (gain; phase lag ~ (wh)^3/4)",
          2: "|H-1| ~ (wh)^2/12 (the exact step average's; phase lead ~ 3(wh)^3/8)"}


def response(order, theta):
    """H(theta): the given input over the true one, for w h = theta (complex, 1 = exact)."""
    if theta == 0:
        return 1.0 + 0j
    z = cmath.exp(-1j * theta)
    e = sum(c * z ** i for i, c in enumerate(WEIGHTS[order]))
    return e * (1 - z) / (1j * theta)


def error(order, theta):
    """|H(theta) - 1|: the relative coupling error of the hold at w h = theta."""
    return abs(response(order, theta) - 1.0)


def phase_lag(order, theta):
    """-arg H(theta) [rad]: the lag the hold adds at w h = theta."""
    return -cmath.phase(response(order, theta))


#: the hold a connection between two blocks that declare their max_step takes by default
DEFAULT = "soh"

#: h / max_step the plan gives a block whose coupled inputs take an extrapolating hold.
#: Measured, not derived: against converged runs (zoh at 62.5 us, every block) of the 40 s AZ,
#: EL and Fig. 9 limit cycles, soh at 2.5 ms (2.5 x the blocks' 1 ms) has the largest pointwise
#: pressure error below 2 psi at 40 % of zoh's 1 ms FMU calls, and 5 ms is off by tens of psi:
#: the frequency criterion (allowed_ratio: 9.95 for soh, 6.26 for foh) sees only the mode
#: max_step describes (38 rad/s), not the loop's faster parts (valve 200 rad/s, limiter 520,
#: tachometer filter 464 to 1006) that the extrapolation must also follow.  docs/orchestrator.md
#: has the table.
EXTRAPOLATED_STEP_RATIO = 2.5


def step_ratio(order):
    """h / max_step the plan allows a hold of `order` (1 for zoh)."""
    return 1.0 if order == 0 else EXTRAPOLATED_STEP_RATIO


def allowed_ratio(order, budget_deg=PHASE_BUDGET_DEG):
    """h_allowed / max_step for a hold of `order`, max_step being the zero-order hold's.

    The mode is w = 2 b / max_step (b the budget in rad, the zero-order lag w h / 2 = b), the
    error to stay within is the zero-order hold's at max_step; found by bisection on theta.
    """
    if order == 0:
        return 1.0
    b = math.radians(budget_deg)
    theta_z = 2 * b
    target = error(0, theta_z)
    lo, hi = theta_z, theta_z
    while error(order, hi) <= target and hi < math.pi:
        lo, hi = hi, min(2 * hi, math.pi)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if error(order, mid) <= target else (lo, mid)
    return lo / theta_z


def parse(text, what):
    """The order of hold name `text` (zoh, foh, soh)."""
    from .errors import UnknownReferenceError
    key = str(text).strip().lower()
    if key not in ORDERS:
        raise UnknownReferenceError(f"{what}: unknown hold '{text}' (choose zoh, foh or soh)")
    return ORDERS[key]
