"""`antenna-servo linearize`: the rate loop's and the position loop's frequency responses from
the coupled FMUs, their margins, crossover and bandwidth, beside the analytic linear model.

Rate loop (Hill 1988, Fig. 1; the appendix's loop): the four continuous FMUs (amplifier, valve,
motor, structure; friction 0) coupled by the Gauss-Seidel step at communication step h, broken
at the amplifier's motor-rate (tachometer) input.  Their state save/restore gives the one-step
maps X(k+1) = Phi X + g_rc V_RC + g_tach u (validation.linearize_fmus.RateLoopFmus.linear_maps),
so the loop gain is L(w) = -C_w (zI - Phi)^-1 g_tach at z = exp(j w h) (the loop has one path
through the tachometer, so breaking it there gives the same loop gain as breaking it at the
summing junction, as validation.linear_model.open_loop does), and the closed rate loop
V_RC -> axis rate is C_axis (zI - Phi - g_tach C_w)^-1 g_rc, times the DAC's 19.48 V per deg/s.

Position loop: the 50 ms controller around the closed rate loop.  The sampled plant (rate command
held over T -> encoder angle) is the coupled FMUs' map raised to T/h steps; the controller is
its block's linear law (the case's A, B, C, D in deg and deg/s, validation.position_loop's form,
which the controller FMU reproduces: tests/test_controller.py), without quantization or rate
limit.  Broken at the encoder: L(w) = -K_Y(z) P(z) at z = exp(j w T), w below pi/T.

Margins (validation.margins.loop_margins, the grid refined across every pole): the worst gain
margin over all phase crossovers [dB] and where it is [rad/s], the gain margin at the first phase
crossover (the classical figure), phase margin [deg] at the last gain crossover [rad/s], -3 dB bandwidth
[rad/s] of the closed loop, its peak relative to DC.  The co-simulation's responses differ from
the continuous model's by the coupling's zero-order holds (of order w h): `--step` sets h.

Command line: antenna-servo linearize [--parameter-set az|el|az_appendix] [--step S]
[--damping ZETA] [--plot BODE.png] [--csv TABLE.csv] [--table TABLE.md]; exit codes 0 ok, 2 usage, 3 FMUs missing.
The time-domain counterpart: `antenna-servo run ... --input position_command=chirp:...`
(orchestrator/stimuli.py).
"""
import argparse
import csv
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from antenna_servo.validation.margins import Response, continuous_modes, loop_margins, refined_grid

SETS = ("az", "el", "az_appendix")
RATE_W = (0.05, 2000.0)         # rad/s (linear_model.margins' grid)
SAMPLE_PERIOD = 0.05            # s, the controller's (Hill 1988: 50 ms)
DEFAULT_STEP = 1e-4             # s
OUTPUTS = (("motor", "motor_rate"), ("motor", "bullgear_rate"), ("structure", "encoder_angle"))
QUANTITIES = (("gain_margin_db", "gain margin (worst phase crossover)", "dB"),
              ("phase_crossover", "its phase crossover", "rad/s"),
              ("gain_margin_first_db", "gain margin at the first phase crossover (classical)", "dB"),
              ("phase_crossover_first", "the first phase crossover", "rad/s"),
              ("phase_margin", "phase margin (worst gain crossover)", "deg"),
              ("crossover", "last gain crossover", "rad/s"),
              ("bandwidth_first", "closed-loop bandwidth (first -3 dB)", "rad/s"),
              ("bandwidth", "last -3 dB crossing", "rad/s"),
              ("closed_loop_peak", "closed-loop peak / DC", "1"))


@dataclass
class Loop:
    """One loop's responses on a grid: L the loop gain, cl the closed loop, and the margins."""
    name: str
    w: np.ndarray                   # rad/s
    L: np.ndarray
    cl: np.ndarray
    margins: dict
    analytic: dict = field(default_factory=dict)    # the same keys for the analytic model


class CoupledRateLoop:
    """The rate loop as the coupled FMUs give it at step h [s] (module docstring)."""

    def __init__(self, parameter_set="az", h=DEFAULT_STEP, damping=None):
        from antenna_servo.validation import cases, damping as dmp
        from antenna_servo.validation.linearize_fmus import RateLoopFmus
        overrides = dict(cases.NO_FRICTION)
        if damping is not None:                     # structure.modal_damping = base_damping
            overrides["structure"] = dmp.structure_overrides(damping)
        self.case = cases.limit_cycle_case(1.0, axis=parameter_set, overrides=overrides)
        self.h = h
        fmus = RateLoopFmus(self.case)
        try:
            self.phi_open, g_rc, g_tach, c = fmus.linear_maps(h, OUTPUTS)
        finally:
            fmus.close()
        self.g_rc, self.g_tach = g_rc[:, None], g_tach[:, None]
        self.c_w, self.c_axis, self.c_enc = (c[i:i + 1] for i in range(3))      # rad/s, rad/s, rad
        self.phi = self.phi_open + self.g_tach @ self.c_w
        self.dac_scale = self.case.dac["scale"]                                  # V per deg/s
        self._open = Response(self.phi_open, self.g_tach, self.c_w)
        self._closed = Response(self.phi, self.g_rc, self.c_axis)

    def loop_gain(self, w):
        """L(w) of the rate loop broken at the tachometer (negative feedback)."""
        return -self._open(np.exp(1j * np.asarray(w) * self.h))

    def closed(self, w):
        """Axis rate [deg/s] per deg/s of rate command."""
        return self._closed(np.exp(1j * np.asarray(w) * self.h)) * self.dac_scale * math.degrees(1.0)

    def sampled_plant(self, period=SAMPLE_PERIOD):
        """(Phi, Gamma, Cy) of validation.position_loop.plant's form: the rate command [deg/s]
        held over `period` -> encoder angle [deg], from the coupled step maps."""
        m = round(period / self.h)
        n = self.phi.shape[0]
        aug = np.zeros((n + 1, n + 1))
        aug[:n, :n], aug[:n, n:] = self.phi, self.g_rc * self.dac_scale
        aug[n, n] = 1.0
        p = np.linalg.matrix_power(aug, m)
        return p[:n, :n], p[:n, n:], math.degrees(1.0) * self.c_enc


def rate_loop(coupled, spec, points=8000):
    """Loop 'rate': the coupled FMUs' rate loop and the analytic one (linear_model)."""
    from antenna_servo.validation import linear_model as lm
    a_ol, b_ol, c_ol = lm.open_loop(spec)
    a, b, c, _ = lm.rate_loop(spec)
    open_a, closed_a = Response(a_ol, b_ol, c_ol), Response(a, b, c[1:2])   # = lm.freq_response
    L_a = lambda w: open_a(1j * np.asarray(w))                                        # noqa: E731
    cl_a = lambda w: closed_a(1j * np.asarray(w)) * spec["dac_scale"]                # noqa: E731
    modes = coupled._open.modes(coupled.h) + coupled._closed.modes(coupled.h)
    modes_a = continuous_modes(a_ol) + continuous_modes(a)
    w = refined_grid(*RATE_W, 1500, modes + modes_a)             # the plot shows the needles too
    loop = Loop("rate", w, coupled.loop_gain(w), coupled.closed(w),
                loop_margins(coupled.loop_gain, coupled.closed, *RATE_W, points, modes))
    loop.analytic = {"L": L_a(w), "cl": cl_a(w),
                     "margins": loop_margins(L_a, cl_a, *RATE_W, points, modes_a)}
    return loop


def position_loop(coupled, spec, points=4000):
    """Loop 'position': the 50 ms controller around the coupled FMUs' rate loop, and around the
    analytic rate loop (validation.position_loop.plant)."""
    from antenna_servo.validation import position_loop as pl
    band = pl.BAND
    L, cl, modes = pl.loop_responses(coupled.sampled_plant(), coupled.case.controller)
    La, cla, modes_a = pl.loop_responses(pl.plant(spec), coupled.case.controller)
    w = refined_grid(*band, 1500, modes + modes_a)               # the plot shows the needles too
    loop = Loop("position", w, L(w), cl(w), loop_margins(L, cl, *band, points, modes))
    loop.analytic = {"L": La(w), "cl": cla(w), "margins": loop_margins(La, cla, *band, points, modes_a)}
    return loop


def measure(parameter_set="az", h=DEFAULT_STEP, points=8000, damping=None):
    """[rate Loop, position Loop] of `parameter_set` from the coupled FMUs at step h [s];
    damping: the structure's modal and base damping ratio [1] (None: the parameter set's, 0),
    set alike in the FMUs and in the analytic model."""
    from antenna_servo.validation import damping as dmp, linear_model as lm
    coupled = CoupledRateLoop(parameter_set, h, damping)
    spec = lm.SPECS[parameter_set] if damping is None else dmp.damped(lm.SPECS[parameter_set], damping)
    return [rate_loop(coupled, spec, points), position_loop(coupled, spec, points)]


#: the table lists the phase crossovers with a gain margin up to this [dB] (the narrow
#: structural notches cross the real axis far inside the unit circle, 50 dB and more)
MARGIN_SHOWN_DB = 20.0


def phase_crossings(loop):
    """[(analytic phase crossover [rad/s], its gain margin [dB], the coupled FMUs' nearest
    crossover, its gain margin)] of a loop, lowest frequency first."""
    m, a = loop.margins, loop.analytic["margins"]
    out = []
    for wa, ga in zip(a["phase_crossovers"], a["gain_margins_db"]):
        if not m["phase_crossovers"]:
            out.append((wa, ga, math.nan, math.nan))
            continue
        k = int(np.argmin([abs(x - wa) for x in m["phase_crossovers"]]))
        out.append((wa, ga, m["phase_crossovers"][k], m["gain_margins_db"][k]))
    return out


def table_rows(loops):
    """[(loop, quantity, unit, coupled FMUs, analytic)] of every loop's margins, and the gain
    margin at each phase crossover where it is at most MARGIN_SHOWN_DB (lightly damped
    structural modes give narrow ones)."""
    rows = []
    for lp in loops:
        rows += [(lp.name, label, unit, lp.margins[key], lp.analytic["margins"][key])
                 for key, label, unit in QUANTITIES]
        shown = [c for c in phase_crossings(lp) if min(c[1], c[3]) <= MARGIN_SHOWN_DB]
        for k, (wa, ga, wm, gm) in enumerate(shown, 1):
            rows += [(lp.name, f"phase crossover {k}", "rad/s", wm, wa),
                     (lp.name, f"gain margin at phase crossover {k}", "dB", gm, ga)]
    return rows


def markdown(loops, parameter_set, h, damping=None):
    zeta = "" if damping is None else f", structural damping ratio {damping:g}"
    lines = [f"Loop margins, parameter set {parameter_set}{zeta}, coupled FMUs at h = {h * 1e3:g} ms "
             "against the analytic linear model", "",
             "| loop | quantity | unit | coupled FMUs | analytic | difference |", "|---|---|---|---|---|---|"]
    for loop, label, unit, a, b in table_rows(loops):
        lines.append(f"| {loop} | {label} | {unit} | {a:.4g} | {b:.4g} | {a - b:+.3g} |")
    return "\n".join(lines)


def write_csv(loops, path):
    with open(path, "w", newline="", encoding="utf-8") as f:
        out = csv.writer(f)
        out.writerow(["loop", "quantity", "unit", "coupled_fmus", "analytic"])
        for row in table_rows(loops):
            out.writerow([*row[:3], repr(float(row[3])), repr(float(row[4]))])


def bode(loops, path, title):
    """A Bode PNG: |L| [dB] and phase [deg] of each loop, coupled FMUs against the analytic model,
    with the gain crossover and the phase crossover marked."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from antenna_servo.orchestrator.plot import save
    fig, axes = plt.subplots(2, len(loops), figsize=(5.5 * len(loops), 6.5), sharex="col")
    for j, lp in enumerate(loops):
        mag, ph = axes[0][j], axes[1][j]
        for L, style, label in ((lp.L, "-", "coupled FMUs"), (lp.analytic["L"], "--", "analytic")):
            mag.semilogx(lp.w, 20 * np.log10(np.abs(L)), style, lw=0.9, label=label)
            ph.semilogx(lp.w, np.degrees(np.unwrap(np.angle(L))), style, lw=0.9, label=label)
        m = lp.margins
        for ax in (mag, ph):
            ax.axvline(m["crossover"], color="tab:green", lw=0.6, ls=":")
            if math.isfinite(m["phase_crossover"]):
                ax.axvline(m["phase_crossover"], color="tab:red", lw=0.6, ls=":")
            ax.grid(True, which="both", lw=0.3)
        mag.axhline(0.0, color="k", lw=0.5)
        mag.set_title(f"{lp.name} loop: GM {m['gain_margin_first_db']:.2f} dB at the first phase "
                      f"crossover {m['phase_crossover_first']:.4g} rad/s,\nworst {m['gain_margin_db']:.2f} dB "
                      f"at {m['phase_crossover']:.4g} rad/s; PM {m['phase_margin']:.1f} deg at "
                      f"{m['crossover']:.4g} rad/s", fontsize=8)
        ph.axhline(-180.0, color="k", lw=0.5)
        mag.set_ylabel("|L| [dB]")
        ph.set_ylabel("phase of L [deg]")
        ph.set_xlabel("frequency [rad/s]")
        mag.legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return save(fig, path)


def main(argv=None, prog="python -m antenna_servo.validation.linearize", out=None):
    out = out or sys.stdout
    ap = argparse.ArgumentParser(prog=prog, description="Rate-loop and position-loop frequency "
                                 "responses and margins from the coupled FMUs (Hill 1988), beside "
                                 "the analytic linear model.",
                                 epilog="exit codes: 0 ok, 2 usage, 3 FMUs missing")
    ap.add_argument("--parameter-set", choices=SETS, default="az", help="axis parameter set (default az)")
    ap.add_argument("--step", type=float, default=DEFAULT_STEP, metavar="S",
                    help=f"communication step h of the coupled FMUs in s (default {DEFAULT_STEP:g}); "
                         "it must divide the controller's 50 ms")
    ap.add_argument("--damping", type=float, metavar="ZETA",
                    help="damping ratio of the structure's flexible and pedestal/alidade modes "
                         "(structure.modal_damping and base_damping; default the set's, 0), in "
                         "the FMUs and the analytic model alike")
    ap.add_argument("--plot", metavar="PNG", help="write the Bode plot")
    ap.add_argument("--csv", metavar="FILE", help="write the margins table as CSV")
    ap.add_argument("--table", metavar="FILE", help="write the margins table as markdown")
    args = ap.parse_args(argv)
    h = args.step
    if not (h > 0 and math.isfinite(h)) or h > 1e-3 or abs(SAMPLE_PERIOD / h - round(SAMPLE_PERIOD / h)) > 1e-6:
        print(f"error: --step {h:g}: must be positive, at most 1 ms and divide 50 ms", file=sys.stderr)
        return 2
    if args.damping is not None and not 0.0 <= args.damping < 1.0:
        print(f"error: --damping {args.damping:g}: must be a damping ratio in [0, 1)", file=sys.stderr)
        return 2
    if args.plot and not args.plot.lower().endswith(".png"):
        print(f"error: --plot {args.plot}: must end in .png", file=sys.stderr)
        return 2
    from antenna_servo.validation import physics
    missing = [b for b in ("amplifier", "valve", "motor", "structure")
               if not (physics.BUILD_FMUS / f"{b}.fmu").is_file()]
    if missing:
        print(f"error: {physics.BUILD_FMUS}: FMUs {', '.join(missing)} not found (build them: "
              "antenna-servo build-fmus)", file=sys.stderr)
        return 3
    loops = measure(args.parameter_set, h, damping=args.damping)
    text = markdown(loops, args.parameter_set, h, args.damping)
    print(text, file=out)
    for path, write in ((args.table, lambda p: Path(p).write_text(text + "\n", encoding="utf-8")),
                        (args.csv, lambda p: write_csv(loops, p)),
                        (args.plot, lambda p: bode(loops, p, f"70-m antenna servo, {args.parameter_set}: "
                                                  f"loop gains from the coupled FMUs (h = {h * 1e3:g} ms)"))):
        if path:
            Path(path).parent.mkdir(parents=True, exist_ok=True)
            write(path)
            print(f"wrote {path}", file=out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
