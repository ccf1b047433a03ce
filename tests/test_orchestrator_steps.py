"""Step negotiation: the base step and each block's factor from declared constraints."""
from fractions import Fraction

import pytest

from antenna_servo.fmi.errors import StepError
from antenna_servo.fmi.steps import halve, negotiate

SERVO = {"controller": ("sampled", 0.05, "sample_period"), "dac": ("memoryless", None, None),
         "amplifier": ("continuous", 0.001, "max_step"), "valve": ("continuous", 0.001, "max_step")}
SOURCES = {"controller": {"valve"}, "dac": {"controller"}, "amplifier": {"dac"}, "valve": {"amplifier"}}


def test_servo_schedule():
    plan = negotiate(SERVO, SOURCES)
    assert plan.base == Fraction(1, 1000)
    assert {n: b.factor for n, b in plan.blocks.items()} == \
        {"controller": 50, "dac": 50, "amplifier": 1, "valve": 1}
    assert plan.hyperperiod == 50


def test_base_step_divides_the_period_when_the_limit_does_not():
    # 1.5 ms does not divide 50 ms: the largest step <= 1.5 ms that does is 50/34 ms
    plan = negotiate({"c": ("sampled", 0.05, None), "p": ("continuous", 0.0015, None)})
    assert plan.base == Fraction(1, 20) / 34
    assert plan.base <= Fraction(3, 2000) and (Fraction(1, 20) / plan.base).denominator == 1
    assert plan.blocks["p"].factor == 1 and plan.blocks["c"].factor == 34


def test_two_sample_periods_use_their_gcd():
    plan = negotiate({"a": ("sampled", 0.05, None), "b": ("sampled", 0.02, None),
                      "p": ("continuous", 0.003, None)})
    # gcd(50, 20) ms = 10 ms; 10/4 = 2.5 ms is the largest divisor <= 3 ms
    assert plan.base == Fraction(1, 400)
    assert plan.blocks["a"].factor == 20 and plan.blocks["b"].factor == 8
    assert plan.hyperperiod == 40


def test_slow_continuous_block_steps_at_a_multiple_that_hits_every_sample():
    plan = negotiate({"c": ("sampled", 0.05, None), "fast": ("continuous", 0.001, None),
                      "slow": ("continuous", 0.004, None)})
    # 4 ms does not divide 50 ms; 2 ms (factor 2) is the largest that does
    assert plan.blocks["slow"].factor == 2
    assert 50 % plan.blocks["slow"].factor == 0


def test_without_sampled_blocks_the_smallest_limit_wins():
    plan = negotiate({"a": ("continuous", 0.002, None), "b": ("continuous", 0.0005, None)})
    assert plan.base == Fraction(1, 2000)
    assert plan.blocks["a"].factor == 4


def test_forced_step_accepted_when_it_meets_every_constraint():
    plan = negotiate(SERVO, SOURCES, step=0.0005)
    assert plan.forced and plan.base == Fraction(1, 2000)
    assert plan.blocks["controller"].factor == 100
    # the continuous blocks get the step asked for, not the largest their limit allows
    assert plan.blocks["amplifier"].factor == plan.blocks["valve"].factor == 1
    assert plan.step_of("amplifier") == 0.0005
    assert "the step asked for (--step)" in plan.describe()


def test_a_fine_forced_step_is_the_continuous_blocks_step():
    """--step 62.5 us is a converged run, not the default one in disguise."""
    plan = negotiate(SERVO, SOURCES, step=0.0000625)
    assert {n: plan.step_of(n) for n in ("amplifier", "valve")} == \
        {"amplifier": 0.0000625, "valve": 0.0000625}
    assert plan.step_of("controller") == 0.05


def test_forced_step_above_a_limit_is_refused_with_the_reason():
    with pytest.raises(StepError, match=r"exceeds amplifier's largest accurate step 1 ms \(max_step\)"):
        negotiate(SERVO, SOURCES, step=0.002)


def test_forced_step_that_does_not_divide_the_period_is_refused():
    with pytest.raises(StepError, match=r"does not divide controller's sample period 50 ms"):
        negotiate(SERVO, SOURCES, step=0.0003)


def test_uniform_schedule_steps_everything_at_the_base_step():
    plan = negotiate(SERVO, SOURCES, uniform=True)
    assert all(b.factor == 1 for b in plan.blocks.values())


def test_memoryless_block_fed_by_a_system_input_runs_at_the_base_step():
    plan = negotiate(SERVO, {**SOURCES, "dac": {""}})
    assert plan.blocks["dac"].factor == 1


def test_halved_plan_keeps_sample_periods_and_halves_continuous_steps():
    plan = negotiate(SERVO, SOURCES)
    h = halve(plan)
    assert h.base == plan.base / 2
    assert h.base * h.blocks["controller"].factor == Fraction(1, 20)
    assert h.base * h.blocks["dac"].factor == Fraction(1, 20)
    assert h.base * h.blocks["valve"].factor == Fraction(1, 2000)


def test_describe_lists_every_block_with_constraint_and_step():
    text = negotiate(SERVO, SOURCES).describe()
    assert "controller  sampled, period 50 ms (sample_period)" in text
    assert "memoryless (follows controller)" in text
    assert "schedule repeats every 50 base steps" in text
