"""python -m antenna_servo: the same as the `antenna-servo` command."""
from antenna_servo.cli import run

run()
