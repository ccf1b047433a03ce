"""Hostile and careless input, second round (issue 20): outputs that cannot be redirected, text
that cannot forge lines, out-of-range numbers, bounded parsing, signals, and a verified cache."""
import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from fmus_for_tests.fixtures import ROOT, package, ssp_file  # noqa: F401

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
