"""Errors of the friction identification."""


class IdentificationError(ValueError):
    """The data cannot give the friction parameters; the message says what is missing."""
