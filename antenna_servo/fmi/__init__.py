"""The host-side FMI layer: what every program here that loads an FMU stands on.

model_description  what an FMU declares, FMI 2.0 or 3.0 (variables, units, dependencies, step
                   constraint, co-simulation capabilities)
slave              the version-neutral slave contract the master uses, and named statuses
instance           its FMI 2.0 binding (the one place an FMU2Slave is made and freed)
fmi3_instance      its FMI 3.0 binding (the one place an FMU3Slave is made and freed)
slaves             the factory: the binding of an FMU's fmiVersion
archive            safe extraction of .fmu/.ssp archives into a bounded cache
steps              the step rule: declared constraints -> base step and per-block factors
units              SSP/FMI units (SI exponents, factor, offset)
tables             CSV columns with units, port maps (JSON/TOML)
names              SSP 1.0 and OSP namespaces and annotation names
errors             the layer's errors and exit codes
process            leaving the process when a thread is stuck in an FMU call

It imports nothing else of antenna_servo (ssp, servo_package, orchestrator build on it)
(tests/test_layering.py checks the arrows).
"""
