"""Exceptions shared by every layer.

``InputError`` is bad input from a user (unknown case, malformed spec, out-of-range tap...).
The CLI turns it into a one-line message and exit code 2; the HMI into an HTTP 4xx.
A diverged power flow is never an exception: it is a result with ``converged=False``.
"""


class GridResponderError(Exception):
    """Base class of every GridResponder error."""


class InputError(GridResponderError, ValueError):
    """Bad user input: the message names the problem in one line."""
