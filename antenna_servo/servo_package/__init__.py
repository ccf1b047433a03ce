"""The axis servo as an SSP package: SSP 1.0 (build/antenna_servo.ssp) or 2.0
(build/antenna_servo_ssp2.ssp), from the six block FMUs of one folder.

topology   the system: components, connections, system connectors (the conventions)
parameters the az/el parameter sets (physics modules' AZIMUTH/ELEVATION + FMU defaults)
writer     the servo's SystemStructure.ssd and .ssv XML, either version
build      `python -m antenna_servo.servo_package.build [--ssp 2.0] --fmus build/fmus`
engines    running the package in libcosim (libcosimpy) and ecos (ecospy)
ecos_tool  ecos's own command-line tool, made runnable

It writes with the general SSP layer (antenna_servo.ssp: XML, schemas of both versions); what
each FMU declares, the step rule and the SSP/OSP names come from the host-side FMI layer
(antenna_servo.fmi), the same the master reads them with.
"""
