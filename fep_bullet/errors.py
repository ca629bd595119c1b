"""Errors a user can cause.

Every exception here carries one sentence that names the file, field or value at fault.  The command-line
interface prints that sentence and exits with code 2, without a traceback.
"""

from __future__ import annotations

import math

from controllers.errors import ParameterError as AgentParameterError

__all__ = ["FepBulletError", "URDFError", "PenFrameError", "InputError", "DataError", "ChecksumError",
           "RepertoireError", "ConfigError", "ParameterError", "PARAMETER_ERRORS", "USER_ERRORS",
           "is_count", "is_positive"]


class FepBulletError(Exception):
    """Base class of the errors a user can cause."""


class URDFError(FepBulletError):
    """A URDF file is missing, malformed, or describes an arm we cannot drive."""


class PenFrameError(URDFError):
    """The pen frame is unknown or ambiguous."""


class InputError(FepBulletError, ValueError):
    """An array passed to the API has the wrong shape or non-finite values."""


class DataError(FepBulletError):
    """A data-set file or folder is missing, truncated, corrupt or of the wrong layout."""


class ChecksumError(DataError):
    """A downloaded file does not match its published sha256."""


class RepertoireError(FepBulletError):
    """A repertoire file is damaged or was written by another format version."""


class ConfigError(FepBulletError, ValueError):
    """A configuration file or value is invalid."""


class ParameterError(FepBulletError, ValueError):
    """A setting of a world component (sim, canvas, env, run seed) has an invalid value."""


#: A setting refused by a world component or by an agent's (``controllers.errors.ParameterError``).
PARAMETER_ERRORS: tuple[type[BaseException], ...] = (ParameterError, AgentParameterError)

#: The exception types the CLI turns into a one-line message and exit code 2.
USER_ERRORS: tuple[type[BaseException], ...] = (FepBulletError, AgentParameterError)


def is_positive(value) -> bool:
    """Whether a setting is a finite number > 0, not a bool (the world's configs check theirs with it)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value > 0


def is_count(value, least: int = 1) -> bool:
    """Whether a setting is an integer (not a bool) >= ``least``."""
    return isinstance(value, int) and not isinstance(value, bool) and value >= least
