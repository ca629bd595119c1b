"""Errors raised by the agent's components for invalid parameters, and the checks the configs share."""

import math

import numpy as np


class ParameterError(ValueError):
    """A parameter has an invalid value; the message names the field and the value."""


def is_int(value: object) -> bool:
    """True for a Python or numpy integer that is not a bool."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def _is_real(value: object) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


def check_number(name: str, value, integer: bool = False, minimum: float = 0.0, strict: bool = True) -> None:
    """Raise ``ParameterError`` naming ``name`` unless ``value`` is a finite number (an integer) above ``minimum``."""
    ok = is_int(value) if integer else _is_real(value) and math.isfinite(value)
    if not (ok and (value > minimum if strict else value >= minimum)):
        rel = ">" if strict else ">="
        kind = "an integer" if integer else "a finite number"
        raise ParameterError(f"{name} must be {kind} {rel} {minimum:g}, got {value!r}.")


def check_interval(name: str, value, low: float, high: float, open_low: bool = False,
                   open_high: bool = False) -> None:
    """Raise ``ParameterError`` naming ``name`` unless ``value`` is a number between ``low`` and ``high``."""
    ok = _is_real(value) and (low < value if open_low else low <= value)
    if not (ok and (value < high if open_high else value <= high)):
        raise ParameterError(f"{name} must be in {'(' if open_low else '['}{low:g}, {high:g}"
                             f"{')' if open_high else ']'}, got {value!r}.")
