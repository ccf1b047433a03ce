"""The diagnosis on fault cases it has not seen (studies/diagnose_cases.py): a few cases drawn
from a seed (the truth is drawn, never chosen), short traces made at a finer step than the fit's
with random noise, start phase, length and sampling, each diagnosed for its faulty parameters
and the valve hysteresis (the confounder a pressure trace sees worst).  The full benchmark, 30
cases and six parameters, is `make bench` (bench/diagnosis_coverage.py).

Asserted: no "out of tolerance" verdict for a parameter within its tolerance or on the wrong side
of nominal (the property above all); the truths within 2 sigma of their estimates (at most one
miss of the four, every truth within 3 sigma); the estimate
is the best run the fit made; the identifiability report's signals.  (The share of clear
faults named out is a benchmark figure: with so few cases one miss is not a measurement.)"""
import math
from pathlib import Path

import pytest

from antenna_servo.studies import diagnose_cases as dc
from antenna_servo.studies import diagnose_fit as fit
from antenna_servo.studies import signature as sig

SSP = Path(__file__).resolve().parents[1] / "build" / "antenna_servo.ssp"
SEED, COUNT = 23, 2
HYSTERESIS = "valve.hysteresis"


@pytest.fixture(scope="module")
def diagnosed(fmu_paths):
    from antenna_servo.studies.execute import close_client, start_client
    client, cluster = start_client(workers=2)
    cases = dc.draw(SEED, COUNT, length=(24.0, 28.0), steps=(1 / 1000,))
    out = []
    try:
        maker = fit.Diagnoser(SSP, [HYSTERESIS], client=client)
        traces = dc.traces(maker, cases)
        for case, trace in zip(cases, traces):
            names = list(case.faults) + ([HYSTERESIS] if HYSTERESIS not in case.faults else [])
            d = fit.Diagnoser(SSP, names, client=client, samples=2, iterations=4,
                              surrogate_rounds=2, stop_time=30.0)
            out.append((case, d.diagnose(trace), trace))
    finally:
        close_client(client, cluster)
    return out


def test_no_false_out_and_the_truth_within_two_sigma(diagnosed):
    """No false out, ever; every truth within 3 sigma; at most one of the fitted parameters'
    truths outside 2 sigma (with 90 % coverage, two or more misses among four happen in 5 %
    of draws: a test of the benchmark's target at that level)."""
    misses, rows = [], []
    for case, d, _ in diagnosed:
        for row in dc.score(case, d):
            where = (case.describe(), row["parameter"], row["estimate"], row["sigma"],
                     row["truth"], row["verdict"])
            rows.append(row)
            assert not row["false_out"], where
            assert abs(row["estimate"] - row["truth"]) <= 3 * row["sigma"], where
            if not row["within_2sigma"]:
                misses.append(where)
    assert len(rows) == 4
    assert len(misses) <= 1, misses


def test_the_estimate_is_the_best_run_the_fit_made(diagnosed):
    for case, d, _ in diagnosed:
        costs = [r["cost"] for r in d.runs if math.isfinite(r["cost"])
                 and r["stage"] not in ("step-error", "model-error")]   # other models'
        assert len(costs) >= 10
        assert d.cost == pytest.approx(min(costs)), case.describe()


def test_identifiability_names_the_signals(diagnosed):
    """Per parameter: sigma from each signal of the trace alone (identifiable from those whose
    sigma is within the tolerance), sigma with each signal the trace lacks, and a suggestion
    for an undetermined parameter."""
    for case, d, _ in diagnosed:
        for n in d.names:
            ident = d.identifiability[n]
            assert set(ident["sigma_alone"]) == set(case.signals), (n, ident)
            assert set(ident["sigma_with"]) == set(sig.SIGNALS) - set(case.signals), (n, ident)
            assert ident["identifiable_from"] == [
                s for s in case.signals if ident["sigma_alone"][s] <= fit.PARAMETERS[n][3]]
            if d.verdicts[n].startswith("undetermined: +-"):
                assert ident["suggest"], (n, ident)


def test_the_report_lists_sigma_parts_and_identifiability(diagnosed, tmp_path):
    """diagnosis.md: per parameter the verdict, then the signals' sigmas and the suggestion;
    diagnosis.json: sigma's parts, their total the reported sigma."""
    import json

    from antenna_servo.studies import diagnose as dg
    case, d, trace = diagnosed[1]
    md = dg.report(d, tmp_path, trace, SSP).read_text()
    for n in d.names:              # its estimate's row, then its identifiability row
        rows = [x for x in md.splitlines() if x.startswith(f"| {n} |")]
        assert len(rows) == 2, rows
        assert rows[0].endswith(f"| {d.verdicts[n]} |")
        assert rows[1].endswith(f"| {d.identifiability[n]['suggest'] or '-'} |")
    data = json.loads((tmp_path / "diagnosis.json").read_text())
    for n in d.names:
        parts = data["sigma_parts"][n]
        assert set(parts) == {"jacobian", "step_error", "model_error", "cycle_bootstrap", "total"}
        assert parts["total"] == pytest.approx(d.sigma[n])
