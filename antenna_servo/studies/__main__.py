import sys

from antenna_servo.studies.cli import main

if __name__ == "__main__":
    sys.exit(main())
