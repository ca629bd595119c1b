"""Errors raised by the agent's components for invalid parameters, and the one integer test."""

import numpy as np


class ParameterError(ValueError):
    """A parameter has an invalid value; the message names the field and the value."""


def is_int(value: object) -> bool:
    """True for a Python or numpy integer that is not a bool."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))
