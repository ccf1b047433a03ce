"""Hostile and careless input, second round (issue 20): outputs that cannot be redirected, text
that cannot forge lines, out-of-range numbers, bounded parsing, signals, and a verified cache."""
import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from fmus_for_tests.fixtures import ROOT, nan_source_fmu, package, source_package, ssp_file  # noqa: F401

PY = sys.executable


def cli(*args, env=None, cwd=ROOT, timeout=300, module="antenna_servo.orchestrator"):
    p = subprocess.run([PY, "-m", module, *map(str, args)], cwd=cwd, capture_output=True,
                       text=True, env=env, timeout=timeout)
    return p.returncode, p.stdout, p.stderr


def one_error_line(stderr):
    lines = [line for line in stderr.strip().splitlines() if line.strip()]
    return len(lines) == 1 and lines[0].startswith("error: ") and "unexpected" not in lines[0]


# ---------------------------------------------------------------------- outputs (item 4)
def test_a_link_planted_at_the_partial_file_is_never_written_through(package, tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious\n")
    out = tmp_path / "out.csv"
    os.symlink(victim, tmp_path / "out.csv.partial")
    code, _, err = cli("run", package, "--stop-time", "0.1", "--quiet", "--csv", out)
    assert code == 14 and one_error_line(err) and "out.csv.partial" in err \
        and "not a regular file" in err, err
    assert victim.read_text() == "precious\n" and not out.exists()
    # a hard link left at the partial name (a killed run's file, as far as we can tell) is
    # removed, not truncated: the file it shares its content with keeps it
    os.unlink(tmp_path / "out.csv.partial")
    os.link(victim, tmp_path / "out.csv.partial")
    code, _, err = cli("run", package, "--stop-time", "0.1", "--quiet", "--csv", out)
    assert code == 0, err
    assert victim.read_text() == "precious\n" and out.read_text().startswith("time [s],")


@pytest.mark.parametrize("option,name", [("--csv", "o.csv"), ("--plot", "o.png"),
                                         ("--parquet", "o.parquet"), ("--mat", "o.mat"),
                                         ("--csv", "link.csv"), ("sidecar", "o.json")])
def test_an_output_that_is_not_a_regular_file_is_refused(package, tmp_path, option, name):
    node = tmp_path / name
    if name == "link.csv":
        (tmp_path / "elsewhere.csv").write_text("kept\n")
        os.symlink(tmp_path / "elsewhere.csv", node)
    else:
        os.mkfifo(node)       # a FIFO stands for /dev/null: a node a run must not replace
    args = ["--csv", tmp_path / "o.csv"] if option == "sidecar" else [option, node]
    code, _, err = cli("run", package, "--stop-time", "0.1", "--quiet", *args)
    assert code == 14 and one_error_line(err) and str(node) in err and "not a regular file" in err, err
    assert stat.S_ISLNK(os.lstat(node).st_mode) if name == "link.csv" else \
        stat.S_ISFIFO(os.lstat(node).st_mode)
    assert not (tmp_path / "o.csv.partial").exists()     # refused before the run
    if option == "sidecar":
        assert not (tmp_path / "o.csv").exists()


def test_a_device_given_as_csv_is_refused_and_left_a_device(package, tmp_path):
    dev = tmp_path / "null"
    try:
        os.mknod(dev, stat.S_IFCHR | 0o666, os.makedev(1, 3))
    except PermissionError:
        pytest.skip("mknod refused: not root (the FIFO case above covers non-root)")
    code, _, err = cli("run", package, "--stop-time", "0.1", "--quiet", "--csv", dev)
    assert code == 14 and one_error_line(err) and "not a regular file" in err, err
    assert stat.S_ISCHR(os.lstat(dev).st_mode)


@pytest.fixture
def small_disk(tmp_path):
    """A 64 KiB tmpfs (needs root and mount; skipped, saying why, where mounting is refused)."""
    disk = tmp_path / "disk"
    disk.mkdir()
    p = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(disk)],
                       capture_output=True, text=True)
    if p.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here: {p.stderr.strip() or p.returncode}")
    try:
        yield disk
    finally:
        subprocess.run(["umount", "-l", str(disk)], check=False)


def test_a_full_disk_is_exit_14_and_the_previous_file_is_kept(package, small_disk):
    out = small_disk / "out.csv"
    out.write_text("previous\n")
    (small_disk / "out.json").write_text("{}\n")
    # 3 s of rows at 1 ms: about 270 kB, four times the disk
    code, _, err = cli("run", package, "--stop-time", "3", "--output-interval", "0.001",
                       "--quiet", "--csv", out)
    assert code == 14 and one_error_line(err) and "No space left" in err and "out.csv" in err, err
    assert out.read_text() == "previous\n" and (small_disk / "out.json").read_text() == "{}\n"
    rows = (small_disk / "out.csv.partial").read_text().splitlines()
    assert rows[0].startswith("time [s],") and len(rows) > 10      # what fitted stays readable


def test_study_outputs_are_never_written_through_links(tmp_path):
    from antenna_servo.orchestrator.errors import OutputError
    from antenna_servo.studies.store import ResultStore
    victim = tmp_path / "victim.txt"
    victim.write_text("precious\n")
    for name in ("runs.csv", "study.json", "runs.parquet"):
        folder = tmp_path / name.replace(".", "_")
        folder.mkdir()
        os.symlink(victim, folder / name)
        store = ResultStore(folder, ["dac.bits"], ["p2p"], {"dac.bits": "int"})
        with pytest.raises(OutputError, match=f"{name}: not a regular file"):
            store.open()
    assert victim.read_text() == "precious\n"


# ---------------------------------------------------------------------- text (item 7)
def _renamed(name):
    """ssd_text arguments with the valve component called `name` (and no parameter set)."""
    from fmus_for_tests.ssp_text import BLOCKS, CONNECTIONS, CONNECTORS
    attr = name.replace("&", "&amp;").replace('"', "&quot;").replace("\n", "&#10;")
    swap = lambda b, new: new if b == "valve" else b       # noqa: E731
    return dict(blocks=[swap(b, attr) for b in BLOCKS],    # ssd_text writes component names raw
                connectors={swap(b, attr): c for b, c in CONNECTORS.items()},
                connections=[(swap(a, name), b, swap(c, name), d) for a, b, c, d in CONNECTIONS],
                sources={attr: "resources/valve.fmu"}, binding=None)


def test_names_with_control_characters_give_one_line_errors(tmp_path, package):
    from fmus_for_tests.ssp_text import CONNECTIONS, ssd_text, write_package
    forged = "flow\nerror: forged line\r\u202e\x9b2J"
    connections = [(a, b, c, forged if d == "flow" else d) for a, b, c, d in CONNECTIONS]
    pkg = write_package(tmp_path / "p", ROOT / "build" / "fmus", ssd=ssd_text(connections=connections))
    code, _, err = cli("check", pkg)
    assert code == 6 and one_error_line(err) and "forged" in err, err
    assert "flow\\nerror: forged line\\r\\u202e\\x9b2J" in err, err
    # an argument the user typed is shown escaped as well: no screen is cleared
    code, _, err = cli("plan", package, "--parameter", "dac.bi\x1b[2Jts=3")
    assert code == 6 and one_error_line(err) and "\\x1b[2J" in err and "\x1b" not in err, err


def test_a_csv_header_quotes_names_per_rfc_4180(tmp_path):
    import csv
    from fmus_for_tests.ssp_text import ssd_text, write_package
    name = 'va,l"ve\nB'
    pkg = write_package(tmp_path / "p", ROOT / "build" / "fmus", ssd=ssd_text(**_renamed(name)))
    out = tmp_path / "o.csv"
    code, _, err = cli("run", pkg, "--stop-time", "0.05", "--quiet", "--csv", out)
    assert code == 0, err
    with open(out, newline="") as f:
        rows = list(csv.reader(f))
    assert f"{name}.flow [in3/s]" in rows[0] and all(len(r) == len(rows[0]) for r in rows)
    assert len(rows) == 7          # the header and 6 rows: the newline did not split the header


def test_a_long_attribute_is_cut_in_the_error(tmp_path, package):
    from fmus_for_tests.ssp_text import CONNECTIONS, ssd_text, write_package
    long = "q" * 60_000           # below the attribute bound (a longer one is refused as such)
    connections = [(a, b, c, long if d == "flow" else d) for a, b, c, d in CONNECTIONS]
    pkg = write_package(tmp_path / "p", ROOT / "build" / "fmus", ssd=ssd_text(connections=connections))
    code, _, err = cli("check", pkg)
    assert code == 6 and one_error_line(err) and "characters cut" in err and len(err) < 2000, err[:300]
    code, _, err = cli("check", package, "--parameter", "dac." + "z" * 100_000 + "=1")   # 100 kB typed
    assert code == 6 and one_error_line(err) and "characters cut" in err and len(err) < 2000, err[:300]


def test_study_cells_never_become_formulas(tmp_path, package):
    from antenna_servo.studies.spec import StudyError, load_study
    from antenna_servo.studies.store import ResultStore, read_rows
    f = tmp_path / "s.toml"
    f.write_text('[study]\nstop_time = 0.1\n[grid]\n"dac.bits" = [10, 12]\n'
                 '[figures]\n"=HYPERLINK(1)" = { metric = "max", signal = "pressure" }\n')
    with pytest.raises(StudyError, match="may not start with"):
        load_study(f)
    store = ResultStore(tmp_path / "out", ["dac.bits"], ["p2p"], {"dac.bits": "int"})
    store.open()
    store.add({"run_key": "k", "run_index": 0, "sample": None, "dac.bits": -3, "p2p": -1.5,
               "status": "failed", "message": "=cmd|' /C calc'!A0", "wall_time": 1.0,
               "worker": "@host:1"})
    store.close()
    row = read_rows(tmp_path / "out")[0]
    assert row["message"] == "'=cmd|' /C calc'!A0" and row["worker"] == "'@host:1"
    assert row["dac.bits"] == "-3" and row["p2p"] == "-1.5"       # numbers stay numbers


# ---------------------------------------------------------------------- a misbehaving FMU
def test_an_fmu_message_with_escapes_is_printed_escaped(tmp_path, nan_source_fmu):
    pkg = source_package(tmp_path / "p", nan_source_fmu, mode=4)
    code, _, err = cli("run", pkg, "--stop-time", "1")
    lines = err.strip().splitlines()
    assert code == 0 and "\x1b" not in err and "\x07" not in err, err
    assert not any(line.startswith("error:") for line in lines), err
    assert any(line.startswith("warning: source: nan_source:\\nerror: forged\\x1b[2J") for line in lines), err


def test_a_hung_fmu_is_named_when_the_timeout_gives_up(tmp_path, nan_source_fmu):
    pkg = source_package(tmp_path / "p", nan_source_fmu, mode=3)
    out = tmp_path / "h.csv"
    code, _, err = cli("run", pkg, "--stop-time", "1", "--timeout", "1", "--csv", out, "--quiet",
                       timeout=120)
    assert code == 16 and one_error_line(err) and "(source in fmi2DoStep)" in err, err
    assert out.read_text().startswith("time [s],")       # the rows before the hang, renamed in


# ---------------------------------------------------------------------- smaller ones (item 8)
def test_integer_parameters_beyond_32_bits_are_refused(package):
    for value in ("4294967308", "-2147483649"):
        code, _, err = cli("plan", package, "--parameter", f"dac.bits={value}")
        assert code == 7 and one_error_line(err) and "dac.bits" in err and "range" in err, err


def test_sighup_stops_a_run_as_ctrl_c_does(package, tmp_path):
    import signal
    import time
    out = tmp_path / "h.csv"
    p = subprocess.Popen([PY, "-m", "antenna_servo.orchestrator", "run", package, "--stop-time", "100",
                          "--quiet", "--csv", out], cwd=ROOT, stderr=subprocess.PIPE, text=True)
    partial = tmp_path / "h.csv.partial"
    t0 = time.time()
    while not (partial.exists() and partial.read_text().count("\n") > 20) and time.time() - t0 < 120:
        time.sleep(0.2)
    p.send_signal(signal.SIGHUP)
    err = p.stderr.read()
    assert p.wait(60) == 130 and one_error_line(err) and "interrupted at t=" in err, err
    assert len(out.read_text().splitlines()) > 20


def test_duplicate_zip_entries_are_refused_by_name(tmp_path):
    import warnings
    import zipfile
    z = tmp_path / "dup.ssp"
    with warnings.catch_warnings(), zipfile.ZipFile(z, "w") as f:
        warnings.simplefilter("ignore")          # zipfile warns of the duplicate it writes
        f.writestr("SystemStructure.ssd", "<a/>")
        f.writestr("resources/az.ssv", "1")
        f.writestr("resources/az.ssv", "2")
    code, _, err = cli("check", z)
    assert code == 4 and one_error_line(err) and "'resources/az.ssv' appears more than once" in err, err


def test_a_run_of_a_billion_steps_is_refused_up_front_unless_timed(package, tmp_path):
    import time
    t0 = time.perf_counter()
    code, _, err = cli("run", package, "--stop-time", "1", "--quiet", "--csv", tmp_path / "x.csv",
                       "--parameter", "controller.sample_period=1e-9")
    assert code == 15 and one_error_line(err) and "1e+09 base steps" in err and "--timeout" in err, err
    assert time.perf_counter() - t0 < 60 and not (tmp_path / "x.csv").exists()


def test_huge_descriptions_are_refused_fast(tmp_path):
    import time
    from fmus_for_tests.ssp_text import CONNECTIONS, ssd_text, write_package
    fmus = ROOT / "build" / "fmus"
    dup = write_package(tmp_path / "dup", fmus,
                        ssd=ssd_text(connections=list(CONNECTIONS) + [CONNECTIONS[0]] * 10_000))
    big = write_package(tmp_path / "big", fmus, ssd=ssd_text(
        connections=CONNECTIONS[:3] + [("valve", "flow", "motor", "f" * 50_000_000)]))
    for pkg, code, words in ((dup, 7, "fed by two connections"), (big, 4, "50000000 characters long")):
        t0 = time.perf_counter()
        got, _, err = cli("check", pkg)
        took = time.perf_counter() - t0
        assert got == code and one_error_line(err) and words in err and len(err) < 2000, err[:300]
        assert took < 20, f"{pkg.name}: {took:.1f} s"      # 2.3 s and 1.3 s measured (37 s, 33 s before)


def test_inputs_that_are_not_regular_files_say_so(package, tmp_path):
    for args, code, words in ((["--input-file", "/dev/zero"], 3, "/dev/zero: not a regular file"),
                              (["--swap", f"valve={tmp_path}"], 3, "is a folder, not a file"),
                              (["--input", "position_command=csv:/dev/zero"], 3, "not a regular file")):
        got, _, err = cli("run", package, "--stop-time", "0.1", "--quiet", *args)
        assert got == code and one_error_line(err) and words in err, err


@pytest.mark.parametrize("content,code,words", [
    (bytes(range(256)) * 8, 4, "not a UTF-8 text file"),
    (b"time [s],pressure [psi]\n0,1\n1e300,2\n2e300,3\n", 4, "beyond"),
    (None, 3, "/dev/zero: not a regular file")], ids=["binary", "1e300", "dev-zero"])
def test_bad_traces_give_one_line(ssp_file, tmp_path, content, code, words):
    trace = "/dev/zero"
    if content is not None:
        trace = tmp_path / "t.csv"
        trace.write_bytes(content)
    got, _, err = cli("diagnose", ssp_file, trace, module="antenna_servo")
    assert got == code and one_error_line(err) and words in err, err


@pytest.mark.parametrize("text,words", [
    (b'[study]\nname = "\xff\xfe"\nstop_time = 1.0\n', "not a UTF-8 text file"),
    (b'[study]\nstop_time = 0.1\n[monte_carlo]\nsamples = 2\n[monte_carlo.parameters]\n'
     b'"valve.hysteresis" = { dist = "normal", mean = 0.0, std = 0.01, low = 1.0, high = 2.0 }\n',
     "of its mass inside [low, high]")])
def test_bad_study_files_give_one_line(package, tmp_path, text, words):
    f = tmp_path / "s.toml"
    f.write_bytes(text)
    got, _, err = cli(package, "--study", f, "--check", module="antenna_servo.studies")
    assert got == 2 and one_error_line(err) and words in err, err


# ---------------------------------------------------------------------- the archive cache (items 2, 3)
@pytest.fixture
def own_cache(tmp_path, monkeypatch):
    """The cache module pointed at a fresh folder of this user's, with no entries in use."""
    from antenna_servo.fmi import cache
    root = tmp_path / "cache"
    root.mkdir(mode=0o700)
    monkeypatch.setattr(cache, "_ROOT", root)
    monkeypatch.setattr(cache, "_CACHE", {})
    monkeypatch.setattr(cache, "_LOCKS", {})
    yield cache, root
    for f in cache._LOCKS.values():
        f.close()


def test_a_tampered_entry_is_extracted_again(own_cache):
    import time
    cache, root = own_cache
    valve = ROOT / "build" / "fmus" / "valve.fmu"
    folder = cache.extract_once(valve)
    script = folder / "resources" / "valve.py"
    original = script.read_bytes()
    script.write_bytes(original + b"\nraise SystemExit('planted')\n")     # edited in the cache
    (folder / "resources" / "extra.py").write_text("planted = True\n")   # and a file added
    again = cache.extract_once(valve)
    assert again == folder and script.read_bytes() == original
    assert not (folder / "resources" / "extra.py").exists()
    # the verification of an intact entry: the servo's package and its six FMUs
    ssp = ROOT / "build" / "antenna_servo.ssp"
    fmus = [cache.extract_once(f) for f in sorted((cache.extract_once(ssp) / "resources").glob("*.fmu"))]
    t0 = time.perf_counter()
    for f in [ssp] + sorted((cache.extract_once(ssp) / "resources").glob("*.fmu")):
        cache.extract_once(f)
    took = time.perf_counter() - t0
    assert len(fmus) == 6 and took < 1.0, f"verifying the package's entries took {took:.3f} s"


@pytest.mark.parametrize("how", ["mode", "owner"])
def test_a_cache_folder_another_user_can_write_is_refused(package, tmp_path, how):
    shared = tmp_path / "shared"
    shared.mkdir()
    if how == "mode":
        shared.chmod(0o777)
    else:
        try:
            os.chown(shared, 4242, 4242)
        except PermissionError:
            pytest.skip("chown refused: not root")
    env = dict(os.environ, ANTENNA_SERVO_CACHE=str(shared))
    code, _, err = cli("plan", package, env=env)
    assert code == 17 and one_error_line(err) and str(shared) in err and "refused" in err, err
    assert list(shared.iterdir()) == []          # nothing read from it or written to it


def test_trimming_touches_only_its_own_unused_entries(own_cache, monkeypatch):
    import time
    import zipfile
    cache, root = own_cache
    monkeypatch.setenv("ANTENNA_SERVO_CACHE_MAX_MB", "0.5")
    old = time.time() - 2 * cache._STALE_PARTIAL_S
    # the user's own files in an ordinary folder: whatever their names, they stay
    theirs = [root / "notes.partial", root / ("a" * 64), root / ".old.partial"]
    theirs[0].write_text("mine")
    theirs[1].mkdir()
    (theirs[1] / "big").write_bytes(b"x" * 400_000)
    theirs[2].mkdir()
    made = []
    for i in range(3):
        z = root.parent / f"a{i}.zip"
        with zipfile.ZipFile(z, "w", zipfile.ZIP_STORED) as f:
            f.writestr("blob", os.urandom(400_000))
        made.append(cache.extract_once(z))
    for p in theirs + made:
        os.utime(p, (old, old))
    # a live process (a System of another run) holds the first entry; this one ends its use of the others
    holder = subprocess.Popen([PY, "-c", "import fcntl, sys, time; f = open(sys.argv[1], 'rb'); "
                               "fcntl.flock(f, fcntl.LOCK_SH); print('held', flush=True); time.sleep(60)",
                               str(root / f"{made[0].name}.manifest")], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        for f in cache._LOCKS.values():
            f.close()
        cache._LOCKS.clear()
        cache._trim(root, keep=None)
    finally:
        holder.kill()
        holder.wait()
    assert all(p.exists() for p in theirs)              # not provably ours: untouched
    assert made[0].is_dir()                             # in use: kept
    assert not made[1].exists() and not (root / f"{made[1].name}.manifest").exists()


def test_an_unwritable_cache_leaves_no_folder_per_killed_run(package, tmp_path):
    import time
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    (tmp_path / "file").write_text("a file, not a folder")
    env = dict(os.environ, TMPDIR=str(tmp), ANTENNA_SERVO_CACHE=str(tmp_path / "file" / "cache"))
    for i in range(2):
        out = tmp_path / f"k{i}.csv"
        p = subprocess.Popen([PY, "-m", "antenna_servo.orchestrator", "run", package, "--stop-time", "100",
                              "--quiet", "--csv", out], cwd=ROOT, env=env,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        partial = tmp_path / f"k{i}.csv.partial"
        t0 = time.time()
        while not (partial.exists() and partial.read_text().count("\n") > 3) and time.time() - t0 < 120:
            time.sleep(0.2)
        p.kill()
        p.wait()
    # one cache of this user's in the temporary directory, reused: not a folder per run
    assert [e.name for e in tmp.iterdir()] == [f"antenna-servo-{os.geteuid()}"]
    assert stat.S_IMODE(os.stat(tmp / f"antenna-servo-{os.geteuid()}").st_mode) == 0o700


def test_sigterm_stops_a_study_resumably(ssp_file, tmp_path):
    import signal
    import time
    f = tmp_path / "s.toml"
    f.write_text('[study]\nname = "term"\nparameter_set = "az"\nstop_time = 30.0\n'
                 '[grid]\n"dac.bits" = [10, 11, 12, 13]\n')
    out = tmp_path / "out"
    p = subprocess.Popen([PY, "-m", "antenna_servo.studies", ssp_file, "--study", f, "--out", out,
                          "--workers", "1", "--no-plot"], cwd=ROOT, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    t0 = time.time()
    while not (out / "runs.csv").exists() and time.time() - t0 < 120:
        time.sleep(0.2)
    time.sleep(1.0)                     # the cluster is up and the first run under way
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130 and "run the same command again to resume" in err, err
    lines = (out / "runs.csv").read_text().splitlines()
    assert lines[0].startswith("run_key,") and len(lines) < 5    # stored rows kept, the rest pending
