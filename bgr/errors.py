"""The one base class of user errors: what `bgr` reports as `bgr: error: ...` (exit 2) instead of a traceback.

Every error a user can cause (a bad flag value, a missing or malformed file, a foreign checkpoint, an
output path that is in the way) derives from BgrError; anything else that escapes a command is a bug.
The subclasses also derive from the builtin type callers caught before (ValueError, FileNotFoundError, ...).
"""

from __future__ import annotations


class BgrError(Exception):
    """A user error: the message says what is wrong, where, and what was expected."""


class UsageError(BgrError, ValueError):
    """A flag or argument value that is malformed, out of range, or does not apply."""


class MissingFileError(BgrError, FileNotFoundError):
    """A file or folder the user named (or a shipped one the request needs) does not exist."""


class FileFormatError(BgrError, ValueError):
    """A file the user named (or a run folder's own file) exists but does not hold what was expected."""


class OutputConflict(BgrError, FileExistsError):
    """An output path that cannot be written: a file where a folder is expected, or the reverse."""
