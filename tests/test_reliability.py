"""Hostile and careless input, second round (issue 20): outputs that cannot be redirected, text
that cannot forge lines, out-of-range numbers, bounded parsing, signals, and a verified cache."""
import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from fmus_for_tests.fixtures import ROOT, nan_source_fmu, package, ssp_file  # noqa: F401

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


def test_a_long_attribute_is_cut_in_the_error(tmp_path):
    from fmus_for_tests.ssp_text import CONNECTIONS, ssd_text, write_package
    long = "q" * 100_000
    connections = [(a, b, c, long if d == "flow" else d) for a, b, c, d in CONNECTIONS]
    pkg = write_package(tmp_path / "p", ROOT / "build" / "fmus", ssd=ssd_text(connections=connections))
    code, _, err = cli("check", pkg)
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
def _source_package(tmp_path, fmu, mode):
    from fmus_for_tests.ssp_text import CONNECTORS, ssd_text, write_package
    pkg = write_package(tmp_path / "p", ROOT / "build" / "fmus")
    (pkg / "resources" / "nan_source.fmu").write_bytes(fmu.read_bytes())
    text = ssd_text(blocks=("source", "valve"), connectors={"source": [("current", "output", None)],
                                                            "valve": CONNECTORS["valve"]},
                    connections=[("source", "current", "valve", "valve_current")], system_connectors=[],
                    sources={"source": "resources/nan_source.fmu"}, binding=None,
                    transformations={("source", "current", "valve", "valve_current"): (1.0, 0.0)},
                    inline_parameters={"source.mode": float(mode), "source.fail_time": 0.5})
    (pkg / "SystemStructure.ssd").write_text(text)
    return pkg


def test_an_fmu_message_with_escapes_is_printed_escaped(tmp_path, nan_source_fmu):
    pkg = _source_package(tmp_path, nan_source_fmu, mode=4)
    code, _, err = cli("run", pkg, "--stop-time", "1")
    lines = err.strip().splitlines()
    assert code == 0 and "\x1b" not in err and "\x07" not in err, err
    assert not any(line.startswith("error:") for line in lines), err
    assert any(line.startswith("warning: source: nan_source:\\nerror: forged\\x1b[2J") for line in lines), err


def test_a_hung_fmu_is_named_when_the_timeout_gives_up(tmp_path, nan_source_fmu):
    pkg = _source_package(tmp_path, nan_source_fmu, mode=3)
    out = tmp_path / "h.csv"
    code, _, err = cli("run", pkg, "--stop-time", "1", "--timeout", "1", "--csv", out, "--quiet",
                       timeout=120)
    assert code == 16 and one_error_line(err) and "(source in fmi2DoStep)" in err, err
    assert out.read_text().startswith("time [s],")       # the rows before the hang, renamed in
