"""Errors raised by the modeling core."""

__all__ = ['CoreError', 'MissingDependency']


class CoreError(ValueError):
    """
    Bad input to the modeling core: a shape, a non-finite value, a name, a step size.

    A subclass of ValueError, so callers may catch either.
    """


class MissingDependency(CoreError, ImportError):
    """
    An optional dependency of the core (scipy, for the adaptive methods) is not installed.

    Both a CoreError (the request cannot be served, like a bad name) and an ImportError.
    """
