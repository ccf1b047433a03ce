"""Controller through its FMU: own 50 ms clock, feedthrough at sample instants, PID and state-space forms."""
import math

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from antenna_servo.fmus.blocks import CONTROLLER_GAINS

COUNT = 2 * math.pi / 2 ** 20          # rad per encoder count
DEG_PER_COUNT = 360 / 2 ** 20


def test_output_feeds_through_at_a_sample_instant_and_is_held_between(load):
    ctl = load("controller", kp=2.0, ki=0.0)
    ctl.set("position_command", 10 * COUNT)
    ctl.set("encoder_counts", 4)
    # at t = 0 (a sample instant) the output reflects the inputs just set
    assert ctl.get("rate_command") == pytest.approx(2.0 * 6 * DEG_PER_COUNT, rel=1e-12)
    ctl.step(1e-3)
    held = ctl.get("rate_command")
    for k in range(1, 50):             # inside the sample interval: inputs are ignored
        ctl.set("encoder_counts", 4 + k)
        assert ctl.get("rate_command") == held
        ctl.step(1e-3)
    ctl.set("encoder_counts", 9)       # t = 50 ms: a new sample
    assert ctl.get("rate_command") == pytest.approx(2.0 * 1 * DEG_PER_COUNT, rel=1e-12)


def test_sampling_follows_the_block_clock_whatever_the_master_step(load):
    """Commands read at each 50 ms instant are the same at 1 ms, 5 ms and 50 ms master steps."""
    seqs = []
    for h in (1e-3, 5e-3, 50e-3):
        ctl = load("controller", instance=f"c{h}", kp=1.0, ki=0.5)
        ctl.set("position_command", 20 * COUNT)
        per = int(round(0.05 / h))
        seq = []
        for k in range(int(round(1.0 / h))):
            t = k * h
            ctl.set("encoder_counts", math.floor(40 * t + 1e-9))
            if k % per == 0:
                seq.append(ctl.get("rate_command"))
            ctl.time = t
            ctl.step(h)
        seqs.append(np.array(seq))
    assert len(set(seqs[0])) > 10
    assert np.array_equal(seqs[0], seqs[1]) and np.array_equal(seqs[0], seqs[2])


def test_pid_integral_and_rate_limit_anti_windup(load):
    kp, ki, T = 1.0, 0.5, 0.05
    ctl = load("controller", kp=kp, ki=ki)
    e_counts = 100
    ctl.set("position_command", e_counts * COUNT)
    ctl.set("encoder_counts", 0)
    e = e_counts * DEG_PER_COUNT
    outs = []
    for _ in range(10):
        outs.append(ctl.get("rate_command"))
        ctl.run(1e-3, 50)
    # u(n) = kp e + ki T e n
    assert np.allclose(outs, kp * e + ki * T * e * np.arange(10), rtol=1e-12)
    # a large error saturates at 0.25 deg/s and the integral does not wind up
    ctl2 = load("controller", instance="sat", kp=kp, ki=ki)
    ctl2.set("position_command", 0.01)          # 0.57 deg: far beyond the rate limit
    for _ in range(40):
        assert ctl2.get("rate_command") == pytest.approx(0.25)
        ctl2.run(1e-3, 50)
    # error reverses to -1 count: the output reverses at once (no stored windup)
    ctl2.set("encoder_counts", round(0.01 / COUNT) + 1)
    assert ctl2.get("rate_command") < 0


def test_state_space_mode_with_pid_matrices_reproduces_pid(load):
    """pid_state_space(kp, ki, kd) realizes the PID law: both modes give the same sequence."""
    from controller_law import pid_state_space
    kp, ki, kd = 1.0, 1.0, 0.1
    a, b, c, d = pid_state_space(kp, ki, kd, 0.05)
    matrices = {f"{n}[{i + 1},{j + 1}]": float(v) for n, m in zip("ABCD", (a, b, c, d))
                for (i, j), v in np.ndenumerate(m)}
    matrices.update({f"G[{i},1]": 0.0 for i in range(1, 7)}, **{"F[1,1]": 0.0, "F[2,1]": 0.0})
    seqs = []
    for mode in (0, 1):
        ctl = load("controller", instance=f"m{mode}", mode=mode, kp=kp, ki=ki, kd=kd, **matrices)
        rows = ctl.run(1e-3, 2000, {"encoder_counts": lambda t: round(30 * math.sin(3 * t)),
                                    "position_command": lambda t: 25 * COUNT * (t > 0.3)},
                       ["rate_command", "position_estimate"])
        seqs.append(np.array(rows))
    assert np.any(seqs[0][:, 0] != 0)
    assert np.allclose(seqs[0], seqs[1], rtol=1e-12, atol=1e-15)


def test_default_gains_are_the_bundled_design(fmu_paths):
    """The FMU's start values are the controller block's gains file (PID and LQG matrices)."""
    import json
    from pathlib import Path
    from fmpy import read_model_description
    gains = json.loads((Path(__file__).resolve().parents[1] / "antenna_servo" / "fmus" /
                        CONTROLLER_GAINS).read_text())
    start = {v.name: v.start for v in read_model_description(str(fmu_paths["controller"])).modelVariables}
    assert float(start["kp"]) == gains["pid"]["kp"] and float(start["ki"]) == gains["pid"]["ki"]
    for name in "ABCDGF":
        for i, row in enumerate(gains["state_space"][name], start=1):
            for j, v in enumerate(row, start=1):
                assert float(start[f"{name}[{i},{j}]"]) == pytest.approx(v, rel=1e-15, abs=1e-300)


def test_state_space_matrices_are_parameters(load):
    """A pure gain law U = 2 Y through D only: checks the A, B, C, D wiring and input order."""
    params = {f"{m}[{i},{j}]": 0.0 for m, (r, c) in
              {"A": (6, 6), "B": (6, 3), "C": (2, 6), "D": (2, 3)}.items()
              for i in range(1, r + 1) for j in range(1, c + 1)}
    params.update({"D[1,3]": 2.0, "D[2,1]": 1.0, "mode": 1})
    ctl = load("controller", **params)
    ctl.set("position_command", math.radians(0.01))
    ctl.set("encoder_counts", 7)
    assert ctl.get("rate_command") == pytest.approx(0.02, rel=1e-12)     # 2 * R(n), deg/s
    assert ctl.get("position_estimate") == pytest.approx(7 * COUNT, rel=1e-12)


def test_do_step_from_a_wrong_time_is_refused(load):
    ctl = load("controller")
    ctl.step(1e-3)
    with pytest.raises(FMICallException):
        ctl.fmu.doStep(currentCommunicationPoint=0.5, communicationStepSize=1e-3)
    assert any("not the block's current time" in m for _, m in ctl.log)


def _lqg_params():
    """The designed LQG law as FMU parameters, and its Phi, Gamma, H, K, L, N."""
    import json
    from pathlib import Path
    gains = json.loads((Path(__file__).resolve().parents[1] / "antenna_servo" / "fmus" /
                        CONTROLLER_GAINS).read_text())["state_space"]
    params = {"mode": 1}
    for name in ("A", "B", "C", "D", "G", "F"):
        for i, row in enumerate(gains[name], start=1):
            for j, v in enumerate(row, start=1):
                params[f"{name}[{i},{j}]"] = v
    return params, {k: np.array(gains[k], dtype=float) for k in ("Phi", "Gamma", "H", "K", "L")}, \
        float(gains["N"])


def test_state_space_form_with_rate_limit_feedback_equals_the_papers_estimator(load):
    """Eqs. (1)-(2) run directly -- E(n+1) = [I-LH](Phi E + Gamma U_applied) + L Y(n+1) + M R(n),
    U = clamp(-K E + N R) -- against the FMU's A, B, C, D, G, F form, through a large command
    step that holds U at the rate limit for seconds."""
    params, m, n_gain = _lqg_params()
    ctl = load("controller", **params)
    phi, gam, h, k, l = m["Phi"], m["Gamma"], m["H"], m["K"], m["L"]
    e = np.zeros((3, 1))
    i_lh = np.eye(3) - l @ h
    em = np.array([[-1.0], [0.0], [0.0]])          # eq. (1b)'s -R(n), the design's convention
    r_prev, u_prev = 0.0, 0.0
    y_deg = 0.0
    saturated = 0
    for n in range(200):                            # 10 s of samples
        r = 2.0 if n >= 1 else 0.0                  # deg: far beyond what 0.25 deg/s covers in a sample
        y_deg += 0.05 * u_prev                      # an ideal rate loop moves the axis
        counts = round(y_deg / DEG_PER_COUNT)
        y = counts * DEG_PER_COUNT
        e = i_lh @ (phi @ e + gam * u_prev) + l * y + em * r_prev     # E(-1) = 0, U(-1) = 0
        u = float(np.clip(-k @ e + n_gain * r, -0.25, 0.25)[0, 0])
        ctl.set("encoder_counts", counts)
        ctl.set("position_command", math.radians(r))
        assert ctl.get("rate_command") == pytest.approx(u, abs=1e-12), n
        assert ctl.get("position_estimate") == pytest.approx(math.radians((h @ e).item()), abs=1e-14)
        saturated += abs(u) == 0.25
        ctl.run(1e-3, 50)
        r_prev, u_prev = r, u
    assert saturated > 40                          # the clamp was active for > 2 s
