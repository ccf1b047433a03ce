"""python -m orchestrator: see cli.py."""
from .cli import main
from .process import exit_now

exit_now(main())
