"""The host-side FMI layer: what every program here that loads an FMU stands on.

model_description  what an FMU declares (variables, units, dependencies, step constraint)
instance           an instance's life cycle on fmpy (the one place an FMU2Slave is made and freed)
archive            safe extraction of .fmu/.ssp archives into a bounded cache
steps              the step rule: declared constraints -> base step and per-block factors
units              SSP/FMI units (SI exponents, factor, offset)
tables             CSV columns with units, port maps (JSON/TOML)
names              SSP 1.0 and OSP namespaces and annotation names
errors             the layer's errors and exit codes
process            leaving the process when a thread is stuck in an FMU call

It imports neither antenna_servo.ssp nor antenna_servo.orchestrator: both build on it
(tests/test_layering.py checks the arrows).
"""
