"""Where sklmotion's warnings point: at the user's line that called into the package.

A warning raised deep inside (a correction called by the reconstructor called by
``MotionTransfer.transfer``) would otherwise name a line of sklmotion's own, which tells
a user nothing. Private module.
"""

from __future__ import annotations

import os
import sys

__all__ = ["user_stacklevel"]

_PACKAGE = os.path.dirname(os.path.abspath(__file__)) + os.sep


def user_stacklevel() -> int:
    """The ``stacklevel`` for :func:`warnings.warn`, called in the function that warns,
    that names the first caller outside sklmotion (2 when that function's own caller
    is one)."""
    frame = sys._getframe(2)  # the caller of the function that warns
    level = 2
    while frame is not None and os.path.abspath(frame.f_code.co_filename).startswith(_PACKAGE):
        frame = frame.f_back
        level += 1
    return level
