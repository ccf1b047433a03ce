"""Convergence of the co-simulation to the monolithic reference as the communication step shrinks.

Errors are the largest differences over the run, on the 5 ms grid common to
every step tried, of the differential pressure [psi], the axis rate [deg/s]
and the encoder angle [deg].  The observed order between successive steps is
log(e1/e2) / log(h1/h2).
"""
import math

import numpy as np

from . import cases, cosim_loop, reference_model

SIGNALS = (("pressure", 1.0), ("axis_rate", 1.0), ("encoder_angle", math.degrees(1.0)))
STEPS = (2.5e-3, 1e-3, 5e-4, 2.5e-4)
GRID = 5e-3


def errors(cs, ref):
    """{signal: max |cosim - reference|} on the common 5 ms grid."""
    def on_grid(r):
        k = np.round(r["time"] / GRID, 9)
        return np.isclose(k, np.round(k))
    a, b = on_grid(cs), on_grid(ref)
    n = min(a.sum(), b.sum())
    return {name: float(np.max(np.abs(cs[name][a][:n] - ref[name][b][:n])) * scale)
            for name, scale in SIGNALS}


def study(case, steps=STEPS, h_ref=1e-4):
    """Rows [{"h", errors per signal, "order" per signal}] for one case, and the reference."""
    ref = reference_model.simulate(case, h_ref, record_step=GRID)
    rows = []
    for h in steps:
        cs = cosim_loop.simulate(case, h, record_step=GRID)
        rows.append({"h": h, **errors(cs, ref)})
    for prev, row in zip(rows, rows[1:]):
        row["order"] = {name: (math.log(prev[name] / row[name]) / math.log(prev["h"] / row["h"])
                               if prev[name] > 0 and row[name] > 0 else math.nan)
                        for name, _ in SIGNALS}
    return rows, ref


def reference_self_check(case, h_ref=1e-4):
    """Differences between the reference at h_ref and at h_ref/2 (its own step error)."""
    a = reference_model.simulate(case, h_ref, record_step=GRID)
    b = reference_model.simulate(case, h_ref / 2, record_step=GRID)
    return errors(a, b)


FINE_QUANTIZERS = {"structure": {"counts_per_rev": float(2 ** 40)}}
"""A 2^40-count encoder (with a 32-bit DAC, see fine_quantizer_case): a count boundary crossed
at a slightly different time flips the controller's output by one count at a sample instant,
an O(1) change that no practical step removes at a 0.25 deg/s slew; refining the quantizers
isolates the coupling error."""


def fine_quantizer_case(case):
    ctrl = dict(case.controller, counts_per_rev=float(2 ** 40))
    return case.with_(name=case.name + "_fine_quantizers", controller=ctrl,
                      dac=dict(case.dac, bits=32),
                      overrides={**case.overrides, **FINE_QUANTIZERS})


def default_cases():
    slew = cases.slew_case(8.0)
    return [cases.limit_cycle_case(10.0), slew, fine_quantizer_case(slew)]
