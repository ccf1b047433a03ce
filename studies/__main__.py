
from studies.cli import main

if __name__ == "__main__":
    from orchestrator.process import exit_now
    exit_now(main())
