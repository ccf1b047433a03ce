"""Cost of one communication step of each block FMU through fmpy.

One step = set the block's inputs, doStep, get its outputs: what a master pays per block per
step.  Measured at a 1 ms step with a moving excitation (so limiters, friction events and
sampling all take their usual paths), best of several repeats to shed machine noise.

Usage: python -m bench.fmu_step_cost [--steps N] [--repeats R]
"""
import sys
import argparse
import ctypes
import math
import time
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

BLOCKS = ("controller", "dac", "amplifier", "valve", "motor", "structure")
EXCITATION = {
    "controller": lambda t: [round(3 * math.sin(3 * t)), 1e-5],
    "dac": lambda t: [0.01 * math.sin(30 * t)],
    "amplifier": lambda t: [0.1 * math.sin(5 * t), 2 * math.sin(7 * t)],
    "valve": lambda t: [0.5 * math.sin(9 * t)],
    "motor": lambda t: [8 * math.sin(6.28 * t), 3 * math.sin(2 * t)],
    "structure": lambda t: [20 * math.sin(3 * t), 0.0],
}


def measure(path, block, steps, h=1e-3):
    md = read_model_description(str(path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName=f"bench_{block}")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    ins = [v.valueReference for v in md.modelVariables if v.causality == "input"]
    outs = [v.valueReference for v in md.modelVariables
            if v.causality == "output" and v.type == "Real"]
    in_vr = (ctypes.c_uint * len(ins))(*ins)
    out_vr = (ctypes.c_uint * len(outs))(*outs)
    in_val = (ctypes.c_double * len(ins))()
    out_val = (ctypes.c_double * len(outs))()
    excite = EXCITATION[block]
    inputs = [excite(k * h) for k in range(steps)]     # precomputed: not part of the cost
    component = fmu.component
    set_real, get_real, do_step = fmu.fmi2SetReal, fmu.fmi2GetReal, fmu.fmi2DoStep
    t0 = time.perf_counter()
    for k in range(steps):
        for i, x in enumerate(inputs[k]):
            in_val[i] = x
        set_real(component, in_vr, len(ins), in_val)
        do_step(component, k * h, h, 1)
        get_real(component, out_vr, len(outs), out_val)
    elapsed = time.perf_counter() - t0
    fmu.terminate()
    fmu.fmi2FreeInstance(component)   # pythonfmu corrupts the heap at exit if left unfreed
    return elapsed / steps


def main(argv=None):
    parser = argparse.ArgumentParser(description="Per-block FMU step cost through fmpy")
    parser.add_argument("--fmus", default="build/fmus")
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    print(f"FMU step cost (setReal inputs + doStep 1 ms + getReal outputs), best of {args.repeats}")
    total = 0.0
    for block in BLOCKS:
        path = Path(args.fmus) / f"{block}.fmu"
        best = min(measure(path, block, args.steps) for _ in range(args.repeats))
        total += best
        print(f"  {block:<11} {best * 1e6:7.1f} us")
    print(f"  {'all six':<11} {total * 1e6:7.1f} us per 1 ms step "
          f"-> {1e-3 / total:5.1f}x real time if every block stepped at 1 ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
