"""The 40 s AZ limit-cycle case on one package in our orchestrator and in the peers.

Every case runs in a subprocess of its own (engines and pythonfmu keep process-wide native
state, and a crash must not take the benchmark down), best wall time of `--repeats`, with the
process's peak RSS.  Cases:

* ours, default: Gauss-Seidel, soh, controller and DAC every 50 ms, the plant every 2.5 ms,
  in the compiled loop (native_loop.c) and in the Python loop; the same with the FMUs built
  on pythonfmu's stock binary (`--stock-ssp`), for comparison with our native layer;
* ours, Jacobi, zoh: the engines' schedule (controller 50 ms, the plant every 1 ms) except
  that our DAC follows the controller at 50 ms where theirs steps every 1 ms;
* ours, Jacobi, every block at 1 ms: at least the engines' FMU calls (the controller too
  every 1 ms): the schedule the ">= 3x faster than ecos" target is judged on;
* libcosim (libcosimpy) and ecos (ecospy): the package's engine variant SSD (they cannot read
  system-level connections), stepped 40 000 times in one call;
* fmpy's simulate_ssp (Jacobi, every block at 1 ms, no parameter bindings: the FMUs' defaults
  are the AZ values), with the position step on its system input;
* memory: ours over 40 s and over 10 min simulated (15 times as long), recording to CSV with a bounded in-memory
  window (`keep`), peak RSS of each.

Usage: python -m antenna_servo.bench.engines [--ssp build/antenna_servo.ssp] [--repeats 3] [--long 600]
"""
import argparse
import json
import math
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

STOP = 40.0
#: the targets (issue 24): x real time of the default case, and ecos' wall over ours
REAL_TIME_TARGET, ECOS_TARGET = 100.0, 3.0
STEP_RAD = 3 * 2 * math.pi / 2 ** 20       # 3 encoder counts

PRELUDE = """
import json, resource, sys, time, zipfile, tempfile
from pathlib import Path
def report(wall, **extra):
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print("RESULT " + json.dumps(dict(wall=wall, rss_mb=rss, **extra)), flush=True)
"""

CASES = {
    "ours, default (GS, soh 2.5 ms), compiled loop": """
from antenna_servo import orchestrator
from antenna_servo.servo import system as servo_system
s = servo_system.load(SSP)
r = s.run(stop_time=STOP, inputs={"position_command": "step:3counts@0"}, timing=True)
t = time.perf_counter(); r2 = s.run(stop_time=STOP, inputs={"position_command": "step:3counts@0"})
wall = time.perf_counter() - t
assert r2.loop == "c", r2.loop
report(wall, overhead=r.master_overhead)
""",
    "ours, default, Python loop": """
from antenna_servo import orchestrator
from antenna_servo.servo import system as servo_system
s = servo_system.load(SSP)
r = s.run(stop_time=STOP, inputs={"position_command": "step:3counts@0"}, timing=True, loop="python")
t = time.perf_counter()
s.run(stop_time=STOP, inputs={"position_command": "step:3counts@0"}, loop="python")
report(time.perf_counter() - t, overhead=r.master_overhead)
""",
    "ours, default, stock pythonfmu binary": """
from antenna_servo import orchestrator
from antenna_servo.servo import system as servo_system
s = servo_system.load(SSP_STOCK)
s.run(stop_time=STOP, inputs={"position_command": "step:3counts@0"})
t = time.perf_counter(); s.run(stop_time=STOP, inputs={"position_command": "step:3counts@0"})
report(time.perf_counter() - t)
""",
    "ours, Jacobi, zoh 1 ms (engines' schedule)": """
from antenna_servo import orchestrator
from antenna_servo.servo import system as servo_system
s = servo_system.load(SSP)
t = time.perf_counter()
r = s.run(stop_time=STOP, inputs={"position_command": "step:3counts@0"}, algorithm="jacobi",
          hold="zoh")
report(time.perf_counter() - t)
""",
    "ours, Jacobi, every block at 1 ms": """
from antenna_servo import orchestrator
from antenna_servo.servo import system as servo_system
s = servo_system.load(SSP)
t = time.perf_counter()
r = s.run(stop_time=STOP, inputs={"position_command": "step:3counts@0"}, algorithm="jacobi",
          hold="zoh", uniform=True)
report(time.perf_counter() - t)
""",
    "libcosim (libcosimpy 0.0.6)": """
from antenna_servo.servo_package.engines import extract, variant_dir
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
log_output_level(CosimLogLevel.ERROR)
root = extract(Path(SSP), tempfile.mkdtemp())
ex = CosimExecution.from_ssp_file(str(variant_dir(root, "az")))
idx = {i.name.decode(): i.index for i in ex.slave_infos()}
ref = {v.name.decode(): v.reference for v in ex.slave_variables(idx["controller"])}
ex.real_initial_value(idx["controller"], ref["position_command"], STEP_RAD)
t = time.perf_counter()
assert ex.step(int(round(STOP / 1e-3)))
report(time.perf_counter() - t)
""",
    "ecos (ecospy 0.7.2)": """
from antenna_servo.servo_package.engines import extract, import_ecospy, variant_dir
ecospy = import_ecospy()
EcosLib, EcosSimulation = ecospy.EcosLib, ecospy.EcosSimulation
EcosLib.set_log_level("err")
root = extract(Path(SSP), tempfile.mkdtemp())
sim = EcosSimulation(ssp_path=str(variant_dir(root, "az")), step_size=1e-3)
sim.set_real("controller::position_command", STEP_RAD)
sim.init(parameter_set="az")
t = time.perf_counter()
sim.step(int(round(STOP / 1e-3)))
report(time.perf_counter() - t)
""",
    "fmpy simulate_ssp (0.3.32)": """
from fmpy.ssp.simulation import simulate_ssp
t = time.perf_counter()
rows = simulate_ssp(SSP, stop_time=STOP, step_size=1e-3,
                    input={"position_command": lambda t: STEP_RAD})
wall = time.perf_counter() - t
p = rows["motor.pressure"][len(rows) // 2:]
report(wall, pressure_p2p=float(p.max() - p.min()))
""",
}

MEMORY = """
from antenna_servo import orchestrator
from antenna_servo.servo import system as servo_system
s = servo_system.load(SSP)
t = time.perf_counter()
r = s.run(stop_time=STOP, inputs={"position_command": "step:3counts@0"}, csv=CSV, keep=20.0)
report(time.perf_counter() - t)
"""


def run_case(code, ssp, stop, csv=None, timeout=1800, stock=None):
    """(result dict or None, error text) of one case in a fresh interpreter."""
    script = PRELUDE + f"SSP = {str(ssp)!r}\nSSP_STOCK = {str(stock)!r}\nSTOP = {stop!r}\n" \
        f"STEP_RAD = {STEP_RAD!r}\n" \
        f"CSV = {csv!r}\n" + textwrap.dedent(code) + \
        "\nsys.stdout.flush()\n"
    try:
        proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                              timeout=timeout, cwd=Path(__file__).resolve().parents[2])
    except subprocess.TimeoutExpired:
        return None, f"timed out after {timeout} s"
    for line in proc.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[7:]), ""
    tail = (proc.stderr.strip().splitlines() or [f"exit code {proc.returncode}"])[-1]
    return None, tail[:160]


def main(argv=None):
    parser = argparse.ArgumentParser(description="Orchestrator against libcosim, ecos and fmpy")
    parser.add_argument("--ssp", default="build/antenna_servo.ssp")
    parser.add_argument("--stock-ssp", default="build/antenna_servo_stock.ssp",
                        help="the same package with pythonfmu's stock binary in the FMUs")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--long", type=float, default=600.0,
                        help="simulated s of the memory run (default 600)")
    args = parser.parse_args(argv)
    ssp = Path(args.ssp).resolve()
    print(f"40 s AZ limit-cycle case, 3-count step; best of {args.repeats} (wall times on a "
          f"machine shared with other work: compare within one run)")
    print(f"  {'case':<46} {'wall s':>8} {'x real time':>12} {'vs ours':>8} {'peak MB':>8}")
    results = {}
    for name, code in CASES.items():
        best, error = None, ""
        for _ in range(args.repeats):
            res, error = run_case(code, ssp, STOP, stock=Path(args.stock_ssp).resolve())
            if res is not None and (best is None or res["wall"] < best["wall"]):
                best = res
        results[name] = best
        if best is None:
            print(f"  {name:<46} could not run: {error}")
            continue
        ours = results[next(iter(CASES))]
        ratio = best["wall"] / ours["wall"] if ours else float("nan")
        extra = f"  (master overhead {best['overhead']:.0%})" if best.get("overhead") else ""
        if "pressure_p2p" in best:
            extra += f"  (limit cycle: pressure {best['pressure_p2p']:.0f} psi p-p)"
        print(f"  {name:<46} {best['wall']:8.3f} {STOP / best['wall']:12.1f} {ratio:8.2f} "
              f"{best['rss_mb']:8.0f}{extra}")
    ours, python, stock = (results.get(k) for k in list(CASES)[:3])
    if ours and stock:
        print(f"  native layer against pythonfmu's stock binary in this run: "
              f"{stock['wall'] / ours['wall']:.2f}x faster")
    if ours and python:
        print(f"  compiled loop against the Python loop in this run: "
              f"{python['wall'] / ours['wall']:.2f}x faster")
    if ours:
        x = STOP / ours["wall"]
        print(f"  target: the default case at >= {REAL_TIME_TARGET:g}x real time: {x:.1f}x "
              f"({'met' if x >= REAL_TIME_TARGET else 'not met'})")
    uniform, ecos = results.get("ours, Jacobi, every block at 1 ms"), results.get("ecos (ecospy 0.7.2)")
    if uniform and ecos:
        ratio = ecos["wall"] / uniform["wall"]
        print(f"  target: >= {ECOS_TARGET:g}x faster than ecos, ours every block at 1 ms (at least "
              f"ecos' FMU calls): {ratio:.2f}x ({'met' if ratio >= ECOS_TARGET else 'not met'})")
    with tempfile.TemporaryDirectory() as tmp:
        short, err_s = run_case(MEMORY, ssp, STOP, csv=str(Path(tmp) / "short.csv"))
        long_, err_l = run_case(MEMORY, ssp, args.long, csv=str(Path(tmp) / "long.csv"))
    if short and long_:
        print(f"  memory, ours streaming to CSV (keep 20 s): {STOP:g} s run {short['rss_mb']:.0f} MB, "
              f"{args.long:g} s run {long_['rss_mb']:.0f} MB "
              f"({long_['rss_mb'] / short['rss_mb'] - 1:+.1%}), {args.long / long_['wall']:.1f}x real time")
    else:
        print(f"  memory runs could not run: {err_s or err_l}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
