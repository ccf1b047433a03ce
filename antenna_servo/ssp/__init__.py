"""SSP, general: reading and writing System Structure and Parameterization files, 1.0 and 2.0.

read    an SSP package, folder or SSD -> model.SystemSpec (SSD, SSV, SSM; one dispatch on the
        root's version), every file validated first
model   the system spec read: plain dataclasses (components, connectors, connections, bindings)
write   the XML of SSD/SSV documents, deterministic, for either version (types by the
        components' FMI version)
schema  validation against the vendored schemas, one folder per version (schema/ssp1, ssp2)

It stands on the host-side FMI layer (antenna_servo.fmi) and knows nothing of the servo or
the master: both the master (orchestrator) and the servo's package builder (servo_package)
build on it.
"""
