"""What a domain layer adds to the master's command line: stimulus units, summary lines, a plot.

The master runs any SSP system and knows nothing of what it simulates.  A layer above it (the
antenna servo's, antenna_servo.servo.report) registers a Report as an entry point of the group
GROUP in its package metadata (pyproject.toml); the command line uses the first registered
Report that applies to the loaded system, else this module's generic one.  The arrow points one
way: the layer imports the master, never the reverse.
"""
from importlib.metadata import entry_points

GROUP = "antenna_servo.orchestrator.reports"


class Report:
    """The master's own report: no extra units, no domain summary, one panel per output."""

    name = "generic"

    def applies(self, system):
        """True when this report knows the system (the generic one knows every system)."""
        return True

    def units(self, system):
        """{name: units.Unit} stimulus values may carry beyond the SSD's and FMUs' own."""
        return {}

    def summary(self, system, result):
        """Lines of the run summary that only this layer can compute."""
        return []

    def plot(self, system, result, path, title=None):
        """Write the run's PNG figure to `path`."""
        from .plot import figure
        return figure(result, path, title=title)


def registered():
    """The Report instances other packages registered (entry-point group GROUP), by name."""
    return [ep.load()() for ep in sorted(entry_points(group=GROUP), key=lambda e: e.name)]


def choose(system, reports):
    """The first of `reports` that applies to `system`, else the generic Report."""
    return next((r for r in reports if r.applies(system)), None) or Report()


def units_of(reports):
    """A function(System) -> {name: Unit}: the units of every report that applies (for load)."""
    def units(system):
        out = {}
        for r in reports:
            if r.applies(system):
                out.update(r.units(system))
        return out
    return units
