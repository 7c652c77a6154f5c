"""The exceptions phevlab raises.

Every error of the library arrives as one of these, with the message the command line prints
after ``error:`` (without the command line's own context words such as "reading the route"),
and, where the library names them, the field path and the allowed range::

    try:
        phevlab.simulate("udds", soc0=1.5)
    except phevlab.InvalidInput as e:
        e.field   # 'soc0'
        e.range   # '[0.2583, 0.9500]'
"""

from __future__ import annotations

from typing import Optional

__all__ = [
    "PhevlabError",
    "InvalidInput",
    "ParseError",
    "FileError",
    "InfeasibleError",
    "ServiceError",
]


class PhevlabError(Exception):
    """Base class of every phevlab error.

    Attributes:
        message: the library's message (also ``str(e)``).
        field: the field path the error names (``"gamma"``, ``"body.mass"``,
            ``"speed_mps[3]"``), or None.
        range: the allowed interval it states, in the field's unit (``"[0, 1]"``,
            ``"(0, 2] s"``), or None.
        status: the HTTP status of a coordinator's refusal (ServiceError), or None.
    """

    def __init__(
        self,
        message: str,
        *,
        field: Optional[str] = None,
        range: Optional[str] = None,  # noqa: A002 - the attribute's name is the API
        status: Optional[int] = None,
    ) -> None:
        super().__init__(message)
        self.message = message
        self.field = field
        self.range = range
        self.status = status


class InvalidInput(PhevlabError, ValueError):
    """A value out of its range, an unknown name, a field that does not fit."""


class ParseError(InvalidInput):
    """Text that is not in its format (YAML or CSV syntax, a missing column); the message
    names the line and column."""


class FileError(PhevlabError, OSError):
    """A file that cannot be read or written."""


class InfeasibleError(PhevlabError):
    """A well-formed problem without a feasible answer (no trajectory from that SoC, a route
    the driver cannot finish)."""


class ServiceError(PhevlabError):
    """The coordinator refused a request (``status`` 4xx), failed (5xx) or could not be
    reached (``status`` None)."""
