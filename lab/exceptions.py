"""Errors the lab raises for bad input.

Every error names what is wrong and what is allowed, in one line, so that the CLI can
print it as it is and the browser can show it without a traceback.
"""

from __future__ import annotations


class LabError(Exception):
    """Base class of every error the lab raises on purpose."""


class RobotLoadError(LabError):
    """A robot name is unknown or its URDF does not load."""


class LessonError(LabError):
    """A lesson is unknown, or a preset has a bad field or value."""


class InvalidGain(LabError):
    """A gain is negative, not finite, or has the wrong number of joints."""


class ConfigError(LabError):
    """A simulation setting (dt, duration, torque limit, ...) is out of range."""
