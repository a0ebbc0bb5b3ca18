"""The call's clock: deadline tests and per-stage timing."""

import time

import pytest

from hatraj.planner.clock import Clock


def test_no_deadline_never_expires_and_stages_add_up():
    clock = Clock(0)
    assert not clock.bounded and not clock.expired() and clock.test() is None
    a, b = {}, {}
    with clock.stage("sampling", [a, b]):
        time.sleep(0.02)
    with clock.stage("sampling", [a]):
        time.sleep(0.01)
    assert 10 <= b["sampling"] < a["sampling"]  # the shared stage split in halves
    assert a["sampling"] == pytest.approx(b["sampling"] + 10, abs=8)
    assert clock.cut == ""


def test_a_deadline_expires_names_its_stage_and_keeps_a_reserve():
    clock = Clock(30)
    assert clock.bounded and not clock.expired()
    assert clock.expired(reserve_ms=30) and clock.test(30)()
    t = {}
    with clock.stage("checks", [t]):
        time.sleep(0.04)
    assert clock.expired() and clock.left_s() == 0.0 and clock.cut == "checks"
    with pytest.raises(ValueError, match="deadline_ms"):
        Clock(-1)
