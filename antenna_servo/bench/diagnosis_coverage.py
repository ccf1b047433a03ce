"""The diagnosis's coverage: random fault cases it has not seen (studies/diagnose_cases.py),
each diagnosed from its noisy trace, scored against the drawn truth.

    python -m antenna_servo.bench.diagnosis_coverage [--cases 30] [--seed 1] [--workers 2]
        [--first 0] [--parameters motor.static_friction,...]

Prints one line per case and the table: the share of fitted parameters whose truth lies within
2 sigma (target >= 90 %), the share of clear faults (1.5 tolerances outside the band) named out
of tolerance (target >= 80 %), false "out" verdicts (target 0), the median cost at the estimate
against at the truth, runs and wall time per diagnosis, and the machine's load.
"""
import argparse
import os
import sys
import time

from antenna_servo.bench.diagnosis import common_arguments, parameter_names
from antenna_servo.studies import diagnose_cases as cases_
from antenna_servo.studies import diagnose_fit as fit


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m antenna_servo.bench.diagnosis_coverage",
                                description=__doc__.splitlines()[0])
    common_arguments(p)
    p.add_argument("--cases", type=int, default=30, help="fault cases (default 30)")
    p.add_argument("--seed", type=int, default=1, help="the cases' seed (default 1)")
    p.add_argument("--first", type=int, default=0,
                   help="index of the first case (default 0: a run can be continued)")
    args = p.parse_args(argv)
    names = parameter_names(args)
    if names is None:
        return 2
    drawn = cases_.draw(args.seed, args.first + args.cases, names)[args.first:]
    load0 = os.getloadavg()
    d = fit.Diagnoser(args.ssp, names, workers=args.workers)
    rows, done = [], []
    t_all = time.perf_counter()
    try:
        traces = cases_.traces(d, drawn)
        print(f"{len(drawn)} cases (seed {args.seed}), {len(names)} parameters fitted, "
              f"{args.workers} workers; traces made in {time.perf_counter() - t_all:.0f} s",
              flush=True)
        for case, trace in zip(drawn, traces):
            d.cache.clear()              # each diagnosis pays for its own runs
            t0 = time.perf_counter()
            try:
                dg = d.diagnose(trace)
            except fit.sig.SignatureError as exc:
                print(f"  case {case.index:2d}: {case.describe()}\n    cannot decide: {exc}")
                continue
            wall = time.perf_counter() - t0
            ct = cases_.cost_at(d, dg, case.truth(names))
            done.append((dg, ct, wall))
            sc = cases_.score(case, dg)
            rows += sc
            miss = [not r["within_2sigma"] or r["false_out"] or (r["clear"] and not r["named_out"])
                    for r in sc]
            print(f"  case {case.index:2d}: {case.describe()}\n    {len(dg.runs)} runs, "
                  f"{wall:.0f} s, cost {dg.cost:.1f} (truth {ct:.1f})"
                  + (f", local stage ended at {dg.local_worse[0]:.1f}, a run it had seen "
                     f"{dg.local_worse[1]:.1f}" if dg.local_worse else "")
                  + "".join(f"\n    {'!' if m else ' '} {r['parameter']}: {r['estimate']:.4g} +- "
                            f"{r['sigma']:.2g} (truth {r['truth']:.4g}, "
                            f"{abs(r['estimate'] - r['truth']) / max(r['sigma'], 1e-300):.1f} sigma)"
                            f" {r['verdict']}" for r, m in zip(sc, miss)), flush=True)
            t = cases_.table(rows, done)
            print(f"    so far: {t['within_2sigma'] * 100:.0f} % within 2 sigma, "
                  f"{t['clear_named_out'] * 100:.0f} % of {t['clear_faults']} clear faults out, "
                  f"{t['false_out']} false out, load {os.getloadavg()[0]:.1f}", flush=True)
    finally:
        d.close()
    undecided = len(drawn) - len(done)
    if not done:
        print("no case could be diagnosed")
        return 1
    t = cases_.table(rows, done)
    load1 = os.getloadavg()
    print(f"\n| figure | measured | target |\n|---|---|---|\n"
          f"| truths within 2 sigma | {t['within_2sigma'] * 100:.0f} % of {t['parameters']} | >= 90 % |\n"
          f"| clear faults named out | {t['clear_named_out'] * 100:.0f} % of {t['clear_faults']} | >= 80 % |\n"
          f"| false out | {t['false_out']} | 0 |\n"
          f"| median cost at estimate / at truth | {t['median_cost_estimate']:.1f} / "
          f"{t['median_cost_truth']:.1f} (ratio {t['median_cost_ratio']:.2f}; "
          f"{t['worse_than_truth']} worse beyond jitter) | never worse beyond noise |\n"
          f"| runs per diagnosis (median) | {t['median_runs']:.0f} | |\n"
          f"| wall per diagnosis (median / max) | {t['median_wall_s']:.0f} / {t['max_wall_s']:.0f} s"
          f" | <= 120 s (six parameters, idle) |\n\n"
          f"{t['cases']} cases diagnosed ({undecided} refused: too short or too irregular to "
          f"decide) in {time.perf_counter() - t_all:.0f} s; load average "
          f"{load0[0]:.1f} at the start, {load1[0]:.1f} at the end (1 min), "
          f"{os.cpu_count()} cores", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
