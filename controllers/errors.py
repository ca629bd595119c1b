"""Errors raised by the agent's components for invalid parameters."""


class ParameterError(ValueError):
    """A parameter has an invalid value; the message names the field and the value."""
