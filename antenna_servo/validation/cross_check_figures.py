"""The linear cross-checks' figures and verdicts in one place: what the report prints and what
the tests hold steady across SIMD levels, BLAS kernels and perturbations of the FMUs' outputs.

    python -m antenna_servo.validation.cross_check_figures [--perturb-ulps K] [--delta D]

prints them as JSON (the tests run it under NPY_DISABLE_CPU_FEATURES and OPENBLAS_CORETYPE).
Each figure is the check's error as a fraction of its tolerance, so a verdict is 'agree' below
1 and its margin is how far below.
"""
import argparse
import json

import numpy as np

from . import linear_model, linearize_fmus, zeros

# the block-assembled system's eigenvalues against the analytic ones, relative to max(1, |z|)
BLOCK_EIGEN_TOL = 1e-6


def figures(perturb_ulps=0, seed=0, delta=1e-6):
    """{check: fraction of its tolerance} for the rate loop, AZ (1 agrees, above disagrees)."""
    fmus = linearize_fmus.RateLoopFmus(perturb_ulps=perturb_ulps, seed=seed)
    try:
        ref = linear_model.eigenvalues()
        lam, _ = linearize_fmus.eigenvalues(fmus=fmus)
        out = {"eigenvalues, co-simulation extrapolated":
               float(np.max(linearize_fmus.tolerance_ratios(ref, lam)))}
        a, _ = fmus.continuous_system(delta=delta)
        out["eigenvalues, blocks' exact maps"] = zeros.largest_difference(
            ref, np.linalg.eigvals(a)) / BLOCK_EIGEN_TOL
        z = zeros.all_zeros(fmus=fmus)
    finally:
        fmus.close()
    for output in zeros.OUTPUTS:
        ref_z = zeros.in_band(z["analytic", True][output])
        for source, scaled in (("fmus", False), ("fmus", True), ("analytic", False)):
            got = zeros.in_band(z[source, scaled][output])
            key = f"zeros of {output}, {source}{', scaled' if scaled else ''}"
            out[key] = zeros.largest_difference(ref_z, got) / zeros.ZERO_TOL
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--perturb-ulps", type=float, default=0.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--delta", type=float, default=1e-6)
    args = ap.parse_args(argv)
    print(json.dumps(figures(args.perturb_ulps, args.seed, args.delta)))


if __name__ == "__main__":
    main()
