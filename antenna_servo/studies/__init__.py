"""Parameter sweeps and Monte Carlo tolerance studies of an SSP system, run on Dask.

    from antenna_servo import studies
    study = studies.load_study("studies/examples/grid.toml")
    report = studies.run_study(study, "build/antenna_servo.ssp", workers=2)
    report.out / "runs.csv"

Command line: `python -m antenna_servo.studies SSP --study FILE [--scheduler tcp://host:port]
[--workers N] [--out DIR]`; `main(argv)` is its entry point.  See docs/studies.md.
"""
from .cli import main
from .figures import METRICS
from .spec import Figure, Run, Study, StudyError, load_study
from .store import ResultStore, StoreError
from .study import check_against_system, run_study
from .worker import simulate

__all__ = ["main", "load_study", "run_study", "check_against_system", "simulate", "Study", "Run",
           "Figure", "StudyError", "StoreError", "ResultStore", "METRICS"]
