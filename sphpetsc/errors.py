"""Exceptions raised by sphpetsc."""

__all__ = ["InputError", "SolverError"]


class InputError(ValueError):
    """Bad user input: the message names the offending item (particle, parameter, name)."""


class SolverError(RuntimeError):
    """A solve diverged or produced non-finite values; the message says where and when."""
