"""A seeded mutation fuzzer over the readers of user input: SSD, SSV, study files, stimuli
(texts and CSV files) and the run options of the command line.

Each case mutates one valid input (bytes, XML attributes and elements, TOML values, option
values), runs the real command line in this process on the real FMUs, and checks the outcome:
success, or exit with a documented code and a one-line `error:` message; never a traceback,
an "unexpected" error, a hang (a per-case alarm), or a file written outside the case's own
output folder.  `make fuzz` runs many more cases than the test suite
(`python -m tests.fuzz_inputs --cases N --seed S`).
"""
import contextlib
import io
import os
import random
import re
import shutil
import signal
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
if str(ROOT / "tests") not in sys.path:
    sys.path.insert(0, str(ROOT / "tests"))

from fmus_for_tests.ssp_text import ssd_text, ssv_text, write_package  # noqa: E402

#: the orchestrator's documented exit codes (docs/orchestrator.md); 1 is "unexpected"
ORCHESTRATOR_CODES = {0, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16}
#: the studies tool's (docs/studies.md); 3 is "unexpected"
STUDY_CODES = {0, 2}
CASE_LIMIT_S = 60          # per case: far above any case's time, even on a loaded machine

HOSTILE_TEXT = ["", " ", "a b", "x-y", "p[0]", "a.b", "'", '"', "\\", "__import__('os')",
                "x\"); import os; os.system('touch PWNED'); (\"", "${HOME}", "../../x",
                "/etc/passwd", "é", "\u202e", "nan", "inf", "-inf", "1e300", "-0", "0x10",
                "9" * 400, "A" * 100_000, "\t", "1,5", "true"]
HOSTILE_NUMBERS = ["nan", "NaN", "inf", "-inf", "INF", "1e300", "-1e300", "1e-300", "-0", "0",
                   "-1", "1e6", "4.9e-324", "1.7976931348623157e308", "", "abc", "1e", "0x1p3"]


class Hang(BaseException):
    """Raised by the per-case alarm; a BaseException so no handler under test swallows it."""


def _alarm(signum, frame):
    raise Hang()


def call(main, argv, cwd):
    """Run `main(argv)` in `cwd`; returns (exit code, stderr text, seconds)."""
    err = io.StringIO()
    old = os.getcwd()
    os.chdir(cwd)
    prev = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(CASE_LIMIT_S)
    t0 = time.perf_counter()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            try:
                code = main(argv)
            except SystemExit as exc:          # argparse usage errors
                code = exc.code if isinstance(exc.code, int) else 2
            except Hang:
                code = f"hang (over {CASE_LIMIT_S} s)"
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, prev)
        os.chdir(old)
    return code, err.getvalue(), time.perf_counter() - t0


def verdict(code, stderr, allowed):
    """None if the outcome is acceptable, else what is wrong."""
    if code not in allowed:
        return f"exit code {code}"
    if "Traceback" in stderr:
        return "traceback"
    if "unexpected" in stderr:
        return "unexpected error"
    errors = [line for line in stderr.splitlines() if "error:" in line]
    if code != 0 and not errors:
        return "no error line"
    if len(errors) > 1:
        return "several error lines"
    return None


# ---------------------------------------------------------------------- mutators
def mutate_bytes(rng, data):
    data = bytearray(data)
    for _ in range(rng.randint(1, 4)):
        op = rng.random()
        i = rng.randrange(len(data) + 1)
        if op < 0.3 and data:
            del data[i:i + rng.randint(1, 64)]
        elif op < 0.6:
            data[i:i] = rng.choice([b"<", b">", b"\"", b"&", b"\x00", b"\xff\xfe", b"]]>", b"<!--",
                                    b"<x>" * 50, rng.randbytes(rng.randint(1, 16))])
        elif data:
            j = min(len(data) - 1, i)
            data[j] = rng.randrange(256)
    return bytes(data)


ATTR = re.compile(rb'(\w+(?::\w+)?)="([^"]*)"')


def mutate_xml(rng, text):
    """Replace attribute values, duplicate or drop elements, nest annotations, change the
    declared encoding."""
    data = text.encode()
    op = rng.random()
    attrs = list(ATTR.finditer(data))
    if op < 0.55 and attrs:
        m = rng.choice(attrs)
        value = rng.choice(HOSTILE_TEXT + HOSTILE_NUMBERS).encode("utf-8")
        value = value.replace(b"&", b"&amp;").replace(b"<", b"&lt;").replace(b'"', b"&quot;")
        return data[:m.start(2)] + value + data[m.end(2):]
    lines = data.split(b"\n")
    if op < 0.7 and len(lines) > 3:
        i = rng.randrange(1, len(lines) - 1)
        if rng.random() < 0.5:
            del lines[i]
        else:
            lines.insert(i, lines[i])
        return b"\n".join(lines)
    if op < 0.8:
        depth = rng.choice([10, 200, 5000])
        nest = b"<a>" * depth + b"</a>" * depth
        ann = (b'<ssc:Annotations><ssc:Annotation type="x">' + nest +
               b"</ssc:Annotation></ssc:Annotations>")
        return data.replace(b"</ssd:System>", ann + b"</ssd:System>", 1) if b"</ssd:System>" in data \
            else data.replace(b"</ssv:ParameterSet>", ann + b"</ssv:ParameterSet>", 1)
    if op < 0.9:
        enc = rng.choice([b"UTF-16", b"latin-1", b"x-unknown", b"ebcdic", b"utf-32"])
        return data.replace(b'encoding="UTF-8"', b'encoding="' + enc + b'"', 1)
    return mutate_bytes(rng, data)


STUDY = """[study]
name = "fuzz"
parameter_set = "az"
stop_time = 0.1
output_interval = 0.01

[stimulus]
position_command = "step:3counts@0"

[parameters]
"motor.inertia" = 1.0

[grid]
"controller.sample_period" = [0.05, 0.1]

[monte_carlo]
samples = 2
seed = 1

[monte_carlo.parameters]
"structure.gear_stiffness" = { dist = "normal", mean = 2.1654e11, std = 1e9, low = 1e11, high = 3e11 }

[figures]
p2p = { metric = "peak_to_peak", signal = "pressure" }
"""

TOML_VALUES = ["nan", "inf", "-inf", "1e300", "-0.0", "0", "-1", "1e30", "10000000000000000000000",
               "100000000", '"x"', '"../../outside"', '"/tmp/abs"', "[]", "[1, 2]", "{}",
               "{ dist = \"normal\" }", "true", '"step:nan@0"', '"csv:/etc/passwd"',
               '"' + "A" * 5000 + '"', '"ramp:1e300"', '"sine:1,nan"']


def mutate_study(rng, text):
    lines = text.split("\n")
    idx = [i for i, line in enumerate(lines) if "=" in line]
    i = rng.choice(idx)
    key = lines[i].split("=", 1)[0]
    op = rng.random()
    if op < 0.7:
        lines[i] = key + "= " + rng.choice(TOML_VALUES)
    elif op < 0.85:
        lines[i] = rng.choice(['"a.b.c"', "name", '"x"', '"motor."', '".x"', '"motor.nope"',
                               "[weird]", "1"]) + " = " + lines[i].split("=", 1)[1]
    else:
        return mutate_bytes(rng, text.encode()).decode("utf-8", "replace")
    return "\n".join(lines)


STIMULI = ["step:3counts@0", "ramp:0.001@1~2", "sine:1e-4,0.5,90@0", "const:0.001",
           "step:1deg@0"]


def mutate_stimulus(rng):
    base = rng.choice(STIMULI)
    op = rng.random()
    if op < 0.4:
        return re.sub(r"[0-9.e-]+", lambda m: rng.choice(HOSTILE_NUMBERS) or "x", base, count=1)
    if op < 0.6:
        return rng.choice(["step:", "step", ":", "step:1furlong@0", "step:1@nan", "sine:1",
                           "sine:1,2,3,4,5", "ramp:1@2~1", "csv:", "csv:missing.csv",
                           "bogus:1", "step:1@1e300", "step:3counts@0@1", "step:" + "9" * 500])
    return base[:rng.randrange(len(base))] + rng.choice(["", "x", "@", "~", ",", "counts"])


def stimulus_csv(rng):
    base = "time,position_command [rad]\n0,0\n0.01,1e-5\n0.02,2e-5\n1,1e-4\n"
    op = rng.random()
    if op < 0.3:
        return mutate_bytes(rng, base.encode())
    if op < 0.5:
        return rng.choice([b"", b"\n", b"time\n", b"<xml/>\n", b"PK\x03\x04junk",
                           b"time,position_command\n1,0\n0,1\n", b"time,position_command\n0,nan\n",
                           b"time,position_command\n0,1,2\n", b"time,position_command\n0\n",
                           b"time,time\n0,0\n", b"time;position_command\n0;0\n",
                           b"\xff\xfe\x00t\x00i\x00m\x00e", b"time,position_command [furlong]\n0,0\n"])
    lines = base.split("\n")
    i = rng.randrange(1, len(lines) - 1)
    cells = lines[i].split(",")
    cells[rng.randrange(len(cells))] = rng.choice(HOSTILE_NUMBERS)
    lines[i] = ",".join(cells)
    return "\n".join(lines).encode()


RUN_OPTIONS = ["--stop-time", "--start-time", "--step", "--output-interval", "--keep",
               "--check-step", "--coupling-tolerance", "--real-time", "--timeout", "--max-memory"]


# ---------------------------------------------------------------------- the campaign
class Campaign:
    """Fuzz cases against one scratch folder holding a small unpacked package."""

    def __init__(self, work, fmu_dir, seed):
        self.work = Path(work)
        self.rng = random.Random(seed)
        self.pkg = write_package(self.work / "pkg", fmu_dir)
        self.ssd = (self.pkg / "SystemStructure.ssd").read_text()
        self.ssv = (self.pkg / "resources" / "az.ssv").read_text()
        self.tally = {}
        self.failures = []

    def _case(self, kind, main, argv, allowed, case_dir):
        before = set(self.work.rglob("*"))
        code, err, secs = call(main, argv, case_dir)
        problem = verdict(code, err, allowed)
        written = [p for p in set(self.work.rglob("*")) - before
                   if case_dir not in p.parents and p != case_dir]
        if problem is None and written:
            problem = f"wrote {written[0]} outside the case's folder"
        if problem is None and (self.work / "PWNED").exists():
            problem = "input ran code"
        t = self.tally.setdefault(kind, {"cases": 0, "ok": 0, "refused": 0, "failed": 0})
        t["cases"] += 1
        if problem:
            t["failed"] += 1
            last = err.strip().splitlines()[-1:] if err.strip() else [""]
            self.failures.append((kind, problem, argv, last[0][:300]))
        else:
            t["ok" if code == 0 else "refused"] += 1

    def _fresh_dir(self):
        d = self.work / "case"
        if d.exists():
            shutil.rmtree(d)
        d.mkdir()
        return d

    def ssd_case(self):
        from antenna_servo.orchestrator.cli import main
        text = mutate_xml(self.rng, self.ssd)
        d = self._fresh_dir()
        (self.pkg / "SystemStructure.ssd").write_bytes(text)
        try:
            self._case("ssd", main, ["check", str(self.pkg)], ORCHESTRATOR_CODES, d)
        finally:
            (self.pkg / "SystemStructure.ssd").write_text(self.ssd)

    def ssv_case(self):
        from antenna_servo.orchestrator.cli import main
        text = mutate_xml(self.rng, self.ssv)
        d = self._fresh_dir()
        (self.pkg / "resources" / "az.ssv").write_bytes(text)
        try:
            self._case("ssv", main, ["check", str(self.pkg), "--parameter-set", "az"],
                       ORCHESTRATOR_CODES, d)
        finally:
            (self.pkg / "resources" / "az.ssv").write_text(self.ssv)

    def study_case(self):
        from antenna_servo.studies.cli import main
        d = self._fresh_dir()
        f = d / "study.toml"
        f.write_text(mutate_study(self.rng, STUDY), encoding="utf-8")
        self._case("study", lambda a: main(a), [str(self.pkg), "--study", str(f), "--check"],
                   STUDY_CODES, d)

    def stimulus_case(self):
        from antenna_servo.orchestrator.cli import main
        d = self._fresh_dir()
        if self.rng.random() < 0.5:
            spec = mutate_stimulus(self.rng)
        else:
            (d / "stim.csv").write_bytes(stimulus_csv(self.rng))
            spec = "csv:stim.csv" + self.rng.choice(["", ":position_command", ":nope", ":1"])
        name = self.rng.choice(["position_command", "position_command", "disturbance_torque",
                                "nope", "controller.position_command", "a.b"])
        self._case("stimulus", main, ["run", str(self.pkg), "--stop-time", "0.05", "--quiet",
                                      "--input", f"{name}={spec}", "--csv", "out.csv"],
                   ORCHESTRATOR_CODES, d)

    def options_case(self):
        from antenna_servo.orchestrator.cli import main
        d = self._fresh_dir()
        argv = ["run", str(self.pkg), "--stop-time", "0.05", "--quiet", "--csv", "out.csv"]
        for _ in range(self.rng.randint(1, 2)):
            opt = self.rng.choice(RUN_OPTIONS)
            argv += [opt + "=" + self.rng.choice(HOSTILE_NUMBERS)]
        if self.rng.random() < 0.2:
            argv += ["--parameter", self.rng.choice(["controller.sample_period", "structure.max_step",
                                                     "motor.inertia", "dac.bits", "nope.x", "x"])
                     + "=" + self.rng.choice(HOSTILE_NUMBERS)]
        self._case("options", main, argv, ORCHESTRATOR_CODES, d)

    def run(self, cases, mix=(("ssd", 4), ("ssv", 2), ("study", 2), ("stimulus", 1),
                              ("options", 1))):
        kinds = [k for k, w in mix for _ in range(w)]
        for _ in range(cases):
            getattr(self, self.rng.choice(kinds) + "_case")()
        return self.tally, self.failures


def main(argv=None):
    import argparse
    import tempfile
    p = argparse.ArgumentParser(prog="python -m tests.fuzz_inputs", description=__doc__)
    p.add_argument("--cases", type=int, default=5000)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--fmus", default=str(ROOT / "build" / "fmus"))
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="fuzz_") as work:
        t0 = time.perf_counter()
        tally, failures = Campaign(work, args.fmus, args.seed).run(args.cases)
        for kind, t in sorted(tally.items()):
            print(f"{kind:<9} {t['cases']:>6} cases: {t['ok']} ran, {t['refused']} refused with a "
                  f"documented code, {t['failed']} failed")
        for f in failures[:50]:
            print("FAIL", *f)
        print(f"{args.cases} cases in {time.perf_counter() - t0:.0f} s; {len(failures)} failed")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
