"""The axis servo as one SSP 1.0 package.

topology   the system: components, connections, system connectors (the conventions)
parameters the az/el parameter sets (physics modules' AZIMUTH/ELEVATION + FMU defaults)
writer     SystemStructure.ssd and .ssv XML
schema     validation against the vendored SSP 1.0 XSDs
build      `python -m antenna_servo.servo_package.build --fmus build/fmus --out build/antenna_servo.ssp`
engines    running the package in libcosim (libcosimpy) and ecos (ecospy)

What each FMU declares, the step rule and the SSP/OSP names come from the host-side FMI
layer underneath (antenna_servo.fmi), the same the master reads them with.
"""
