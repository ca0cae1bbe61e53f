"""The package's own exceptions and warnings.

Every error a user can cause carries a short, stable ``code`` (the ``code``
column of ``issues.csv``) and a message that names what was received and what
to do about it. The command line prints ``str(error)`` on one line and never a
traceback for these.
"""

from __future__ import annotations

__all__ = [
    "ImageReadError",
    "InputError",
    "JointDetectionError",
    "NoHandFoundError",
    "UnknownNameError",
    "XrayJointsError",
    "XrayJointsWarning",
]


class XrayJointsError(Exception):
    """Base class of the package's errors.

    Parameters
    ----------
    message : str
        One line a person can act on.
    code : str, optional
        Stable short code, as in the ``code`` column of ``issues.csv``.
    path : str, optional
        The file the error is about; prefixed to the message.
    """

    default_code = "error"

    def __init__(self, message: str, *, code: str | None = None, path: str | None = None):
        self.message = message
        self.code = code or self.default_code
        self.path = path
        super().__init__(self.__str__())

    def __str__(self) -> str:
        return f"{self.path}: {self.message}" if self.path else self.message

    def with_path(self, path: str) -> XrayJointsError:
        """Return the same error naming `path`."""
        self.path = str(path)
        self.args = (self.__str__(),)
        return self


class InputError(XrayJointsError, ValueError):
    """A table, option or argument given by the user is not usable (exit code 2)."""

    default_code = "bad-input"


class UnknownNameError(InputError):
    """A finger, landmark or segment name that the schema does not know."""

    default_code = "unknown-name"


class ImageReadError(XrayJointsError):
    """An image file could not be read as a greyscale radiograph.

    Codes: ``unreadable``, ``empty-file``, ``no-pixel-data``, ``not-greyscale``,
    ``too-large``, ``multi-frame``, ``unsupported``, ``constant-image``,
    ``decoder-missing``, ``permission-denied``.
    """

    default_code = "unreadable"


class NoHandFoundError(XrayJointsError):
    """No hand could be found in the image."""

    default_code = "no-hand"


class JointDetectionError(XrayJointsError):
    """The joints of a digit could not be located."""

    default_code = "joints-not-found"


class XrayJointsWarning(UserWarning):
    """A doubtful but usable input or result."""
