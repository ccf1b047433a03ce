"""python -m antenna_servo.orchestrator: see cli.py."""
import sys

from .cli import main

sys.exit(main())
