"""Study files: parsing, validation messages, run expansion and keys (no cluster)."""
import json
import subprocess
import sys
from pathlib import Path

import pytest

from antenna_servo.studies import StudyError, check_against_system, load_study, main
from antenna_servo.studies.spec import draw, run_key

ROOT = Path(__file__).resolve().parents[1]
SSP = ROOT / "build" / "antenna_servo.ssp"
EXAMPLES = ROOT / "antenna_servo" / "studies" / "examples"

BASE = """
[study]
stop_time = 2.0
parameter_set = "az"
[stimulus]
position_command = "step:3counts@0"
"""


def write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def error_of(path):
    with pytest.raises(StudyError) as ei:
        load_study(path)
    msg = str(ei.value)
    assert "\n" not in msg
    assert str(path) in msg
    return msg


def test_grid_is_the_cartesian_product_in_file_order(tmp_path):
    s = load_study(write(tmp_path, BASE + """
[grid]
"motor.coulomb_friction" = [30.0, 40.0]
"dac.bits" = { start = 10, stop = 14, num = 3 }
"""))
    runs = s.runs()
    assert [r.values for r in runs] == [
        {"motor.coulomb_friction": a, "dac.bits": b} for a in (30.0, 40.0) for b in (10, 12, 14)]
    assert all(isinstance(r.values["dac.bits"], int) for r in runs)     # an Integer parameter
    assert len({r.key for r in runs}) == 6
    assert [r.index for r in runs] == list(range(6))


def test_zipped_axis_moves_parameters_together(tmp_path):
    s = load_study(write(tmp_path, BASE + """
[grid.friction]
"motor.coulomb_friction" = [20.0, 40.0]
"motor.static_friction" = [25.0, 50.0]
[grid]
"valve.hysteresis" = [0.0, 0.1]
"""))
    vals = [r.values for r in s.runs()]
    assert len(vals) == 4
    assert {(v["motor.coulomb_friction"], v["motor.static_friction"]) for v in vals} == \
        {(20.0, 25.0), (40.0, 50.0)}


def test_run_keys_are_stable_and_depend_on_the_experiment(tmp_path):
    text = BASE + '[grid]\n"valve.hysteresis" = [0.0, 0.1]\n'
    a = load_study(write(tmp_path, text, "a.toml")).runs()
    b = load_study(write(tmp_path, text.replace("[grid]", '[grid]\n"dac.bits" = [12]'), "b.toml"))
    c = load_study(write(tmp_path, text.replace("stop_time = 2.0", "stop_time = 3.0"), "c.toml"))
    assert [r.key for r in a] == [r.key for r in load_study(tmp_path / "a.toml").runs()]
    assert a[0].key != b.runs()[0].key                  # another parameter value set
    assert a[0].key != c.runs()[0].key                  # another stop time
    assert a[0].key == run_key(load_study(tmp_path / "a.toml").experiment(), {"valve.hysteresis": 0.0})


def test_monte_carlo_samples_do_not_depend_on_the_sample_count(tmp_path):
    text = BASE + """
[monte_carlo]
samples = {n}
seed = 7
[monte_carlo.parameters]
"motor.coulomb_friction" = {{ dist = "normal", mean = 44.57, std = 2.0, low = 40.0, high = 48.0 }}
"valve.hysteresis" = {{ dist = "uniform", low = 0.0, high = 0.05 }}
"dac.bits" = {{ dist = "choice", values = [10, 12] }}
"""
    few = load_study(write(tmp_path, text.format(n=3), "few.toml")).runs()
    many = load_study(write(tmp_path, text.format(n=8), "many.toml")).runs()
    assert [r.values for r in few] == [r.values for r in many[:3]]
    assert [r.key for r in few] == [r.key for r in many[:3]]
    for r in many:
        assert 40.0 <= r.values["motor.coulomb_friction"] <= 48.0
        assert 0.0 <= r.values["valve.hysteresis"] <= 0.05
        assert r.values["dac.bits"] in (10, 12)
        assert isinstance(r.values["dac.bits"], int)


@pytest.mark.parametrize("text,key,what", [
    ("[grid]\n\"valve.hysteresis\" = [0.0]\n", "study.stop_time", "missing"),
    (BASE + "[grid]\nhysteresis = [0.0]\n", "grid", "<component>.<variable>"),
    (BASE + "[grid]\n\"valve.hysteresis\" = []\n", "grid.valve.hysteresis", "empty"),
    (BASE + "[grid]\n\"valve.hysteresis\" = [0.0, 0.0]\n", "grid.valve.hysteresis", "repeated"),
    (BASE + "[grid]\n\"valve.hysteresis\" = {start = 0, stop = 1}\n", "grid.valve.hysteresis", "num"),
    (BASE, "nothing to vary", "[grid]"),
    (BASE + "[monte_carlo]\nsamples = 0\n", "monte_carlo.samples", ">= 1"),
    (BASE + "[monte_carlo]\nsamples = 3\n[monte_carlo.parameters]\n\"valve.hysteresis\" = "
     "{ dist = \"gauss\", mean = 0 }\n", "monte_carlo.parameters.valve.hysteresis.dist", "normal"),
    (BASE + "[monte_carlo]\nsamples = 3\n[monte_carlo.parameters]\n\"valve.hysteresis\" = "
     "{ dist = \"uniform\", low = 1, high = 0 }\n", "monte_carlo.parameters.valve.hysteresis", "below"),
    (BASE + "[grid]\n\"valve.hysteresis\" = [0.0]\n[figures]\np = { metric = \"p2p\", signal = "
     "\"pressure\" }\n", "figures.p.metric", "peak_to_peak"),
    (BASE + "[grid]\n\"valve.hysteresis\" = [0.0]\n[figures]\np = { signal = \"pressure\" }\n",
     "figures.p", "metric"),
    (BASE + "[grid]\n\"valve.hysteresis\" = [0.0]\n[plot]\nx = \"dac.bits\"\n", "plot.x",
     "not a varied parameter"),
    (BASE + "[grid]\n\"valve.hysteresis\" = [0.0]\n[extra]\n", "top level", "unknown key 'extra'"),
    (BASE.replace("stop_time = 2.0", "stop_time = -1") + "[grid]\n\"valve.hysteresis\" = [0.0]\n",
     "study.stop_time", "> 0"),
    (BASE + "[grid.friction]\n\"motor.coulomb_friction\" = [1.0, 2.0]\n\"motor.static_friction\" = "
     "[3.0]\n", "grid.friction.motor.static_friction", "move together"),
])
def test_bad_study_files_name_file_key_and_problem(tmp_path, text, key, what):
    msg = error_of(write(tmp_path, text))
    assert key in msg and what in msg, msg


def test_unparsable_and_unknown_files(tmp_path):
    assert "not valid TOML" in error_of(write(tmp_path, "[study\n"))
    assert "not valid JSON" in error_of(write(tmp_path, "{", "s.json"))
    assert "unknown study file type" in error_of(write(tmp_path, "x", "s.ini"))
    assert "file not found" in error_of(tmp_path / "missing.toml")


def test_json_and_yaml_read_like_toml(tmp_path):
    doc = {"study": {"stop_time": 2.0, "parameter_set": "az"},
           "stimulus": {"position_command": "step:3counts@0"},
           "grid": {"valve.hysteresis": [0.0, 0.05]}}
    j = load_study(write(tmp_path, json.dumps(doc), "s.json"))
    import yaml
    y = load_study(write(tmp_path, yaml.safe_dump(doc), "s.yaml"))
    t = load_study(write(tmp_path, BASE + '[grid]\n"valve.hysteresis" = [0.0, 0.05]\n'))
    assert [r.key for r in j.runs()] == [r.key for r in y.runs()] == [r.key for r in t.runs()]


@pytest.mark.parametrize("extra,key,what", [
    ('[grid]\n"motor.no_such" = [1.0]\n', "grid.motor.no_such", "no variable 'no_such'"),
    ('[grid]\n"nomotor.x" = [1.0]\n', "grid.nomotor.x", "no component 'nomotor'"),
    ('[grid]\n"dac.bits" = [12.5]\n', "grid.dac.bits", "Integer"),
    ('[grid]\n"valve.hysteresis" = [0.0]\n[figures]\nq = { metric = "max", signal = "nothing" }\n',
     "figures.q.signal", "no recorded signal 'nothing'"),
])
def test_study_checked_against_the_system(tmp_path, extra, key, what):
    study = load_study(write(tmp_path, BASE + extra))
    with pytest.raises(StudyError) as ei:
        check_against_system(study, SSP)
    msg = str(ei.value)
    assert key in msg and what in msg and "\n" not in msg, msg


def test_examples_are_valid_and_checked(capsys):
    for name in ("grid", "sensitivity", "montecarlo"):
        assert main([str(SSP), "--study", str(EXAMPLES / f"{name}.toml"), "--check"]) == 0
    out = capsys.readouterr().out
    assert "54 runs of 40 s" in out          # the sensitivity study: friction x bits x hyst x deadband


def test_command_line_bad_study_is_one_line_and_nonzero(tmp_path):
    bad = write(tmp_path, BASE + '[grid]\n"valve.hysteresis" = "lots"\n')
    p = subprocess.run([sys.executable, "-m", "antenna_servo.studies", str(SSP), "--study", str(bad)],
                       cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and str(bad) in lines[0] and "grid.valve.hysteresis" in lines[0], p.stderr


def test_draw_is_deterministic():
    import numpy as np
    d = {"dist": "lognormal", "median": 2.0, "sigma": 0.1}
    assert draw(np.random.default_rng([1, 2]), d) == draw(np.random.default_rng([1, 2]), d)
