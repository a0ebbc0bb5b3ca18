"""Execution layer: the time law that turns a checked joint path into a motion a UR5 runs
(TOPP-RA within velocity and acceleration limits, a uniform stretch for the jerk limit, a
speed-and-separation bound near the human), and its export for a controller."""

from hatraj.execution.separation import SeparationProfile, separation_profile
from hatraj.execution.time_law import Motion, TimeLawError, time_law, timed_motion

__all__ = [
    "Motion",
    "SeparationProfile",
    "TimeLawError",
    "separation_profile",
    "time_law",
    "timed_motion",
]
