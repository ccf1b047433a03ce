"""`make bench`: every benchmark of the project, one after another."""
import sys

from bench import fmu_step_cost


def main():
    return fmu_step_cost.main([])


if __name__ == "__main__":
    from orchestrator.process import exit_now
    exit_now(main())
