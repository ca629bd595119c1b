"""Errors raised by the agent's components for invalid parameters, and the checks the configs share."""

import math

import numpy as np


class ParameterError(ValueError):
    """A parameter has an invalid value; the message names the field and the value."""


def is_int(value: object) -> bool:
    """True for a Python or numpy integer that is not a bool."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def check_number(name: str, value, integer: bool = False, minimum: float = 0.0, strict: bool = True) -> None:
    """Raise ``ParameterError`` naming ``name`` unless ``value`` is a finite number (an integer) above ``minimum``."""
    if integer:
        ok = is_int(value)
    else:
        ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    ok = ok and (value > minimum if strict else value >= minimum)
    if not ok:
        rel = ">" if strict else ">="
        kind = "an integer" if integer else "a finite number"
        raise ParameterError(f"{name} must be {kind} {rel} {minimum:g}, got {value!r}.")
