"""What every sequence loader checks: the error it raises, finite vertices, faces in
range, and where the frame rate comes from (part of :mod:`sklmotion.io`)."""

from __future__ import annotations

import numpy as np

DEFAULT_FPS = 25.0


class SequenceFormatError(ValueError):
    """A sequence file or folder is malformed; the message names the file and frame."""


def check_finite_vertices(vertices: np.ndarray, where: str) -> None:
    bad = ~np.isfinite(vertices)
    if bad.any():
        vertex = int(np.argwhere(bad.any(axis=-1))[0][0])
        raise SequenceFormatError(f"{where}: vertex {vertex} is not finite (NaN or inf)")


def check_faces(faces: np.ndarray, n_vertices: int, where: str) -> None:
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise SequenceFormatError(f"{where}: faces must be triangles; got shape {faces.shape}")
    if faces.size and (faces.min() < 0 or faces.max() >= n_vertices):
        bad = int(np.argwhere((faces < 0) | (faces >= n_vertices))[0][0])
        raise SequenceFormatError(
            f"{where}: face {bad} {faces[bad].tolist()} has a vertex index out of range "
            f"[0, {n_vertices - 1}]"
        )


def check_frames(vertices: np.ndarray, where: str) -> None:
    bad = ~np.isfinite(vertices)
    if bad.any():
        frame, vertex = (int(k) for k in np.argwhere(bad.any(axis=-1))[0])
        raise SequenceFormatError(f"{where} (frame {frame}): vertex {vertex} is not finite")


def fps_origin(fps: float | None, stored) -> str:
    """Where :func:`resolve_fps` takes the frame rate from (``metadata["fps_from"]``)."""
    return "argument" if fps is not None else "file" if stored is not None else "default"


def resolve_fps(fps: float | None, stored, where) -> float:
    if fps is not None:
        value, origin = fps, "the fps argument"
    elif stored is not None:
        value, origin = stored, str(where)
    else:
        return DEFAULT_FPS
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise SequenceFormatError(f"{origin}: fps must be a number; got {value!r}") from None
    if not (np.isfinite(value) and value > 0):
        raise SequenceFormatError(f"{origin}: fps must be a positive number; got {value!r}")
    return value
