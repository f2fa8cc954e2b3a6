"""Errors aptmd raises for problems a user can fix.

The CLI turns every ``AptmdError`` into one ``Error: ...`` line on stderr and exit status 1.
Each class also subclasses the matching built-in, so library users can catch either.
"""

from __future__ import annotations


class AptmdError(Exception):
    """A problem with the user's input, configuration or environment (not a bug in aptmd)."""


class ConfigError(AptmdError, ValueError):
    """A campaign file that breaks the contract: names file, dotted key, value, rule and fix."""


class DataError(AptmdError, ValueError):
    """A recording or stored run that cannot be read honestly (corrupt, NaN, bad time column...)."""


class UnknownFormatError(DataError):
    """A file whose format aptmd does not recognise."""


class RunExistsError(AptmdError, FileExistsError):
    """A raw run already exists and the user did not ask for a replace."""


class HardwareError(AptmdError, RuntimeError):
    """The NI-DAQmx driver or device is missing, or refused the configuration."""


class StageError(AptmdError, RuntimeError):
    """A pipeline stage cannot proceed (missing input from an earlier stage, lock held...)."""
