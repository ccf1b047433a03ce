"""The servo's layer above the general master: the master imports none of it and knows no
encoder counts; the servo supplies them, its Fig. 9 plot (read back from the drawn artists:
break-away level, command over the encoder, the encoder as read in counts) and the limit-cycle
summary (against an independent peak-to-peak of the recorded rows)."""
import ast
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fmus_for_tests.fixtures import ROOT, package, ssp_file  # noqa: F401
from antenna_servo import orchestrator
from antenna_servo.orchestrator import errors
from antenna_servo.servo import encoder, figure, report, summary, system as servo_system

STEP = {"position_command": "step:3counts@0"}
COUNT = 2 * math.pi / 2 ** 20               # Hill 1988: 2^20 encoder counts per revolution [rad]


def _imports(path):
    tree = ast.parse(Path(path).read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            yield ("." * node.level) + (node.module or "")
        elif isinstance(node, ast.Import):
            yield from (a.name for a in node.names)


def test_the_master_imports_nothing_of_the_servo():
    master = ROOT / "antenna_servo" / "orchestrator"
    bad = [(p.name, m) for p in master.glob("*.py") for m in _imports(p)
           if "servo.servo" in m or m.startswith("..servo") or m == "antenna_servo.servo"]
    assert not bad
    code = ("import sys, antenna_servo.orchestrator.cli, antenna_servo.orchestrator.system; "
            "print([m for m in sys.modules if m.startswith('antenna_servo.servo')])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_counts_come_from_the_servo_layer_and_follow_the_encoder_resolution(ssp_file):
    with pytest.raises(errors.StimulusError, match="unknown unit 'counts'"):
        orchestrator.load(ssp_file).check_inputs(STEP)
    coarse = servo_system.load(ssp_file, parameters={"structure.counts_per_rev": 4096.0})
    coarse.check_inputs(STEP)                               # the servo defines them
    assert encoder.counts_per_rev(coarse) == 4096.0
    assert coarse.stimulus_units["counts"].factor == pytest.approx(2 * math.pi / 4096, rel=1e-15)


@pytest.fixture(scope="module")
def run(ssp_file):
    s = servo_system.load(ssp_file, parameter_set="az")
    return s, s.run(stop_time=3.0, inputs=STEP)


def test_fig9_marks_break_away_draws_the_command_over_the_encoder_and_the_counts(run):
    s, r = run
    assert report.breakaway_psi(s) == pytest.approx(53.48 * 12 / 1.528, rel=1e-12)   # Table 1
    fig = figure.draw(r, breakaway_psi=report.breakaway_psi(s), count_angle=encoder.count_angle(s))
    axes = fig.axes
    labels = [ax.get_ylabel().split("\n")[0] for ax in axes]
    assert labels == ["pressure", "axis rate", "valve current", "rate command", "encoder angle",
                      "encoder"]
    levels = sorted(line.get_ydata()[0] for line in axes[0].get_lines() if line.get_linestyle() == "--")
    assert levels == pytest.approx([-420.0, 420.0], abs=0.01)
    lines = {line.get_label(): line for line in axes[4].get_lines()}
    np.testing.assert_allclose(lines["position command"].get_ydata()[-1], 3 * 360 / 2 ** 20, rtol=1e-12)
    np.testing.assert_allclose(lines["encoder angle"].get_ydata(), np.degrees(r["encoder_angle"]))
    lines = {line.get_label(): line for line in axes[5].get_lines()}
    read = lines["encoder (as read)"]
    assert read.get_drawstyle() == "steps-post" and axes[5].get_ylabel().endswith("[count]")
    np.testing.assert_array_equal(read.get_ydata(), r["structure.encoder_counts"])
    assert set(np.unique(read.get_ydata())) <= set(range(-2, 8))     # whole counts, as read
    np.testing.assert_allclose(lines["position command"].get_ydata()[-1], 3.0, rtol=1e-9)
    # (b) is the bullgear rate (Fig. 9(b), docs/model.md), in deg/s
    np.testing.assert_allclose(axes[1].get_lines()[0].get_ydata(), np.degrees(r["motor.bullgear_rate"]))


def test_summary_lines_are_the_last_half_peak_to_peak(run):
    _, r = run
    text = "\n".join(summary.lines(r))
    half = r.time >= 1.5
    for label, col, f in (("pressure", "motor.pressure", 1.0),
                          ("axis rate", "motor.bullgear_rate", math.degrees(1.0)),
                          ("encoder rate", "structure.encoder_rate", math.degrees(1.0))):
        shown = float(text.split(f"{label:<16} peak-to-peak ")[1].split()[0])
        assert shown == pytest.approx(f * np.ptp(r[col][half]), rel=1e-5)


def test_the_generic_master_plots_and_summarizes_without_the_servo(ssp_file, tmp_path):
    from antenna_servo.orchestrator.cli import main
    import io
    out = io.StringIO()
    png = tmp_path / "g.png"
    code = main(["run", str(ssp_file), "--stop-time", "0.2", "--input", "position_command=step:1e-5",
                 "--plot", str(png), "--summary", "--quiet"], out=out, reports=[])
    assert code == 0 and png.read_bytes()[:4] == b"\x89PNG"
    assert "step chosen" in out.getvalue() and "limit cycle" not in out.getvalue()
