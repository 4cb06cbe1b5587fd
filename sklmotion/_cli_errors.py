"""Errors of the ``sklmotion`` command line, shared by its commands (see :mod:`sklmotion.cli`)."""

from __future__ import annotations

import re

__all__ = ["UsageError", "USER_ERRORS", "check_can_draw", "as_options"]


class UsageError(Exception):
    """A mistake in how the command was called (exit code 2)."""


#: Errors that are the user's to fix (exit code 2, one line): bad arguments, missing or
#: malformed inputs (``SequenceFormatError``, ``ModelFileError`` and the estimators'
#: validation are ``ValueError``\ s), outputs that exist or cannot be written.
USER_ERRORS = (UsageError, ValueError, FileNotFoundError, FileExistsError,
               IsADirectoryError, NotADirectoryError, PermissionError)


def check_can_draw(what: str) -> None:
    """Refuse, before any work, a picture when matplotlib (the 'plot' extra) is missing."""
    import importlib.util

    if importlib.util.find_spec("matplotlib") is None:
        raise UsageError(f"{what} draws pictures, which needs matplotlib (the optional "
                         "'plot' extra): pip install 'sklmotion[plot]'")


def as_options(message: str) -> str:
    """An error of :mod:`sklmotion.io` in the command line's words (options, not keywords)."""
    message = message.replace("pass overwrite=True", "pass --overwrite")
    return re.sub(r"format='(\w+)'", r"--format \1", message)

