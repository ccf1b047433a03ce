"""The linear cross-checks' verdicts do not hang on the last bits of the arithmetic: they hold,
with margin, when the FMUs' outputs are perturbed by a few ulps, when the linearization's
difference step changes, and under numpy's lower SIMD levels and other OpenBLAS kernels."""
import json
import os
import subprocess
import sys

import pytest

from antenna_servo.validation import cross_check_figures

# the verdict must keep this margin: every figure (a fraction of its tolerance) below it
MARGIN = 0.25


@pytest.fixture(scope="module")
def nominal(fmu_paths):  # noqa: ARG001 (the FMUs must be built)
    return cross_check_figures.figures()


def _assert_within_margin(figures, label):
    bad = {k: v for k, v in figures.items() if not v < MARGIN}
    assert not bad, f"{label}: {bad}"


def test_nominal_figures_are_inside_their_tolerance_with_margin(nominal):
    assert len(nominal) == 8
    _assert_within_margin(nominal, "nominal")


@pytest.mark.parametrize("ulps, delta", [(4, 1e-6), (64, 1e-5), (4, 1e-7)])
def test_verdicts_survive_perturbed_outputs_and_difference_steps(nominal, ulps, delta):
    got = cross_check_figures.figures(perturb_ulps=ulps, seed=ulps, delta=delta)
    assert got.keys() == nominal.keys()
    _assert_within_margin(got, f"{ulps} ulps, delta {delta}")


@pytest.mark.parametrize("env", [
    {"NPY_DISABLE_CPU_FEATURES": "X86_V3"},                 # numpy without its AVX2 kernels
    {"OPENBLAS_CORETYPE": "Sandybridge"},                  # AVX, no AVX2/FMA BLAS kernels
    {"OPENBLAS_CORETYPE": "Nehalem", "NPY_DISABLE_CPU_FEATURES": "X86_V3"},   # SSE4.2 only
], ids=["numpy-no-avx2", "openblas-sandybridge", "sse-only"])
def test_verdicts_hold_on_lower_simd_levels(nominal, env):
    run = subprocess.run(
        [sys.executable, "-m", "antenna_servo.validation.cross_check_figures"],
        env={**os.environ, **env}, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    got = json.loads(run.stdout)
    assert got.keys() == nominal.keys()
    _assert_within_margin(got, str(env))
