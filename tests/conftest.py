"""Shared test fixtures: block physics on sys.path, built FMUs loaded with fmpy."""
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FMU_DIR = ROOT / "build" / "fmus"
FMU3_DIR = ROOT / "build" / "fmus3"
for sub in ("common", "controller", "amplifier", "hydraulics", "structure"):
    sys.path.insert(0, str(ROOT / "antenna_servo" / "fmus" / sub))
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from fmu_runner import FmuRunner  # noqa: E402

from antenna_servo.fmus.blocks import NAMES  # noqa: E402

BLOCKS = NAMES


def _built(folder, target):
    missing = [b for b in BLOCKS if not (folder / f"{b}.fmu").exists()]
    if missing:
        pytest.fail(f"FMUs not built: {missing}; run `make {target}`")
    return {b: folder / f"{b}.fmu" for b in BLOCKS}


@pytest.fixture(scope="session")
def fmu_paths():
    return _built(FMU_DIR, "fmus")


@pytest.fixture(scope="session")
def fmu3_paths():
    """The FMI 3.0 edition of the blocks (build/fmus3/)."""
    return _built(FMU3_DIR, "fmus3")


@pytest.fixture
def load(fmu_paths):
    """load(block, **params) -> an initialized FmuRunner; terminated after the test."""
    opened = []

    def _load(block, start_time=0.0, instance=None, **params):
        runner = FmuRunner(fmu_paths[block], instance or block)
        runner.initialize(start_time, params)
        opened.append(runner)
        return runner

    yield _load
    for r in opened:
        r.close()

