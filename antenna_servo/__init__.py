"""The `antenna-servo` command: one entry point for everything the Makefile does.

    antenna-servo build-fmus            # build/fmus/*.fmu          (python -m antenna_servo.fmus.build)
    antenna-servo build-fmus --fmi 3    # build/fmus3/*.fmu         (the FMI 3.0 edition)
    antenna-servo build-ssp             # build/antenna_servo.ssp   (python -m antenna_servo.servo_package.build)
    antenna-servo run build/antenna_servo.ssp --stop-time 40 --input position_command=step:3counts@0

Each subcommand hands its arguments to the module that owns them (cli.py); paths are relative to
the current directory, as with make in the checkout.
"""
from importlib import metadata

try:
    __version__ = metadata.version("antenna-servo")
except metadata.PackageNotFoundError:      # imported from a checkout that was never installed
    __version__ = "unknown"
