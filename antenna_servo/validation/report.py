"""Run every validation and write results/validation/report.md with its PNG figures."""
import json
import math
import time
from pathlib import Path

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from . import (controller_design, controller_performance, convergence, limit_cycle,  # noqa: E402
               linear_model, linearize_fmus, position_loop)


def _c(z):
    return f"{z.real:.6f} {'+' if z.imag >= 0 else '-'} {abs(z.imag):.6f}j"


def _block_eigen_difference(ref):
    from . import zeros
    fmus = linearize_fmus.RateLoopFmus()
    try:
        a, _ = fmus.continuous_system()
    finally:
        fmus.close()
    return zeros.largest_difference(ref, np.linalg.eigvals(a))


def eigen_section(out):
    ref = linear_model.eigenvalues()
    lam, raw = linearize_fmus.eigenvalues()
    lam = linearize_fmus._match(ref, lam)
    ok = linearize_fmus.agree(ref, lam)
    h0 = max(raw)
    raw0 = linearize_fmus._match(ref, raw[h0])
    lines = ["## 1. Linear cross-check: rate-loop eigenvalues", "",
             "Rate-loop portion (amplifier, valve, motor, structure; friction and limiters "
             "linearized away), AZ. *Analytic*: assembled from the spec's transfer functions and "
             "Table 1 (validation/linear_model.py, no FMU code). *FMUs*: one-step map of the "
             "coupled FMUs by FMU state save/restore (validation/linearize_fmus.py), "
             f"eigenvalues log(mu)/h at h = {', '.join(f'{h * 1e6:g}' for h in sorted(raw, reverse=True))} us, "
             "Richardson-extrapolated in h.", "",
             "Agreement criterion (\"three decimal places\"): for every eigenvalue, real and "
             "imaginary parts each within 1e-3 1/s where |lambda| < 100 1/s, within "
             "1e-3 |lambda| above.", "",
             "| # | analytic [1/s] | coupled FMUs, extrapolated [1/s] | abs. difference | "
             f"FMUs at h = {h0 * 1e6:g} us, not extrapolated: difference | agree |",
             "|---|---|---|---|---|---|"]
    for k, (a, b, r0, g) in enumerate(zip(ref, lam, raw0, ok), start=1):
        lines.append(f"| {k} | {_c(a)} | {_c(b)} | {abs(a - b):.1e} | {abs(a - r0):.1e} | "
                     f"{'yes' if g else 'NO'} |")
    lines += ["", f"All {len(ref)} agree: **{bool(ok.all())}**; largest absolute difference "
              f"{np.max(np.abs(ref - lam)):.1e} 1/s (the stricter 1e-3 absolute bound holds "
              f"for every eigenvalue: {bool(np.all(np.abs(ref - lam) <= 1e-3))}); the worst "
              f"is {float(np.max(linearize_fmus.tolerance_ratios(ref, lam))):.3f} of its "
              "tolerance (the Richardson tableau amplifies round-off: this figure moves "
              "between 0.01 and 0.06 with the CPU's SIMD kernels).", "",
              "The same continuous system assembled from each block's exact one-step map "
              "(linearize_fmus.RateLoopFmus.continuous_system, the zeros' route below): largest "
              f"eigenvalue difference {_block_eigen_difference(ref):.1e} x max(1, |lambda|).", ""]
    m = linear_model.margins()
    lines += ["### Rate-loop margins and bandwidth (analytic model)", "",
              f"- DC loop gain |L(0)| = {m['dc_loop_gain']:.2f} with the Fig. 3 amplifier (paper: "
              f"K_DC = 40; the appendix set gives {linear_model.margins(linear_model.SPEC_AZ_APPENDIX)['dc_loop_gain']:.2f}); "
              f"hydraulic resonance with J_M alone "
              f"{linear_model.hydraulic_resonance():.2f} rad/s.",
              "- Loop broken at the tachometer feedback (L = V_AT / e). The lightly damped "
              "structural modes make |L| dip through 1 at their antiresonances; every "
              "crossover where |L| falls through 1:", "",
              "| crossover [rad/s] | phase margin [deg] |", "|---|---|"]
    lines += [f"| {w:.3f} | {p:.1f} |" for w, p in zip(m["crossovers"], m["phase_margins"])]
    lines += ["", f"- Phase margin (smallest) **{m['phase_margin']:.1f} deg** at "
              f"{m['crossovers'][int(np.argmin(m['phase_margins']))]:.2f} rad/s; "
              f"last crossover {m['crossover']:.1f} rad/s.",
              f"- Gain margin, worst over all phase crossovers: **{m['gain_margin_db']:.2f} dB** at "
              f"{m['phase_crossover']:.1f} rad/s (an undamped pedestal mode, below); at the first "
              f"phase crossover (the classical figure): **{m['gain_margin_first_db']:.2f} dB** at "
              f"{m['phase_crossover_first']:.1f} rad/s.",
              f"- Closed-loop rate bandwidth (V_RC -> axis rate, -3 dB of DC, last crossing) "
              f"**{m['bandwidth']:.1f} rad/s**; a narrow dip below -3 dB first at "
              f"{m['bandwidth_first']:.2f} rad/s (hydraulic/structural antiresonance); "
              f"closed-loop DC {m['closed_loop_dc']:.4f} (deg/s)/(deg/s), peak "
              f"{m['closed_loop_peak']:.2f} x DC.", ""]
    lines += margins_lines(out)
    lines += zeros_lines(out)
    lines += ["### The amplifier sets (docs/model.md)", "",
              "| set | amplifier | DC loop gain | worst gain margin [dB] at [rad/s] | gain margin at "
              "the first phase crossover [dB] at [rad/s] | smallest phase "
              "margin [deg] | last crossover [rad/s] | closed-loop bandwidth [rad/s] |",
              "|---|---|---|---|---|---|---|---|"]
    labels = {"az": "Fig. 3 (the report's simulation set)", "az_appendix": "appendix, AZ",
              "el": "appendix formulas, EL (Table 1 EL structure)"}
    out["margins_by_set"] = {}
    for name, p in linear_model.SPECS.items():
        ms = linear_model.margins(p)
        out["margins_by_set"][name] = ms
        lines.append(f"| {name} | {labels[name]} | {ms['dc_loop_gain']:.2f} | "
                     f"{ms['gain_margin_db']:.2f} at {ms['phase_crossover']:.1f} | "
                     f"{ms['gain_margin_first_db']:.2f} at {ms['phase_crossover_first']:.1f} | "
                     f"{ms['phase_margin']:.1f} | {ms['crossover']:.1f} | {ms['bandwidth']:.1f} |")
    lines.append("")
    out["eigen"] = {"all_agree": bool(ok.all()), "max_abs_diff": float(np.max(np.abs(ref - lam)))}
    out["margins"] = m
    return lines


def margins_lines(out):
    """Both loops' margins for AZ and EL, and their sensitivity to the assumed structural
    damping (validation/damping.py), with a check on the coupled FMUs."""
    from . import damping
    lines = ["### Loop margins: worst over all phase crossovers, and at the first", "",
             "Margins by validation/margins.py: the frequency grid is refined across the half-power "
             "width of every open- and closed-loop pole, so the needle-thin resonances of the "
             "undamped structural modes are not stepped over. *Worst*: the smallest gain margin "
             "over every phase crossover (Im L = 0, Re L < 0). *First*: the gain margin at the "
             "lowest-frequency phase crossover, the classical figure of a Bode plot. Position loop: "
             "the 50 ms PID equivalent (kp = ki = 1) around the analytic rate loop, broken at the "
             "encoder, below the 62.8 rad/s Nyquist frequency.", "",
             "| axis | loop | worst gain margin [dB] | at [rad/s] | first-crossover gain margin [dB] | "
             "at [rad/s] | smallest phase margin [deg] |", "|---|---|---|---|---|---|---|"]
    out["loop_margins"] = {}
    for axis, p in damping.AXES:
        for name, ms in (("rate", linear_model.margins(p)), ("position", position_loop.margins(p))):
            out["loop_margins"][f"{axis}_{name}"] = ms
            lines.append(f"| {axis.upper()} | {name} | {ms['gain_margin_db']:.2f} | "
                         f"{ms['phase_crossover']:.1f} | {ms['gain_margin_first_db']:.2f} | "
                         f"{ms['phase_crossover_first']:.1f} | {ms['phase_margin']:.1f} |")
    rows = damping.table()
    lines += ["", "**Against the assumed structural damping.** The paper's structure has no modal "
              "damping (structure.modal_damping, the five flexible modes, and "
              "structure.base_damping, the pedestal/alidade modes, default 0): the AZ pedestal "
              "modes at 178.6 and 205.1 rad/s are damped only through the axis damping "
              "(zeta about 5e-6), and the worst AZ rate-loop margin sits on one of them. "
              "Analytic model, damping ratio zeta on every structural mode and on the base "
              "modes only:", "", *damping.table_lines(rows), ""]
    fmu = damping.fmu_check()
    lines += ["Checked on the coupled FMUs (validation/linearize.py at h = 0.1 ms, the same damping set "
              "in the structure FMU); analytic in brackets:", "",
              "| axis | zeta (all modes) | rate loop: worst GM [dB] at [rad/s] | position loop: worst "
              "GM [dB] at [rad/s] |", "|---|---|---|---|"]
    for r in fmu:
        g = lambda m, a: f"{m['gain_margin_db']:.2f} at {m['phase_crossover']:.2f} ({a['gain_margin_db']:.2f} at {a['phase_crossover']:.2f})"  # noqa: E731,E501
        lines.append(f"| {r['axis'].upper()} | {r['zeta']:g} | {g(r['rate'], r['analytic_rate'])} | "
                     f"{g(r['position'], r['analytic_position'])} |")
    az = out["loop_margins"]["az_rate"]
    base = next(r for r in rows if r["axis"] == "az" and r["which"] == "base" and r["zeta"] > 0)
    lines += ["", f"The model with undamped structural modes is {az['gain_margin_db']:.1f} dB from "
              f"instability at {az['phase_crossover']:.1f} rad/s in the AZ rate loop; "
              f"{base['zeta'] * 100:g} % of critical damping on the pedestal modes alone gives "
              f"{base['rate']['gain_margin_db']:.2f} dB at {base['rate']['phase_crossover']:.1f} "
              "rad/s: the needle no longer reaches the negative real axis, and the first "
              "crossover's margin is the worst. The AZ position loop's first crossover, at 7.8 rad/s, "
              "sits on the first flexible mode (7.97 rad/s alone): it moves with the flexible "
              "modes' damping only. The coupled FMUs differ from the continuous model by the "
              "coupling's zero-order holds (of order w h), most on the needles.", ""]
    out["damping"] = {"analytic": rows, "fmus": fmu}
    return lines


def zeros_lines(out):
    """The report's second cross-check: rate-loop transfer-function zeros (validation/zeros.py)."""
    from . import zeros
    z = zeros.all_zeros()
    raw = zeros.unbalanced_zeros()
    lines = ["### Rate-loop transfer-function zeros (the report's second cross-check)", "",
             "Input: rate command V_RC; outputs motor rate and encoder (axis) rate. *Analytic*: "
             "the model above, as assembled (structure in axis units: inertias ~1e8, stiffnesses "
             "~1e11, gear ratio 28730 in the couplings) and *scaled* (structural inertias, "
             "stiffnesses and damping divided by N^2, N = 1: referred to the motor shaft, as Hill "
             "did). *FMUs*: continuous (A, B) of the coupled FMUs, each block's from the log of "
             f"its own exact one-step map with held inputs (h = {zeros.H * 1e3:g} ms; no step-size "
             "error, so no extrapolation), closed by the loop's connections; scaled by "
             "multiplying the structure's angles and rates by N. Zeros: finite generalized "
             "eigenvalues of the Rosenbrock pencil (QZ) after a diagonal balancing of the state. "
             f"Agreement: the same count in band, each within {zeros.ZERO_TOL:g} x max(1, |z|).",
             ""]
    out["zeros"] = {}
    verdicts = []
    for output in zeros.OUTPUTS:
        ref = zeros.in_band(z["analytic", True][output])
        lines += [f"**{output.replace('_', ' ')}**: {len(ref)} zeros below "
                  f"{zeros.BAND:g} rad/s (analytic, scaled) and how far each variant's are:", "",
                  "| variant | finite zeros (all) | below the band | largest difference in band, "
                  "relative to max(1, abs(z)) | agree |", "|---|---|---|---|---|"]
        res = {}
        for key in (("analytic", True), ("analytic", False), ("fmus", True), ("fmus", False)):
            zz = z[key][output]
            band = zeros.in_band(zz)
            diff = zeros.largest_difference(ref, band)
            ok = bool(diff <= zeros.ZERO_TOL)
            verdicts.append(ok)
            res[f"{key[0]}_{'scaled' if key[1] else 'unscaled'}"] = {
                "zeros": zz, "in_band_difference": None if np.isinf(diff) else diff, "agree": ok}
            lines.append(f"| {key[0]}, {'scaled' if key[1] else 'not scaled'} | {len(zz)} | "
                         f"{len(band)} | {'count differs' if np.isinf(diff) else f'{diff:.1e}'} | "
                         f"{'yes' if ok else 'NO'} |")
        lines += ["", "Zeros (analytic, scaled): " + ", ".join(_c(x) for x in ref) + ".", ""]
        out["zeros"][output] = res
    extra = {o: len(raw[False][o]) - len(raw[True][o]) for o in zeros.OUTPUTS}
    lines += [f"All variants agree: **{all(verdicts)}**.", "",
              "Without balancing, the QZ of the unscaled analytic pencil returns " + ", ".join(
                  f"{n} extra zeros ({o.replace('_', ' ')})" for o, n in extra.items()) +
              " far outside the band, which the scaled one does not have: the conditioning "
              "problem Hill met. His scaling by N^2 is a hand-made balancing; with the balancing "
              "applied to every variant, none has spurious zeros. The zero at 0 is the position "
              "mode, which no rate sees.", ""]
    return lines


def controller_section(out, fig_dir):
    gains = controller_design.design()
    ss = gains["state_space"]
    designs = controller_performance.designs(gains)
    shipped = ("the controller block's gains file holds this design" if
               controller_design.gains_file_matches(gains) else
               "**the controller block's gains file differs from this design**: "
               "`python -m antenna_servo.validation.controller_design --write`, then rebuild")
    lines = ["## 2. Controller designs (validation/controller_design.py -> "
             "fmus/controller/controller_gains.json)", "", f"({shipped}.)", "",
             f"(a) PID equivalent: kp = {gains['pid']['kp']:g} 1/s, ki = {gains['pid']['ki']:g} "
             f"1/s^2, kd = {gains['pid']['kd']:g} (poles of s^2 + kp s + ki at wn = "
             f"{gains['pid']['wn']:g} rad/s, zeta = {gains['pid']['zeta']:g}, ideal-integrator plant).", "",
             f"(b) LQG, reduced model k/(tau s + 1) then 1/s with k = {ss['reduced_model']['k']:.4f}, "
             f"tau = {ss['reduced_model']['tau']:.4f} s; weights Q = diag{tuple(ss['weights']['Q'])}, "
             f"R = {ss['weights']['R']:g}, process noise {ss['weights']['W_rate']:.1e} (deg/s)^2, "
             f"encoder noise 1 count^2/12.",
             f"K = {np.round(ss['K'][0], 5).tolist()}, N = {ss['N']:.5f}, "
             f"L = {np.round(np.ravel(ss['L']), 5).tolist()}.",
             "Regulator poles (s-plane, log z / T): " + ", ".join(
                 _c(np.log(complex(*p)) / 0.05) for p in ss["regulator_poles"]) + ".",
             "Estimator poles (s-plane): " + ", ".join(
                 _c(np.log(complex(*p)) / 0.05) for p in ss["estimator_poles"]) + ".", ""]
    lam = linear_model.eigenvalues()
    real = lam[np.abs(lam.imag) < 1e-9].real
    slow = float(np.max(real[real < -0.1]))
    a, b, c, _ = linear_model.rate_loop()
    droop = abs(linear_model.freq_response(a, b, c[1:2], [3.0])[0]) * linear_model.SPEC_AZ["dac_scale"]
    damped = dict(linear_model.SPEC_AZ, zeta_P=0.001)
    growth, growth_damped = {}, {}
    for name, ctrl in designs.items():
        law = controller_performance.law_matrices(ctrl)
        growth[name] = float(np.max(position_loop.growth_rates(*law)))
        growth_damped[name] = float(np.max(position_loop.growth_rates(*law, p=damped)))
    rows = []
    res = {}
    for name, ctrl in designs.items():
        ev = controller_performance.evaluate(ctrl)
        cs = controller_performance.cosim_step(ctrl, duration=controller_performance.DURATION)
        from . import metrics as mt
        ev["cosim_step"] = mt.step(cs, controller_performance.STEP_DEG, 0.05)
        res[name] = (ev, cs)
        lin, full = ev["linear"], ev["full"]
        rows.append(f"| {name.upper()} | {lin['bandwidth']:.2f} | {lin['overshoot_pct']:.1f} / "
                    f"{full['step_2pct']['overshoot_pct']:.1f} / {ev['cosim_step']['overshoot_pct']:.1f} | "
                    f"{lin['settling_time']:.2f} / {full['step_5pct']['settling_time']:.2f} / "
                    f"{ev['cosim_step']['settling_time']:.2f} | "
                    f"{lin['ramp_0.004']['max_abs_error_deg']:.1e} / {full['ramp_0.004']['max_abs_error_deg']:.1e} | "
                    f"{lin['ramp_0.25']['max_abs_error_deg']:.1e} / {full['ramp_0.25']['max_abs_error_deg']:.3f} |")
    lines += ["| law | bandwidth [rad/s] (linear) | 0.01 deg step overshoot [%] linear / reference / co-sim |"
              " settling [s] linear (2 %) / reference (5 %) / co-sim (5 %) | tracking error at 0.004 deg/s"
              " [deg] linear / reference | at 0.25 deg/s [deg] linear / reference |",
              "|---|---|---|---|---|---|"] + rows
    lines += ["", "Linear: analytic rate loop under the sampled law (no friction, no quantizers, no "
              "limits). Reference / co-sim: full nonlinear model (friction, 20-bit encoder, 12-bit "
              "DAC, limiters), co-sim at 1 ms with the law loaded into the controller FMU "
              "(PID: mode 0; LQG: mode 1, A[i,j], B, C, D). Settling in the nonlinear model uses "
              "+-5 % (1.5 counts): the +-2 % band (0.6 count) is never held against the friction "
              "limit cycle. Tracking error: max |R - theta_E| over 10-20 s of a ramp from 0.",
              "At 0.25 deg/s the command equals the rate limit (0.25 deg/s at V_RL = 4.87 V gives "
              "0.2503 deg/s at the axis), so the lag built up while accelerating at 0.2 deg/s^2 "
              "(about 0.25^2 / (2 x 0.2) = 0.16 deg plus the loop's own lag) is never recovered.",
              "The LQG design's overshoot exceeds what the reduced model predicts (its own "
              f"closed loop is well damped): the rate loop's slow real mode at {slow:.2f} 1/s and "
              f"its low-frequency gain droop ({droop:.2f} at 3 rad/s) are not in the first-order "
              "reduction; a second-order reduced rate loop is the next refinement.",
              "Linear stability of the sampled loop (position_loop.growth_rates), largest growth "
              "rate of any mode with the paper's undamped pedestal: " + ", ".join(
                  f"{k.upper()} {v:.2e} 1/s" for k, v in growth.items()) + " (negative: every "
              "mode decays; the undamped pedestal modes decay only through the loop, so a value "
              "near 0 is one of them); with 0.1 % pedestal damping: " + ", ".join(
                  f"{k.upper()} {v:.2e} 1/s" for k, v in growth_damped.items()) + ".", ""]
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for name, (ev, cs) in res.items():
        ax.plot(cs["time"], np.degrees(cs["encoder_angle"]) * 1e3, label=f"{name.upper()} co-sim")
    ax.axhline(10, color="k", lw=0.5)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("encoder angle [mdeg]")
    ax.legend()
    ax.set_title("0.01 deg step, full model")
    fig.tight_layout()
    fig.savefig(fig_dir / "controller_step.png", dpi=110)
    plt.close(fig)
    lines += ["![step responses](controller_step.png)", ""]
    out["controllers"] = {k: v[0] for k, v in res.items()}
    return lines


def limit_cycle_section(out, fig_dir):
    case, cs, ref, mc, mr = limit_cycle.run()
    p = limit_cycle.PAPER
    dev = {k: abs(mc[k] - mr[k]) / abs(mr[k]) * 100 for k in
           ("period", "pressure_amplitude", "axis_rate_amplitude", "valve_current_amplitude")}
    lines = ["## 3. Limit cycle: AZ, 3-encoder-count step (paper Figs. 9 and 10)", "",
             "PID equivalent (kp = 1, ki = 1), friction 350/420 psi, linear valve; 40 s; "
             "metrics over 15-40 s. Co-simulation at 1 ms (plain Gauss-Seidel loop of the FMUs); "
             "reference: monolithic model at 0.1 ms.", "",
             "| quantity | co-simulation | reference | difference | paper (what the OCR'd figures show) |",
             "|---|---|---|---|---|",
             f"| period [s] | {mc['period']:.3f} | {mr['period']:.3f} | {dev['period']:.2f} % | not legible (0-40 s axis) |",
             f"| pressure max / min [psi] | {mc['pressure_max']:.0f} / {mc['pressure_min']:.0f} | "
             f"{mr['pressure_max']:.0f} / {mr['pressure_min']:.0f} | {dev['pressure_amplitude']:.2f} % (amplitude) | Fig. 9a axis {p['fig9_pressure_axis_psi']}; static friction 420 |",
             f"| axis rate max / min [deg/s] | {mc['axis_rate_max']:.5f} / {mc['axis_rate_min']:.5f} | "
             f"{mr['axis_rate_max']:.5f} / {mr['axis_rate_min']:.5f} | {dev['axis_rate_amplitude']:.2f} % | Fig. 9b {p['fig9_axis_rate_axis_deg_s']}; Fig. 10b ticks {p['fig10_axis_rate_ticks_deg_s']} |",
             f"| valve current max / min [mA] | {mc['valve_current_max']:.3f} / {mc['valve_current_min']:.3f} | "
             f"{mr['valve_current_max']:.3f} / {mr['valve_current_min']:.3f} | {dev['valve_current_amplitude']:.2f} % | Fig. 10c axis {p['fig10_valve_current_axis_mA']} |",
             f"| encoder, counts about the target | {mc['counts_min']:+.0f} .. {mc['counts_max']:+.0f} | "
             f"{mr['counts_min']:+.0f} .. {mr['counts_max']:+.0f} | | Fig. 9e axis {p['fig9_encoder_axis_deg']} |",
             "",
             *_orchestrator_row(mr),
             f"Sustained: {mc['cycles']} full cycles in 15-40 s (period spread {mc['period_spread']:.3f} s); "
             f"pressure passes the static-friction level (420 psi) in both directions: "
             f"**{limit_cycle.passes_static_friction(mc)}**.",
             "Differences from the paper: its curves are not in the OCR source, only axis scales, so "
             "the comparison is of magnitudes. The amplitudes sit inside the paper's axis ranges. "
             "Likely causes of differences the paper itself names: friction values, and a 150 psi "
             "bias torque present in the real antenna (absent here, so our cycle is symmetric); "
             "also the DAC resolution (assumed 12 bits) and the PID gains (the paper's are in "
             "TDA 42-91, not available).", ""]
    fig, axes = plt.subplots(5, 1, figsize=(8, 10), sharex=True)
    panels = (("pressure", 1.0, "pressure [psi]"), ("axis_rate", 1.0, "axis rate [deg/s]"),
              ("valve_current", 1.0, "valve current [mA]"), ("rate_command", 1.0, "rate command [deg/s]"),
              ("encoder_angle", math.degrees(1.0), "encoder angle [deg]"))
    for ax, (key, sc, lab) in zip(axes, panels):
        ax.plot(cs["time"], cs[key] * sc, lw=0.8, label="co-simulation 1 ms")
        ax.plot(ref["time"], ref[key] * sc, lw=0.8, ls="--", label="reference")
        ax.set_ylabel(lab, fontsize=8)
    axes[0].axhline(420, color="r", lw=0.5)
    axes[0].axhline(-420, color="r", lw=0.5)
    axes[0].legend(fontsize=7)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle("AZ limit cycle after a 3-count step (cf. Hill 1988 Fig. 9)")
    fig.tight_layout()
    fig.savefig(fig_dir / "limit_cycle.png", dpi=110)
    plt.close(fig)
    lines += ["![limit cycle](limit_cycle.png)", ""]
    out["limit_cycle"] = {"cosim": mc, "reference": mr, "deviation_pct": dev}
    return lines


def _orchestrator_row(mr):
    try:
        mo = limit_cycle.run_orchestrator()
    except Exception as exc:          # the master is developed alongside: report, do not fail
        return [f"Orchestrator cross-check not run: {type(exc).__name__}: {exc}", ""]
    if mo is None:
        return ["Orchestrator cross-check not run (no orchestrator or build/antenna_servo.ssp).", ""]
    dev = {k: abs(mo[k] - mr[k]) / abs(mr[k]) * 100 for k in
           ("period", "pressure_amplitude", "axis_rate_amplitude", "valve_current_amplitude")}
    return ["Same case through the project's master (orchestrator API, az parameter set, its "
            f"negotiated step): period {mo['period']:.3f} s ({dev['period']:.2f} % from the "
            f"reference), pressure amplitude {mo['pressure_amplitude']:.0f} psi "
            f"({dev['pressure_amplitude']:.2f} %), axis rate {mo['axis_rate_amplitude']:.5f} deg/s "
            f"({dev['axis_rate_amplitude']:.2f} %), valve current "
            f"{mo['valve_current_amplitude']:.3f} mA ({dev['valve_current_amplitude']:.2f} %).", ""]


def convergence_section(out, fig_dir):
    lines = ["## 4. Co-simulation against the reference: convergence in the step", "",
             "Max |co-sim - reference| over the run on a 5 ms grid; observed order "
             "log(e1/e2)/log(h1/h2) between successive steps. Reference: monolithic model at "
             "0.1 ms (its own difference to 0.05 ms shown).", ""]
    fig, ax = plt.subplots(figsize=(6, 4))
    out["convergence"] = {}
    for case in convergence.default_cases():
        rows, _ = convergence.study(case)
        self_err = convergence.reference_self_check(case)
        lines += [f"**{case.name}** ({case.stop_time:g} s)", "",
                  "| h [ms] | pressure [psi] | order | axis rate [deg/s] | order | encoder angle [deg] | order |",
                  "|---|---|---|---|---|---|---|"]
        for r in rows:
            o = r.get("order", {})
            f = lambda k: f"{o[k]:.2f}" if k in o else ""  # noqa: E731
            lines.append(f"| {r['h'] * 1e3:g} | {r['pressure']:.3g} | {f('pressure')} | "
                         f"{r['axis_rate']:.3g} | {f('axis_rate')} | {r['encoder_angle']:.3g} | "
                         f"{f('encoder_angle')} |")
        lines += [f"| ref 0.1 vs 0.05 ms | {self_err['pressure']:.1e} | | {self_err['axis_rate']:.1e} | | "
                  f"{self_err['encoder_angle']:.1e} | |", ""]
        ax.loglog([r["h"] * 1e3 for r in rows], [r["pressure"] for r in rows], "o-", label=case.name)
        out["convergence"][case.name] = rows
    lines += ["The limit-cycle and fine-quantizer slew cases converge at first order (zero-order-hold "
              "coupling). In the slew with the real 20-bit encoder and 12-bit DAC the pressure and "
              "rate errors stall near 60 psi: at 0.25 deg/s a count is crossed every 1.4 ms, and a "
              "crossing shifted by the O(h) coupling lag across a 50 ms sample instant flips the "
              "rate command by one count (one DAC step, ~50 psi of pressure transient); the "
              "encoder angle still converges at first order. The same run with a 2^40-count "
              "encoder and a 32-bit DAC isolates the coupling error.", ""]
    ax.set_xlabel("communication step h [ms]")
    ax.set_ylabel("max pressure error [psi]")
    ax.legend(fontsize=7)
    ax.grid(True, which="both", lw=0.3)
    fig.tight_layout()
    fig.savefig(fig_dir / "convergence.png", dpi=110)
    plt.close(fig)
    lines += ["![convergence](convergence.png)", ""]
    return lines


def accuracy_section(out, fig_dir):
    """Holds and the error-controlled step of the project's master (hold_study.py)."""
    from . import hold_study
    lines = ["## 5. Accuracy per cost: holds and the error-controlled step", ""]
    if not hold_study.SSP.is_file():
        return lines + [f"Not run: {hold_study.SSP} is not built (`make ssp`).", ""]
    rows, mr = hold_study.study()
    out["accuracy"] = {"rows": rows, "reference": mr}
    best = min((r for r in rows if r["config"] in ("foh", "soh")), key=lambda r: r["max_dp"])
    zoh1 = next(r for r in rows if r["config"] == "zoh" and r["step"] == "1 ms")
    lines += ["The 40 s AZ limit cycle (3-count step) through the orchestrator at fixed steps "
              "with each hold, and with the error-controlled step, against the monolithic "
              f"reference at 0.1 ms (its period {mr['period']:.4f} s, pressure amplitude "
              f"{mr['pressure_amplitude']:.2f} psi after 20 s). FMUs take one constant input "
              "per step, so foh and soh give the extrapolant's average over the step "
              "(orchestrator/holds.py); both are second order.", "",
              *hold_study.table_lines(rows), "",
              f"Best fixed-step hold by max |dp|: {best['config']} at {best['step']}, "
              f"{best['max_dp']:.3g} psi with {best['fmu_steps']} FMU steps, against zoh at 1 ms: "
              f"{zoh1['max_dp']:.3g} psi with {zoh1['fmu_steps']}. The pointwise error over 40 s "
              "is dominated by the period error (a phase drift) and, where an encoder count is "
              "crossed at a slightly different time near a 50 ms sample, by one rate-command "
              "count (tens of psi); the amplitude and period errors are the limit cycle's own. "
              "The error-controlled step pays its state saves (fmi2GetFMUstate of every FMU "
              "before each step) and does not beat a fixed higher-order hold here: the "
              "coupling signals change fast after every 50 ms DAC step and at every stick and "
              "slip, so its steps stay short.", ""]
    return lines


def sensitivity_section(data, out_dir):
    """The limit cycle's sensitivity, run as a study on the Dask tool (studies/)."""
    from . import physics, sensitivity
    package = physics.BUILD / "antenna_servo.ssp"
    lines = ["## 6. Sensitivity of the limit cycle", ""]
    if not package.is_file():
        return lines + [f"Not run: {package} is not built (`make ssp`).", ""]
    rows = sensitivity.run_study(package, out_dir)
    ok = [r for r in rows if r["status"] == "ok"]
    sensitivity.plot(rows, out_dir / "sensitivity.png")
    data["sensitivity"] = rows
    lines += [f"`studies/examples/sensitivity.toml` on a local Dask cluster: {len(rows)} runs "
              f"({len(ok)} ok) of 40 s, the 3-count AZ step, over friction level (Coulomb and "
              "static scaled together: 0.5x, 1x, 1.5x), DAC bits, valve hysteresis and deadband. "
              "One parameter at a time about the nominal point:", "",
              "| parameter | value | pressure p-p [psi] | encoder p-p [counts] | period [s] | sustained |",
              "|---|---|---|---|---|---|"]
    for axis, label, unit in sensitivity.AXES:
        for value, r in sensitivity.one_at_a_time(rows)[axis]:
            lines.append(f"| {label} | {value:g} {unit} | {float(r['pressure_p2p']):.0f} | "
                         f"{float(r['encoder_counts_p2p']):.0f} | {float(r['period']):.2f} | "
                         f"{'yes' if float(r['sustained']) else 'no'} |")
    return lines + ["", "![sensitivity](sensitivity.png)", ""]


def elevation_section(out, fig_dir):
    """The EL axis as thoroughly as AZ (validation/elevation.py)."""
    from . import elevation
    ref, lam, ok = elevation.eigen_check()
    m = linear_model.margins(linear_model.SPEC_EL)
    lines = ["## 7. Elevation axis", "",
             "Parameter set `el`: Table 1 EL values, the amplifier from the appendix formulas "
             "for EL (tachometer pole 1163 rad/s, compensation 7.770(s+5)(s+4.47)/((s+0.238)"
             "(s+84.01)), driver 1217/(s+303)), the AZ friction and PID equivalent.", "",
             f"- Rate-loop eigenvalues, coupled FMUs (extrapolated as in section 1) against the "
             f"analytic model: all {len(ref)} agree: **{bool(ok.all())}**, largest difference "
             f"{np.max(np.abs(ref - lam)):.1e} 1/s.",
             f"- DC loop gain {m['dc_loop_gain']:.2f}; gain margin, worst over all phase "
             f"crossovers, **{m['gain_margin_db']:.2f} dB** at {m['phase_crossover']:.1f} rad/s; at "
             f"the first phase crossover (the classical figure) {m['gain_margin_first_db']:.2f} dB "
             f"at {m['phase_crossover_first']:.1f} rad/s; smallest phase margin {m['phase_margin']:.1f} "
             f"deg; last crossover {m['crossover']:.1f} rad/s; closed-loop bandwidth "
             f"{m['bandwidth']:.1f} rad/s.", ""]
    rows = elevation.alidade_sensitivity()
    lines += ["### Gain margin against the alidade coupling", "",
              "The EL margin is set near the alidade modes (Table 1: " + " and ".join(
                  f"{w2 ** 0.5:.1f}" for w2 in linear_model.SPEC_EL["w2_P"]) + " rad/s alone, "
              "stiffnesses " + " and ".join(f"{j * w2:.3g}" for j, w2 in zip(
                  linear_model.SPEC_EL["J_P"], linear_model.SPEC_EL["w2_P"])) +
              f" ft.lbf/rad, softer than the {linear_model.SPEC_EL['K_G']:.3g} gearbox), whose "
              "coupling to the drive is assumed (structure_dynamics). "
              "Alidade stiffness J_A omega_A^2 scaled, inertia kept:", "",
              "| alidade | stiffness scale mode 1 / mode 2 | worst gain margin [dB] | at [rad/s] | "
              "smallest phase margin [deg] |", "|---|---|---|---|---|"]
    for label, s1, s2, ms in rows:
        scale = "-" if label == "rigid" else f"{s1:g} / {s2:g}"
        lines.append(f"| {label} | {scale} | {ms['gain_margin_db']:.2f} | "
                     f"{ms['phase_crossover']:.1f} | {ms['phase_margin']:.1f} |")
    both = [(s1, ms["gain_margin_db"]) for label, s1, _, ms in rows if label == "both"]
    rigid = [ms for label, _, _, ms in rows if label == "rigid"][0]
    mono = all(b[1] > a[1] for a, b in zip(both, both[1:]))
    lines += ["", f"The margin rises {'monotonically ' if mono else ''}with the alidade stiffness "
              f"({both[0][1]:.2f} dB at {both[0][0]:g}x to {both[-1][1]:.2f} dB at "
              f"{both[-1][0]:g}x) and is {rigid['gain_margin_db']:.2f} dB at "
              f"{rigid['phase_crossover']:.1f} rad/s with a rigid alidade: the alidade, "
              "mostly its first mode (67.8 rad/s), costs the EL loop "
              f"{rigid['gain_margin_db'] - m['gain_margin_db']:.1f} dB. A field measurement of "
              "the EL rate-loop gain margin therefore tests the alidade model more than the "
              "amplifier.", ""]
    cs, rf, sc, sr = elevation.step_runs()
    case, lc, lr, mc, mr = elevation.limit_cycle_runs()
    lines += ["### Position step and limit cycle (PID equivalent, friction 350/420 psi)", "",
              "| run | co-simulation (1 ms) | reference (0.1 ms) |", "|---|---|---|",
              f"| 0.01 deg step: overshoot [%] | {sc['overshoot_pct']:.1f} | {sr['overshoot_pct']:.1f} |",
              f"| 0.01 deg step: settling to +-5 % [s] | {sc['settling_time']:.2f} | {sr['settling_time']:.2f} |",
              f"| 3-count step, limit-cycle period [s] | {mc['period']:.3f} | {mr['period']:.3f} |",
              f"| pressure max / min [psi] | {mc['pressure_max']:.0f} / {mc['pressure_min']:.0f} | "
              f"{mr['pressure_max']:.0f} / {mr['pressure_min']:.0f} |",
              f"| axis rate amplitude [deg/s] | {mc['axis_rate_amplitude']:.5f} | {mr['axis_rate_amplitude']:.5f} |",
              f"| valve current amplitude [mA] | {mc['valve_current_amplitude']:.3f} | {mr['valve_current_amplitude']:.3f} |",
              f"| encoder, counts about the target | {mc['counts_min']:+.0f} .. {mc['counts_max']:+.0f} | "
              f"{mr['counts_min']:+.0f} .. {mr['counts_max']:+.0f} |", "",
              f"The EL limit cycle is sustained ({mc['cycles']} cycles in 15-40 s) and passes "
              f"the static-friction level both ways: **{limit_cycle.passes_static_friction(mc)}**. "
              "The report shows no EL limit cycle to compare with.", ""]
    fig, axes = plt.subplots(3, 1, figsize=(8, 7.5))
    axes[0].plot([r[1] for r in rows if r[0] == "both"],
                 [r[3]["gain_margin_db"] for r in rows if r[0] == "both"], "o-", label="both modes")
    axes[0].axhline(rigid["gain_margin_db"], color="k", ls="--", lw=0.8, label="rigid alidade")
    axes[0].set_xscale("log")
    axes[0].set_xlabel("alidade stiffness scale")
    axes[0].set_ylabel("EL gain margin [dB]")
    axes[0].legend(fontsize=7)
    axes[1].plot(cs["time"], np.degrees(cs["encoder_angle"]) * 1e3, label="co-simulation")
    axes[1].plot(rf["time"], np.degrees(rf["encoder_angle"]) * 1e3, ls="--", label="reference")
    axes[1].set_ylabel("EL encoder [mdeg]")
    axes[1].set_xlabel("time [s]")
    axes[1].legend(fontsize=7)
    axes[2].plot(lc["time"], lc["pressure"], lw=0.8, label="co-simulation")
    axes[2].plot(lr["time"], lr["pressure"], lw=0.8, ls="--", label="reference")
    axes[2].set_ylabel("EL pressure [psi]")
    axes[2].set_xlabel("time [s]")
    fig.tight_layout()
    fig.savefig(fig_dir / "elevation.png", dpi=110)
    plt.close(fig)
    lines += ["![elevation](elevation.png)", ""]
    out["elevation"] = {"eigen_agree": bool(ok.all()), "margins": m,
                        "alidade": [(r[0], r[1], r[2], r[3]["gain_margin_db"]) for r in rows],
                        "step": {"cosim": sc, "reference": sr},
                        "limit_cycle": {"cosim": mc, "reference": mr}}
    return lines


def named_cases_section(out, fig_dir):
    """fig9 and dss14 (validation/named_cases.py), with the friction split."""
    from . import named_cases
    runs = {"az": named_cases.run("az", reference=False),
            "fig9": named_cases.run("fig9"),
            "dss14": named_cases.run("dss14"),
            "dss14, f = 0.5": named_cases.run("dss14", reference=False,
                                              overrides=named_cases.split_overrides(0.5))}
    lines = ["## 8. The report's configurations: `fig9` and `dss14`", "",
             "3-count AZ step, 40 s, metrics over 15-40 s; co-simulation at 1 ms (reference at "
             "0.1 ms where it has the model). `fig9`: the report's Fig. 9 run, PID equivalent, "
             "linear amplifier (limiters and current clamp out of reach), linear valve. `dss14`: "
             "the DSS-14 antenna of Fig. 10 with the 150 psi bias torque (motor.bias_torque = "
             "19.1 ft.lbf); `f = 0.5`: half of the Coulomb and static friction moved to the axis "
             "side of the gearbox (structure.axis_coulomb_friction), FMUs only.", "",
             "| case | period [s] | pressure max / min [psi] | axis rate max / min [deg/s] | "
             "valve current max / min [mA] | counts | reference period / pressure max / min |",
             "|---|---|---|---|---|---|---|"]
    for name, (cs, mc, mr) in runs.items():
        ref = "-" if mr is None else (f"{mr['period']:.3f} / {mr['pressure_max']:.0f} / "
                                      f"{mr['pressure_min']:.0f}")
        lines.append(f"| {name} | {mc['period']:.3f} | {mc['pressure_max']:.0f} / "
                     f"{mc['pressure_min']:.0f} | {mc['axis_rate_max']:.5f} / "
                     f"{mc['axis_rate_min']:.5f} | {mc['valve_current_max']:.3f} / "
                     f"{mc['valve_current_min']:.3f} | {mc['counts_min']:+.0f} .. "
                     f"{mc['counts_max']:+.0f} | {ref} |")
    d = runs["dss14"][1]
    both = d["pressure_max"] > 420 + 150 and d["pressure_min"] < -420 + 150
    lines += ["", f"The bias moves the pressure cycle's middle to "
              f"{(d['pressure_max'] + d['pressure_min']) / 2:.0f} psi (the 150 psi it stands for); "
              f"the cycle is sustained ({d['cycles']} cycles) and passes the static-friction "
              f"level on both sides of the bias (+570 / -270 psi): **{both}**. Fig. 10's DSS-14 trace shows the asymmetry this produces; its curves "
              "are not in the OCR, so the comparison stays qualitative.", ""]
    fig, axes = plt.subplots(len(runs), 1, figsize=(8, 2.0 * len(runs)), sharex=True)
    for ax, (name, (cs, _, _)) in zip(axes, runs.items()):
        ax.plot(cs["time"], cs["pressure"], lw=0.8)
        ax.axhline(420, color="r", lw=0.5)
        ax.axhline(-420, color="r", lw=0.5)
        ax.set_ylabel(f"{name}\npressure [psi]", fontsize=8)
    axes[-1].set_xlabel("time [s]")
    fig.tight_layout()
    fig.savefig(fig_dir / "named_cases.png", dpi=110)
    plt.close(fig)
    lines += ["![named cases](named_cases.png)", ""]
    out["named_cases"] = {k: {"cosim": v[1], "reference": v[2]} for k, v in runs.items()}
    return lines


SECTIONS = {"eigen_section": "rate-loop eigenvalues (analytic model against the FMUs)",
            "controller_section": "controller design and performance",
            "limit_cycle_section": "limit cycle (co-simulation, reference, orchestrator)",
            "convergence_section": "convergence as the step shrinks",
            "accuracy_section": "accuracy per cost of the holds and the error-controlled step",
            "sensitivity_section": "sensitivity study on Dask",
            "elevation_section": "elevation axis (eigenvalues, margins, alidade, step, limit cycle)",
            "named_cases_section": "the report's configurations fig9 and dss14"}


def write(out_dir, log=None):
    """Run every section and write report.md and results.json; `log(text)` is told when each
    section starts and how long it took (the whole report takes minutes)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    data = {}
    lines = ["# Validation report: 70-m antenna axis servo co-simulation (Hill 1988)", ""]
    sections = (eigen_section, controller_section, limit_cycle_section, convergence_section,
                accuracy_section, sensitivity_section, elevation_section, named_cases_section)
    for i, section in enumerate(sections, 1):
        args = (data,) if section is eigen_section else (data, out_dir)
        if log:
            log(f"[{i}/{len(sections)}] {SECTIONS[section.__name__]} ...")
        start = time.time()
        lines += section(*args)
        if log:
            log(f"[{i}/{len(sections)}] done in {time.time() - start:.0f} s")
    lines += [f"_Generated by `python -m antenna_servo.validation` in {time.time() - t0:.0f} s._", ""]
    (out_dir / "report.md").write_text("\n".join(lines))
    (out_dir / "results.json").write_text(json.dumps(data, indent=1, default=_json))
    return out_dir / "report.md"


def _json(x):
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, complex):
        return [x.real, x.imag]
    return str(x)
