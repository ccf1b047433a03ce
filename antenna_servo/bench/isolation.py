"""The cost of a supervised run: the 40 s AZ case with its FMUs in this process and in a
supervised child process (orchestrator/supervisor.py), the command line's own run each time.

Runs alternate (in-process, supervised, ...) so that a machine whose load drifts weighs on
both alike; the figure is each one's median wall time (the run's own, `Result.wall_time`,
and the whole command's) and their ratio.

    python -m antenna_servo.bench.isolation [--ssp build/antenna_servo.ssp] [--repeat 5]
"""
import argparse
import statistics
import subprocess
import sys
import time

CASE = ["run", "--stop-time", "40", "--input", "position_command=step:3counts@0", "--summary"]


def one(ssp, in_process):
    """(the run's wall time reported by --summary, the command's wall time), s."""
    cmd = [sys.executable, "-m", "antenna_servo.orchestrator", CASE[0], ssp, *CASE[1:]]
    if not in_process:
        cmd.append("--isolate")
    t0 = time.perf_counter()
    out = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout
    total = time.perf_counter() - t0
    run = float(out.split(" simulated in ", 1)[1].split(" s wall", 1)[0])
    return run, total


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--ssp", default="build/antenna_servo.ssp")
    p.add_argument("--repeat", type=int, default=5)
    args = p.parse_args(argv)
    times = {True: [], False: []}
    for _ in range(args.repeat):
        for in_process in (True, False):
            times[in_process].append(one(args.ssp, in_process))
    med = {k: (statistics.median(r for r, _ in v), statistics.median(t for _, t in v))
           for k, v in times.items()}
    print(f"  40 s AZ case, median of {args.repeat} alternating runs (run wall / command wall):")
    print(f"    in-process   {med[True][0]:7.3f} s / {med[True][1]:7.3f} s")
    print(f"    supervised   {med[False][0]:7.3f} s / {med[False][1]:7.3f} s")
    print(f"    ratio        {med[False][0] / med[True][0]:7.3f}   / {med[False][1] / med[True][1]:7.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
