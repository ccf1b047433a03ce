"""Sweep benchmark: runs per minute of the 40 s AZ limit-cycle case on 1 and 2 Dask
worker processes, and the scheduling overhead per run.

    python -m antenna_servo.bench.sweep [--runs N] [--workers 1,2] [--stop-time 40]

Each configuration starts a local cluster, warms every worker up with one run
(package and FMU extraction, imports), then runs a study of N runs (valve
hysteresis 0..N-1 uA, so every run has its own key).  Reported:
  runs/min            60 * N / elapsed (elapsed: first submit to last row stored)
  run (s)             mean wall time of a run inside its worker
  overhead/run (s)    (elapsed * workers - sum of run wall times) / N: the time a
                      worker slot spends per run outside the simulation
                      (scheduling, transfer, result storage, idle at the tail)
  no-op latency (ms)  round trip of an empty task on the same cluster (submit to result)
Then the per-run overhead of a study run in this process (studies.worker.simulate of a 0.1 s
run: loading the system, the supervised child, initialization, extraction), with the FMU
instances made afresh for each run and taken from the worker's instance pool.
Target (issue 24): runs per minute on 2 workers at least twice what they were (85.7 on an
idle machine): measured in the same run on 2 workers as they were (`--before`: each run loads
the package, instantiates its FMUs and runs the Python loop; ANTENNA_SERVO_STUDY_REUSE=0,
ANTENNA_SERVO_LOOP=python in the workers) against as they are.
"""
import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SSP = ROOT / "build" / "antenna_servo.ssp"     # default of --ssp


#: runs per minute of the 40 s case on 2 workers before instances were reused (issue 24)
BEFORE_RUNS_PER_MIN = 85.7


def _noop(x):
    return x


def per_run_overhead(ssp, runs=5):
    """(before, fresh, pooled): median wall s of studies.worker.simulate on a 0.1 s run: as
    studies ran before (the package loaded and the FMUs instantiated per run, the Python loop),
    with the instances made for each run (in the worker, then the fork), and taken from the
    worker's pool."""
    from antenna_servo.orchestrator.supervisor import InstancePool
    from antenna_servo.studies import worker
    data = Path(ssp).read_bytes()
    experiment = {"stop_time": 0.1, "algorithm": "gauss-seidel", "output_interval": 0.01,
                  "parameter_set": "az", "stimulus": {"position_command": "step:3counts@0"}}
    worker.simulate(data, experiment, {}, [])                 # extraction, imports
    out = []
    for mode in ("before", "fresh", "pooled"):
        walls = []
        saved = {k: os.environ.get(k) for k in BEFORE_ENV}
        if mode == "before":
            os.environ.update(BEFORE_ENV)
        try:
            for i in range(runs):
                if mode == "fresh":
                    worker.POOL = InstancePool()
                t = time.perf_counter()
                row = worker.simulate(data, experiment, {"valve.hysteresis": i * 0.001}, [])
                walls.append(time.perf_counter() - t)
                assert row["status"] == "ok", row["message"]
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
        out.append(sorted(walls)[len(walls) // 2])
    return tuple(out)


def study_text(name, n, stop_time):
    values = ", ".join(f"{i * 0.001:.3f}" for i in range(n))
    return f"""
[study]
name = "{name}"
parameter_set = "az"
stop_time = {stop_time}
[stimulus]
position_command = "step:3counts@0"
[grid]
"valve.hysteresis" = [{values}]
"""


#: the workers' environment for the way study runs were made before instances were reused
BEFORE_ENV = {"ANTENNA_SERVO_STUDY_REUSE": "0", "ANTENNA_SERVO_LOOP": "python"}


def measure(workers, runs, stop_time, folder, ssp=SSP, env=None):
    import dask
    from distributed import Client, LocalCluster
    from antenna_servo.studies import load_study, run_study
    folder = Path(folder) / ("before" if env else "now")
    folder.mkdir(parents=True, exist_ok=True)
    with dask.config.set({"distributed.worker.daemon": False}):
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=":0", env={"PYTHONPATH": str(ROOT), **(env or {})})
    try:
        with Client(cluster) as client:
            warm = folder / f"warm{workers}.toml"
            warm.write_text(study_text(f"warm{workers}", workers, 0.1))
            run_study(load_study(warm), ssp, out=folder / f"warm{workers}", client=client,
                      progress=False, plot=False)
            # every worker has now run once (one run per worker, queued one at a time)
            path = folder / f"bench{workers}.toml"
            path.write_text(study_text(f"bench{workers}", runs, stop_time))
            report = run_study(load_study(path), ssp, out=folder / f"bench{workers}", client=client,
                               progress=False, plot=False)
            t0 = time.perf_counter()
            n_noop = 200
            futs = [client.submit(_noop, i, pure=False) for i in range(n_noop)]
            client.gather(futs)
            noop = (time.perf_counter() - t0) / n_noop
            lat = []
            for i in range(20):
                t1 = time.perf_counter()
                client.submit(_noop, i, pure=False).result()
                lat.append(time.perf_counter() - t1)
    finally:
        cluster.close()
    n = len(report.executed)
    assert report.failed == 0, "benchmark runs failed"
    return {"workers": workers, "runs": n, "elapsed": report.elapsed,
            "runs_per_min": report.runs_per_minute, "run_wall": report.busy / n,
            "overhead": report.overhead_per_run, "noop_throughput": noop,
            "noop_latency": sorted(lat)[len(lat) // 2]}


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m antenna_servo.bench.sweep", description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=8, help="runs per configuration (default 8)")
    p.add_argument("--workers", default="1,2", help="worker counts, comma separated (default 1,2)")
    p.add_argument("--stop-time", type=float, default=40.0, help="simulated s per run (default 40)")
    p.add_argument("--ssp", type=Path, default=SSP, help="the system package (default build/antenna_servo.ssp)")
    p.add_argument("--no-before", action="store_true",
                   help="skip the 2-worker run as studies ran before instances were reused")
    args = p.parse_args(argv)
    if not args.ssp.is_file():
        print(f"error: {args.ssp} not built; run `make ssp`", file=sys.stderr)
        return 2
    counts = [int(w) for w in args.workers.split(",")]
    print(f"sweep benchmark: {args.runs} runs of the {args.stop_time:g} s AZ case "
          f"(3-count step), {os.cpu_count()} cores")
    print(f"{'workers':>7} {'runs/min':>9} {'run (s)':>8} {'elapsed (s)':>11} "
          f"{'overhead/run (s)':>16} {'no-op latency (ms)':>18} {'no-op /task (ms)':>16}")
    configurations = [(w, None) for w in counts]
    if 2 in counts and not args.no_before:
        configurations.append((2, BEFORE_ENV))
    results = {}
    with tempfile.TemporaryDirectory(prefix="bench_sweep_") as tmp:
        for w, env in configurations:
            r = results[w, bool(env)] = measure(w, args.runs, args.stop_time, tmp,
                                                args.ssp.resolve(), env)
            label = f"{w} as before" if env else str(w)
            print(f"{label:>7} {r['runs_per_min']:>9.1f} {r['run_wall']:>8.2f} "
                  f"{r['elapsed']:>11.1f} {r['overhead']:>16.3f} {r['noop_latency'] * 1e3:>18.2f} "
                  f"{r['noop_throughput'] * 1e3:>16.2f}", flush=True)
    now, before = results.get((2, False)), results.get((2, True))
    if now and before:
        ratio = now["runs_per_min"] / before["runs_per_min"]
        print(f"  target: runs/min on 2 workers at least doubled: {before['runs_per_min']:.1f} -> "
              f"{now['runs_per_min']:.1f} in this run, {ratio:.2f}x "
              f"({'met' if ratio >= 2 else 'not met'}; {BEFORE_RUNS_PER_MIN} before on an idle "
              f"machine)")
    before, fresh, pooled = per_run_overhead(args.ssp.resolve())
    print(f"per-run overhead (a 0.1 s run in simulate, median of 5): as before (load, instantiate, "
          f"Python loop) {before * 1e3:.0f} ms; package loaded once, instances made for the run "
          f"{fresh * 1e3:.0f} ms; from the worker's pool {pooled * 1e3:.0f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
