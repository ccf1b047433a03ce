"""What is specific to the antenna servo, above the general master.

The master (`antenna_servo.orchestrator`) runs any SSP system and knows nothing of the servo; the
modules here know its signals, units and figures (Hill 1988, TDA 42-95): the Fig. 9 plot and run
summary, the encoder's counts, the limit-cycle signature, the loop measurements.  Studies and
validation build on them.
"""
