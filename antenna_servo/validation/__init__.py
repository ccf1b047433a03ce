"""Validation of the co-simulated 70-m antenna axis servo against the paper and a monolithic reference.

A client of the block physics (fmus/*) and of the built FMUs; neither of them
imports anything from here.  `python -m antenna_servo.validation --out results/validation`
writes the report.
"""
