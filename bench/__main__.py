"""`make bench`: every benchmark of the project, one after another (figures, not assertions)."""

from bench import engines, fmu_step_cost, sweep


def main():
    for title, run in (("Per-block FMU step cost", lambda: fmu_step_cost.main([])),
                       ("Orchestrator against libcosim, ecos and fmpy", lambda: engines.main([])),
                       ("Studies on Dask", lambda: sweep.main([]))):
        print(f"\n== {title}", flush=True)
        run()
    return 0


if __name__ == "__main__":
    from orchestrator.process import exit_now
    exit_now(main())
