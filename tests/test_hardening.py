"""Hostile and careless input: temp-directory hygiene, bad numbers, memory bounds, outputs,
interrupts and timeouts, archives, strict CSV stimuli, study files (issue 9), plus the
seeded fuzzer over every reader (tests/fuzz_inputs.py)."""
import os
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from fmus_for_tests.fixtures import ROOT, package, ssp_file  # noqa: F401
from fmus_for_tests.ssp_text import ssd_text, write_package

import fuzz_inputs

PY = sys.executable


def cli(*args, env=None, cwd=ROOT, timeout=300):
    p = subprocess.run([PY, "-m", "antenna_servo.orchestrator", *map(str, args)], cwd=cwd, capture_output=True,
                       text=True, env=env, timeout=timeout)
    return p.returncode, p.stdout, p.stderr


def one_error_line(stderr):
    lines = [line for line in stderr.strip().splitlines() if line.strip()]
    return len(lines) == 1 and lines[0].startswith("error: ") and "unexpected" not in lines[0]


# ---------------------------------------------------------------------- temp directory
def test_no_command_leaves_anything_in_the_temp_directory(ssp_file, tmp_path):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    env = dict(os.environ, TMPDIR=str(tmp), ANTENNA_SERVO_CACHE=str(tmp_path / "cache"))
    outcomes = [cli("plan", ssp_file, env=env),
                cli("check", ssp_file, "--parameter-set", "az", env=env),
                cli("run", ssp_file, "--stop-time", "0.2", "--quiet", "--csv", tmp_path / "a.csv",
                    env=env),
                cli("run", ssp_file, "--stop-time", "0.2", "--parameter", "dac.bits=0", env=env),
                cli("check", tmp_path / "missing.ssp", env=env)]
    assert [c for c, _, _ in outcomes] == [0, 0, 0, 10, 3]
    # a killed run
    p = subprocess.Popen([PY, "-m", "antenna_servo.orchestrator", "run", ssp_file, "--stop-time", "100",
                          "--quiet", "--csv", tmp_path / "k.csv"], cwd=ROOT, env=env,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _wait_for_rows(tmp_path / "k.csv.partial")
    p.kill()
    p.wait()
    assert list(tmp.iterdir()) == []
    # the archives were extracted once, into the cache, by content
    entries = [e for e in (tmp_path / "cache").iterdir() if e.is_dir() and not e.name.startswith(".")]
    assert 1 <= len(entries) <= 8 and all(len(e.name) == 64 for e in entries)
    assert all((tmp_path / "cache" / f"{e.name}.manifest").is_file() for e in entries)
    # the killed run's rows stay readable under the .partial name
    rows = (tmp_path / "k.csv.partial").read_text().splitlines()
    assert rows[0].startswith("time [s],") and len(rows) > 2


def _wait_for_rows(path, rows=3, limit=120):
    t0 = time.time()
    while time.time() - t0 < limit:
        if path.exists() and path.read_text().count("\n") >= rows:
            return
        time.sleep(0.2)
    raise AssertionError(f"{path}: no rows after {limit} s")


def test_the_cache_is_trimmed_to_its_bound(tmp_path, monkeypatch):
    from antenna_servo.fmi import archive, cache
    tmp_path.chmod(0o700)
    monkeypatch.setattr(cache, "_ROOT", tmp_path)
    monkeypatch.setattr(cache, "_CACHE", {})
    monkeypatch.setattr(cache, "_LOCKS", {})
    monkeypatch.setenv("ANTENNA_SERVO_CACHE_MAX_MB", "1")
    old = time.time() - 2 * cache.CACHE_GRACE_S
    made = []
    for i in range(4):
        z = tmp_path.parent / f"a{i}.zip"
        with zipfile.ZipFile(z, "w", zipfile.ZIP_STORED) as f:
            f.writestr("blob", os.urandom(400_000))
        folder = archive.extract_once(z)
        os.utime(folder, (old + i, old + i))
        made.append(folder)
    for f in list(cache._LOCKS.values())[:-1]:     # as if the processes that used them had ended
        f.close()
    cache._LOCKS = {made[-1].name: cache._LOCKS[made[-1].name]}
    cache._trim(tmp_path, keep=made[-1])
    left = sorted(p for p in tmp_path.iterdir() if len(p.name) == 64)
    # 4 x 0.4 MB over a 1 MiB bound: the two oldest go, the newest (in use) stays
    assert left == sorted(made[2:])


# ---------------------------------------------------------------------- numbers
@pytest.mark.parametrize("option,value,code,words", [
    ("--stop-time", "nan", 8, "stop time"), ("--stop-time", "inf", 8, "stop time"),
    ("--stop-time", "1e300", 8, "stop time"), ("--start-time", "nan", 8, "start time"),
    ("--step", "nan", 8, "--step"), ("--step", "inf", 8, "--step"),
    ("--output-interval", "nan", 2, "--output-interval"), ("--output-interval", "-1", 2, ">= 0"),
    ("--keep", "nan", 2, "--keep"), ("--keep", "-1", 2, "--keep"), ("--keep", "0", 2, "> 0"),
    ("--check-step", "inf", 2, "--check-step"), ("--check-step", "-0", 2, "--check-step"),
    ("--coupling-tolerance", "nan", 2, "--coupling-tolerance"),
    ("--real-time", "1e-300", 2, "--real-time"), ("--real-time", "nan", 2, "--real-time"),
    ("--timeout", "0", 2, "--timeout"), ("--timeout", "inf", 2, "--timeout"),
    ("--max-memory", "nan", 2, "--max-memory"),
])
def test_bad_numbers_in_run_options(package, tmp_path, option, value, code, words):
    from antenna_servo.orchestrator.cli import main
    import contextlib
    import io
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        got = main(["run", str(package), "--stop-time", "0.1", "--quiet", f"{option}={value}"],
                   out=io.StringIO())
    assert got == code and one_error_line(err.getvalue()) and words in err.getvalue(), err.getvalue()


@pytest.mark.parametrize("param,value,code", [
    ("controller.sample_period", "nan", 8), ("controller.sample_period", "inf", 8),
    ("structure.max_step", "nan", 8), ("structure.max_step", "1e300", 8),
    ("structure.max_step", "-inf", 8)])
def test_bad_step_constraints_are_refused_by_name(package, param, value, code):
    t0 = time.perf_counter()
    got, _, err = cli("plan", package, "--parameter", f"{param}={value}")
    assert got == code and one_error_line(err) and param.split(".")[1] in err, err
    assert time.perf_counter() - t0 < 60


def test_plan_is_bounded_for_huge_limits():
    from antenna_servo.fmi import steps
    t0 = time.process_time()
    plan = steps.negotiate({"c": ("sampled", 0.05, "p"), "s": ("continuous", 1e6, "m")})
    assert plan.blocks["s"].factor == 1 and time.process_time() - t0 < 1.0
    # incommensurate sample periods: refused, not compiled for ever
    with pytest.raises(steps.LimitError, match="repeat only every"):
        steps.negotiate({"a": ("sampled", 0.123456789, "p"), "b": ("sampled", 0.987654321, "p")})
    # continuous limits without a sample period nest into a bounded schedule
    plan = steps.negotiate({"a": ("continuous", 0.001, "m"), "b": ("continuous", 1e6, "m"),
                            "c": ("continuous", 0.0037, "m")})
    assert plan.hyperperiod <= steps.MAX_HYPERPERIOD and plan.blocks["c"].factor == 2


# ---------------------------------------------------------------------- memory
def test_a_long_run_without_a_file_is_refused_up_front_with_an_estimate(package):
    import resource
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    code, _, err = cli("run", package, "--stop-time", "1000000", "--quiet")
    assert code == 15 and one_error_line(err) and "GiB" in err and "--csv" in err, err
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss == before


def test_rows_kept_in_memory_stay_within_the_limit(package, tmp_path):
    from antenna_servo import orchestrator
    from antenna_servo.servo import system as servo_system
    system = servo_system.load(package, parameter_set="az")
    # a 3 s run at 1 ms rows needs ~3000 rows; a 0.05 MiB limit keeps only the last ones
    result = system.run(stop_time=3.0, output_interval=0.001, csv=tmp_path / "all.csv",
                        max_memory=0.05 * (1 << 20), hold="zoh")       # the plant at 1 ms
    kept = len(result.time)
    row_bytes = 8 * (len(result.columns) + 1)
    assert kept * row_bytes <= 0.05 * (1 << 20) and kept < 3001
    assert result.time[-1] == pytest.approx(3.0) and np.all(np.diff(result.time) > 0)
    rows = (tmp_path / "all.csv").read_text().splitlines()
    assert len(rows) == 3002          # the header and every row
    assert any("kept in memory" in w for w in result.warnings)
    last = np.array([float(x) for x in rows[-1].split(",")])
    assert np.allclose(last[1:], result.data[-1], rtol=0, atol=0)


def test_row_buffer_grows_and_rings():
    from antenna_servo.orchestrator.observers import RowBuffer
    b = RowBuffer(2)
    for i in range(10000):
        b.append(i * 0.1, [i, -i])
    t, d = b.arrays()
    assert len(t) == 10000 and d[-1, 1] == -9999 and len(b.blocks) == 3
    r = RowBuffer(2, capacity=5000)
    for i in range(12345):
        r.append(float(i), [i, i])
    t, d = r.arrays()
    assert list(t[[0, -1]]) == [12345 - 5000, 12344] and np.all(np.diff(t) == 1)


# ---------------------------------------------------------------------- outputs
def test_two_runs_never_splice_one_csv(package, tmp_path):
    out = tmp_path / "same.csv"
    # long enough to be still running when the second run starts (SIGINT ends it below)
    first = subprocess.Popen([PY, "-m", "antenna_servo.orchestrator", "run", package, "--stop-time", "3000",
                              "--quiet", "--csv", out], cwd=ROOT, stderr=subprocess.PIPE, text=True)
    _wait_for_rows(out.with_name("same.csv.partial"))
    code, _, err = cli("run", package, "--stop-time", "1", "--quiet", "--csv", out)
    assert code == 14 and one_error_line(err) and "another run" in err, err
    first.send_signal(signal.SIGINT)
    assert first.wait(60) == 130
    lines = out.read_text().splitlines()
    times = [float(line.split(",")[0]) for line in lines[1:]]
    assert np.all(np.diff(times) > 0) and all(len(line.split(",")) == len(lines[0].split(","))
                                                for line in lines)


@pytest.mark.parametrize("option,path,words", [
    ("--plot", "{tmp}/x.txt", "ending in .png"), ("--plot", "{tmp}", "is a folder"),
    ("--csv", "{tmp}/file.txt/x.csv", "cannot create its folder"),
    ("--csv", "/proc/no/x.csv", "cannot create its folder")])
def test_bad_output_paths_are_refused_before_the_run(package, tmp_path, option, path, words):
    (tmp_path / "file.txt").write_text("a file, not a folder")
    t0 = time.perf_counter()
    code, _, err = cli("run", package, "--stop-time", "600", "--quiet", option,
                       path.format(tmp=tmp_path))
    assert code == 14 and one_error_line(err) and words in err, err
    assert time.perf_counter() - t0 < 60     # refused before 600 s of simulation


def test_ctrl_c_keeps_the_csv_blames_nobody_and_exits_130(package, tmp_path):
    out = tmp_path / "i.csv"
    p = subprocess.Popen([PY, "-m", "antenna_servo.orchestrator", "run", package, "--stop-time", "100",
                          "--quiet", "--csv", out], cwd=ROOT, stderr=subprocess.PIPE, text=True)
    _wait_for_rows(out.with_name("i.csv.partial"), rows=50)
    p.send_signal(signal.SIGINT)
    err = p.stderr.read()
    assert p.wait(60) == 130
    assert one_error_line(err) and "interrupted at t=" in err and "fmi2" not in err, err
    rows = out.read_text().splitlines()
    assert len(rows) > 50 and float(rows[-1].split(",")[0]) < 100


def test_timeout_stops_the_run_and_keeps_its_rows(package, tmp_path):
    out = tmp_path / "t.csv"
    # 8 s: the limit counts from before the FMUs are instantiated, which alone took more than
    # 3 s on a loaded machine; 10^4 s simulated take over a minute even in the compiled loop
    # (about 100 x real time), so the limit still stops it
    code, _, err = cli("run", package, "--stop-time", "10000", "--quiet", "--csv", out,
                       "--timeout", "8")
    assert code == 16 and one_error_line(err) and "wall-clock limit of 8 s" in err, err
    rows = out.read_text().splitlines()
    assert len(rows) > 2 and float(rows[-1].split(",")[0]) < 10000


def test_guard_gives_up_on_a_call_that_never_returns():
    from antenna_servo.orchestrator import guard
    hung = []
    g = guard.RunGuard(timeout=0.2, on_hang=hung.append)
    old = guard.HANG_GRACE_S
    guard.HANG_GRACE_S = 0.2
    try:
        with g:
            time.sleep(1.0)          # an FMU call that does not come back in time
    finally:
        guard.HANG_GRACE_S = old
    assert hung == [g] and g.reason == "timeout"


# ---------------------------------------------------------------------- archives
def _zip(path, entries, method=zipfile.ZIP_DEFLATED):
    with zipfile.ZipFile(path, "w", method) as z:
        for name, data in entries.items():
            z.writestr(name, data)
    return path


def test_zip_bombs_bad_names_and_methods_are_refused(tmp_path):
    from antenna_servo.fmi import archive, errors
    bomb = _zip(tmp_path / "bomb.ssp", {"SystemStructure.ssd": b"\0" * (50 << 20)})
    with pytest.raises(errors.UnsafeArchiveError, match="zip bomb"):
        archive.safe_extract(bomb, tmp_path / "b")
    raw = bytearray(_zip(tmp_path / "name.ssp", {"AB.ssd": b"x"}, zipfile.ZIP_STORED).read_bytes())
    for sig, flag in ((b"PK\x03\x04", 6), (b"PK\x01\x02", 8)):
        i = raw.find(sig)
        raw[i + flag + 1] |= 0x08                  # general purpose bit 11: the name is UTF-8
    raw = raw.replace(b"AB.ssd", b"\xc3\x28.ssd")   # ... but it is not
    bad = tmp_path / "bad_name.ssp"
    bad.write_bytes(bytes(raw))
    with pytest.raises(errors.CorruptFileError, match="not valid UTF-8"):
        archive.safe_extract(bad, tmp_path / "n")
    lz = _zip(tmp_path / "method.ssp", {"SystemStructure.ssd": b"x" * 100}, zipfile.ZIP_STORED)
    raw = bytearray(lz.read_bytes())
    for sig, off in ((b"PK\x03\x04", 8), (b"PK\x01\x02", 10)):
        i = raw.find(sig)
        raw[i + off:i + off + 2] = (99).to_bytes(2, "little")     # AES / unknown method
    lz.write_bytes(bytes(raw))
    with pytest.raises(errors.CorruptFileError, match="compression method 99"):
        archive.safe_extract(lz, tmp_path / "m")
    code, _, err = cli("check", lz)
    assert code == 4 and one_error_line(err)


# ---------------------------------------------------------------------- files the SSD names
def test_long_sources_and_empty_bindings_are_one_line_errors(tmp_path):
    fmus = ROOT / "build" / "fmus"
    for source, code, words in (("x" * 300 + ".fmu", 3, "too long"), ("A" * 100_000, 4, "100000"),
                                ("a/" * 3000, 4, "characters")):
        pkg = write_package(tmp_path / f"p{code}{len(source)}", fmus, ssd=ssd_text(sources={"dac": source}))
        got, _, err = cli("check", pkg)
        assert got == code and one_error_line(err) and words in err, err
    text = ssd_text().replace('<ssd:ParameterBinding source="resources/az.ssv"/>',
                              "<ssd:ParameterBinding/>")
    pkg = write_package(tmp_path / "nobind", fmus, ssd=text)
    got, _, err = cli("check", pkg)
    assert got == 4 and "neither a source nor inline" in err, err


@pytest.mark.parametrize("content,words", [
    (b"<?xml version='1.0'?><ssd/>\n<x>1</x>\n", "first column must be 'time'"),
    (b"time,position_command\n0,0\n1,<script>\n", "row 3, column 'position_command': not a number"),
    (b"time,position_command\n0,0,0\n", "row 2 has 3 columns"),
    (b"time,time\n0,0\n", "repeats"), (b"\xff\xfe\x00t", "not a UTF-8"),
    (b"time,position_command\n0,nan\n", "not finite"),
    (b"time,position_command\n1,0\n0,0\n", "non-decreasing")])
def test_csv_stimuli_are_parsed_strictly(package, tmp_path, content, words):
    f = tmp_path / "s.csv"
    f.write_bytes(content)
    code, _, err = cli("run", package, "--stop-time", "0.1", "--quiet", "--input",
                       f"position_command=csv:{f}")
    assert code == 12 and one_error_line(err) and words in err, err
    assert "<script>" not in err and "<ssd" not in err


# ---------------------------------------------------------------------- study files
def _study(tmp_path, text):
    f = tmp_path / "s.toml"
    f.write_text(text)
    return f


STUDY = """[study]
name = {name}
stop_time = 0.1
[grid]
"dac.bits" = {bits}
{mc}"""


@pytest.mark.parametrize("name,bits,mc,words", [
    ('"../outside"', "[10, 12]", "", "study.name"), ('"/tmp/abs"', "[10, 12]", "", "study.name"),
    ('"ok"', "[12, 1000000000000000000000000000000]", "", "64 bits"),
    ('"ok"', "[12, 14]", '[monte_carlo]\nsamples = 100000000\n[monte_carlo.parameters]\n'
     '"valve.hysteresis" = { dist = "uniform", low = 0.0, high = 0.05 }', "runs; at most")])
def test_study_files_are_bounded_and_names_stay_inside(package, tmp_path, name, bits, mc, words):
    f = _study(tmp_path, STUDY.format(name=name, bits=bits, mc=mc))
    t0 = time.perf_counter()
    p = subprocess.run([PY, "-m", "antenna_servo.studies", package, "--study", f, "--check"], cwd=tmp_path,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and one_error_line(p.stderr) and words in p.stderr, p.stderr
    assert time.perf_counter() - t0 < 60 and not (tmp_path / "results").exists()


# ---------------------------------------------------------------------- the fuzzer
def test_seeded_fuzzer_over_every_reader(tmp_path):
    """600 mutated inputs (`make fuzz` runs 20000); each ends in success or a documented one-line error."""
    cases = int(os.environ.get("FUZZ_CASES", "600"))
    campaign = fuzz_inputs.Campaign(tmp_path, ROOT / "build" / "fmus", seed=20261216)
    tally, failures = campaign.run(cases)
    summary = ", ".join(f"{k} {t['cases']}" for k, t in sorted(tally.items()))
    assert sum(t["cases"] for t in tally.values()) == cases
    assert all(t["cases"] > 0 for t in tally.values()), summary
    assert not failures, f"{len(failures)} of {cases} failed ({summary}); first: {failures[0]}"
    assert not (tmp_path / "PWNED").exists()


def test_a_study_leaves_the_temp_directory_as_it_found_it(ssp_file, tmp_path):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    f = _study(tmp_path, '[study]\nname = "tidy"\nparameter_set = "az"\nstop_time = 0.2\n'
                         '[grid]\n"dac.bits" = [0, 12]\n')     # bits = 0: a failed run
    env = dict(os.environ, TMPDIR=str(tmp), ANTENNA_SERVO_CACHE=str(tmp_path / "cache" / "a"))
    p = subprocess.run([PY, "-m", "antenna_servo.studies", ssp_file, "--study", f, "--out", tmp_path / "out",
                        "--workers", "1", "--no-plot"], cwd=ROOT, env=env, capture_output=True,
                       text=True, timeout=300)
    assert p.returncode == 1 and "1 ok, 1 failed" in p.stdout, p.stderr
    assert list(tmp.iterdir()) == []
