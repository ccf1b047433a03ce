"""Supervised runs (issue 20, items 5 and 6): faulty C valves swapped into the servo crash,
exit, hang and leak inside FMU calls; each run ends with its documented exit code, one line
naming the component and the FMI call, its rows and a `failed` sidecar; signals stop a run
whose FMU hangs within 2 s; a study accounts for every run once with its true status."""
import json
import signal
import subprocess
import sys
import time
import zipfile

import pytest

from faulty_fmus.build import FAULTS, build
from fmus_for_tests.fixtures import ROOT, package, ssp_file  # noqa: F401

PY = sys.executable
RUN = ["run", "--stop-time", "1", "--input", "position_command=step:3counts@0", "--isolate",
       "--quiet"]


@pytest.fixture(scope="module")
def faulty(tmp_path_factory):
    out = tmp_path_factory.mktemp("faulty")
    return {f: build(f, out) for f in FAULTS}


def cli(*args, timeout=120):
    p = subprocess.run([PY, "-m", "antenna_servo.orchestrator", *map(str, args)], cwd=ROOT,
                       capture_output=True, text=True, timeout=timeout)
    return p.returncode, p.stderr


def error_line(stderr):
    lines = [line for line in stderr.strip().splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), stderr
    return lines[0]


def rows(csv):
    lines = csv.read_text().splitlines()
    assert lines[0].startswith("time [s],")
    return [float(line.split(",", 1)[0]) for line in lines[1:]]


@pytest.mark.parametrize("fault, code, says", [
    ("segv", 18, "valve (segv.fmu) in fmi2DoStep crashed the FMUs' process (SIGSEGV"),
    ("abort", 18, "valve (abort.fmu) in fmi2DoStep crashed the FMUs' process (SIGABRT"),
    ("exit", 19, "valve (exit.fmu) in fmi2DoStep ended the FMUs' process (exit status 0)"),
    ("leak", 20, "valve (leak.fmu) in fmi2DoStep: the FMUs' process took"),
    ("hang_step", 16, "valve (hang_step.fmu) in fmi2DoStep had not returned"),
    ("hang_term", 16, "valve (hang_term.fmu) in fmi2Terminate had not returned"),
])
def test_a_faulty_fmu_ends_the_run_with_its_documented_outcome(ssp_file, faulty, tmp_path, fault,
                                                             code, says):
    out = tmp_path / f"{fault}.csv"
    (tmp_path / f"{fault}.json").write_text('{"status": "complete"}')   # a previous run's
    extra = ["--timeout", "4"] if fault.startswith("hang") else []
    extra += ["--fmu-memory", "300"] if fault == "leak" else []
    t0 = time.monotonic()
    rc, err = cli(*RUN[:1], ssp_file, *RUN[1:], "--swap", f"valve={faulty[fault]}", "--csv", out,
                  *extra)
    line = error_line(err)
    assert rc == code and says in line and f"kept in {out}" in line, err
    times = rows(out)                        # renamed into place, not left as .partial
    assert not (tmp_path / f"{fault}.csv.partial").exists()
    # the rows up to the fault (at 0.5 s) are all there; a hang in terminate has them all
    assert times[0] == 0.0 and times[-1] >= (1.0 if fault == "hang_term" else 0.49), times[-5:]
    side = json.loads((tmp_path / f"{fault}.json").read_text())
    assert side["status"] == "failed" and says in side["message"], side
    if fault.startswith("hang"):
        assert time.monotonic() - t0 < 4 + 2 + 30       # the limit plus the grace, and start-up


def test_an_fmu_log_message_with_percent_n_and_escapes_is_harmless(ssp_file, faulty, tmp_path):
    out = tmp_path / "log.csv"
    rc, err = cli(*RUN[:1], ssp_file, *RUN[1:5], "--swap", f"valve={faulty['log']}", "--csv", out)  # in-process
    lines = err.strip().splitlines()
    assert rc == 0 and rows(out)[-1] == 1.0, err
    assert "\x1b" not in err and "\x07" not in err, err
    assert any(line.startswith("warning: valve: faulty valve %n%n") and "\\x1b[2J" in line
               for line in lines), err


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_stops_a_run_whose_fmu_hangs_within_two_seconds(ssp_file, faulty, tmp_path, sig):
    out = tmp_path / "h.csv"
    p = subprocess.Popen([PY, "-m", "antenna_servo.orchestrator", *RUN[:1], str(ssp_file),
                          *RUN[1:], "--swap", f"valve={faulty['hang_step']}", "--csv", str(out)],
                         cwd=ROOT, stderr=subprocess.PIPE, text=True)
    partial = tmp_path / "h.csv.partial"
    t0 = time.monotonic()
    while not (partial.exists() and "\n0.5," in partial.read_text()) and time.monotonic() - t0 < 60:
        time.sleep(0.1)
    time.sleep(0.3)                               # now inside the hung doStep
    t0 = time.monotonic()
    p.send_signal(sig)
    _, err = p.communicate(timeout=30)
    stopped = time.monotonic() - t0
    line = error_line(err)
    assert p.returncode == 130 and "valve (hang_step.fmu) in fmi2DoStep" in line, err
    assert stopped < 2.0, stopped
    assert rows(out)[-1] == 0.5


def test_supervised_and_in_process_runs_write_the_same_rows(ssp_file, tmp_path):
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    assert cli(*RUN[:1], ssp_file, *RUN[1:], "--csv", a)[0] == 0
    assert cli(*RUN[:1], ssp_file, *RUN[1:5], "--quiet", "--csv", b)[0] == 0     # in-process
    assert a.read_text() == b.read_text() and len(rows(a)) == 101


def test_a_study_accounts_for_every_run_once_with_its_true_status(ssp_file, faulty, tmp_path):
    bad = tmp_path / "bad.ssp"                   # the package with the valve that crashes above 45
    with zipfile.ZipFile(ssp_file) as src, zipfile.ZipFile(bad, "w", zipfile.ZIP_DEFLATED) as z:
        for e in src.infolist():
            if e.filename.endswith("/valve.fmu") or e.filename == "resources/valve.fmu":
                z.write(faulty["segv_above"], e.filename)
            else:
                z.writestr(e, src.read(e))
    study = tmp_path / "s.toml"
    study.write_text('[study]\nname = "corner"\nparameter_set = "az"\nstop_time = 1.0\n'
                     '[grid]\n"valve.flow_gain" = [30.0, 40.0, 50.0, 60.0]\n')
    out = tmp_path / "out"
    p = subprocess.run([PY, "-m", "antenna_servo.studies", bad, "--study", study, "--out", out,
                        "--workers", "1", "--no-plot"], cwd=ROOT, capture_output=True, text=True,
                       timeout=300)
    import csv
    with open(out / "runs.csv", newline="") as f:
        table = list(csv.DictReader(f))
    assert p.returncode == 1 and "(2 ok, 2 failed)" in p.stdout + p.stderr, p.stderr
    assert sorted(float(r["valve.flow_gain"]) for r in table) == [30.0, 40.0, 50.0, 60.0]
    assert len({r["run_key"] for r in table}) == 4
    for r in table:
        crashed = float(r["valve.flow_gain"]) > 45
        assert r["status"] == ("failed" if crashed else "ok"), r
        if crashed:
            assert "valve (valve.fmu) in fmi2DoStep crashed the FMUs' process (SIGSEGV" \
                in r["message"], r


def test_the_fmi_logger_formats_printf_arguments_and_never_writes_through_percent_n():
    import ctypes
    from antenna_servo.fmi.log_format import logger_callback
    got = []
    cb = logger_callback(lambda env, name, status, category, text: got.append(text))
    if cb is None:
        pytest.skip("the logger's arguments are read on x86-64 Linux only")
    call = ctypes.cast(cb, ctypes.c_void_p).value
    target = ctypes.c_int(7)
    # the registers and stack slots as a C caller fills them (doubles in xmm, the rest in
    # r9 and on the stack, in order)
    f = ctypes.cast(call, ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int,
                                           ctypes.c_char_p, ctypes.c_char_p, ctypes.c_double,
                                           ctypes.c_int, ctypes.c_char_p, ctypes.c_void_p,
                                           ctypes.c_long, ctypes.c_long, ctypes.c_double))
    f(None, b"v", 1, b"c", b"t=%g s, %5.2f%%, n=%d, %s, %n, %ld %ld", 2.5, -3, b"name",
      ctypes.addressof(target), 1 << 40, -2, 0.125)
    assert got == [b"t=2.5 s,  0.12%, n=-3, name, %n, 1099511627776 -2"], got
    assert target.value == 7                    # %n wrote nothing
