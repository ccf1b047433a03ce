"""The package's import arrows point one way: fmi at the bottom of the hosts, the master
above it and below the studies.  Read from the source (every import statement, also those
inside functions), so a late import cannot hide an arrow."""
import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "antenna_servo"

#: package -> the antenna_servo packages it must never import
FORBIDDEN = {
    "fmi": {"ssp", "servo_package", "orchestrator", "studies", "validation", "bench", "servo",
            "fmus", "cli"},
    "orchestrator": {"studies", "validation", "bench", "servo_package", "servo"},
    # the general SSP reader/writer: on fmi/ only, below the master and the servo's package
    "ssp": {"orchestrator", "studies", "validation", "bench", "servo", "servo_package", "fmus",
            "cli"},
    "servo_package": {"orchestrator", "studies", "validation", "bench"},
    "servo": {"studies", "validation", "bench"},
    # the blocks stand on the FMI layer only (a variant reads its tables there)
    "fmus": {"orchestrator", "ssp", "servo_package", "studies", "validation", "bench", "servo",
             "cli"},
}


def imported_packages(package):
    """{(file, antenna_servo subpackage)} of every import in antenna_servo/<package>/."""
    found = set()
    for path in (PKG / package).rglob("*.py"):
        tree = ast.parse(path.read_text(), str(path))
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level == 0:
                    names = [node.module or ""]
                elif node.level >= 2:            # from ..x import y: a sibling package
                    names = ["antenna_servo." + (node.module or node.names[0].name)]
            for name in names:
                parts = name.split(".")
                if parts[0] == "antenna_servo" and len(parts) > 1:
                    found.add((path.relative_to(PKG).as_posix(), parts[1]))
    return found


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_no_import_points_up(package):
    bad = sorted((f, p) for f, p in imported_packages(package) if p in FORBIDDEN[package])
    assert not bad, f"{package} imports {bad}"


def test_the_checker_sees_relative_and_late_imports():
    # the master's own imports of the layer are found, whichever form they take
    seen = {p for _, p in imported_packages("orchestrator")}
    assert "fmi" in seen
    assert {p for _, p in imported_packages("ssp")} >= {"fmi"}
