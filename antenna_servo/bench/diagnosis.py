"""One six-parameter diagnosis (studies/diagnose_fit.py) of a co-simulated trace with an
injected fault: wall time, number of runs, and each estimate against the injected value.

    python -m antenna_servo.bench.diagnosis [--workers 2] [--signals pressure]
        [--fault motor.static_friction=64.18,motor.bias_torque=19.1]

The trace: 40 s of the 3-count step kept from 7.3 s (another phase and length than the fit's
runs), sampled at 2 ms (the fit's runs at 5 ms), with Gaussian measurement noise (5 psi,
2e-5 deg/s, 2 mA / 1000).  Default fault: static friction +20 % and the DSS-14's 150 psi bias.
"""
import argparse
import sys
import time
from pathlib import Path

import numpy as np

from antenna_servo.studies import diagnose_fit as fit

NOISE = {"pressure": 5.0, "axis_rate": 2e-5, "valve_current": 2e-3, "encoder_counts": 0.0}
FAULT = {"motor.static_friction": 1.2 * 53.48, "motor.bias_torque": 150 * fit.V12}


def _fault(text):
    out = {}
    for item in filter(None, (x.strip() for x in text.split(","))):
        name, _, value = item.partition("=")
        if name not in fit.PARAMETERS:
            raise SystemExit(f"error: --fault: unknown {name} (known: {', '.join(fit.PARAMETERS)})")
        out[name] = float(value)
    return out


def common_arguments(p):
    """--ssp, --workers and --parameters, as the diagnosis benchmarks take them."""
    p.add_argument("--ssp", default="build/antenna_servo.ssp", help="the system package")
    p.add_argument("--workers", type=int, default=2, help="local Dask workers (default 2)")
    p.add_argument("--parameters", default=",".join(fit.DEFAULT), help="parameters to fit")


def parameter_names(args):
    """The fitted parameters' names, or None with the error printed (no package, a name not
    known)."""
    if not Path(args.ssp).is_file():
        print(f"error: {args.ssp} not built; run `make ssp`", file=sys.stderr)
        return None
    names = [n for n in args.parameters.split(",") if n]
    unknown = [n for n in names if n not in fit.PARAMETERS]
    if unknown:
        print(f"error: --parameters: unknown {', '.join(unknown)}", file=sys.stderr)
        return None
    return names


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m antenna_servo.bench.diagnosis",
                                description=__doc__.splitlines()[0])
    common_arguments(p)
    p.add_argument("--signals", default="pressure",
                   help="the trace's signals (default pressure; add axis_rate,valve_current)")
    p.add_argument("--fault", type=_fault, default=FAULT,
                   help="injected values name=value,... (default static +20 %%, 150 psi bias)")
    args = p.parse_args(argv)
    names = parameter_names(args)
    if names is None:
        return 2
    signals = [s for s in args.signals.split(",") if s]
    d = fit.Diagnoser(args.ssp, names, workers=args.workers)
    try:
        [trace] = d.traces([(args.fault, 40.0, 7.3, 0.002)])
        rng = np.random.default_rng(7)
        trace = {k: (t, y + rng.normal(0.0, NOISE[k], len(y)) if NOISE[k] else y)
                 for k, (t, y) in trace.items() if k in signals}
        t0 = time.perf_counter()
        dg = d.diagnose(trace)
        wall = time.perf_counter() - t0
    finally:
        d.close()
    stages = {}
    for r in dg.runs:
        stages[r["stage"]] = stages.get(r["stage"], 0) + 1
    print(f"diagnosis of {len(names)} parameters from {', '.join(signals)} with {args.workers} "
          f"workers: {wall:.0f} s wall, {len(dg.runs)} runs ("
          + ", ".join(f"{k} {v}" for k, v in stages.items()) + f"), fit runs "
          f"{dg.window[0]:g}..{dg.window[1]:g} s, sigma scale {dg.scale:.2f}, jitter {dg.jitter:.2f}, "
          f"cost {dg.cost:.1f}")
    print(f"  {'parameter':<24} {'injected':>10} {'estimate':>10} {'sigma':>9} {'err/sigma':>9}  verdict")
    for n in names:
        truth = args.fault.get(n, fit.PARAMETERS[n][0])
        e, s = dg.estimate[n], dg.sigma[n]
        print(f"  {n:<24} {truth:>10.4g} {e:>10.4g} {s:>9.2g} {(e - truth) / s:>9.2f}  "
              f"{dg.verdicts[n]}")
    print("  cannot tell apart: " + (", ".join(f"{a} / {b} ({c:+.2f})" for a, b, c in dg.pairs)
                                     or "none"), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
