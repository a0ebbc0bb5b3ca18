"""Shared fixtures of the planner tests."""

import numpy as np
import pytest


@pytest.fixture
def time_law_refusing_first(monkeypatch):
    """The stages' time law refuses the first path it is given (as a spline leaving the
    checked path's clearance would) and times every later one: returns the list of the
    paths it was given, in order."""
    import hatraj.planner.stages as stages  # the stages time the candidates

    real, seen = stages.timed_motion, []

    def refuse_first(collision_, path, *args, **kwargs):
        seen.append(np.array(path))
        if len(seen) == 1:
            return None, "the timed motion leaves the checked path's clearance"
        return real(collision_, path, *args, **kwargs)

    monkeypatch.setattr(stages, "timed_motion", refuse_first)
    return seen
