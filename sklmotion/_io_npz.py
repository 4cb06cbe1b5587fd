"""Sequences as one ``.npz`` archive: ``vertices``, ``faces``, ``fps``, ``name`` (part of
:mod:`sklmotion.io`)."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from sklmotion._io_checks import (
    SequenceFormatError,
    check_faces,
    check_frames,
    fps_origin,
    resolve_fps,
)
from sklmotion.sequence import MeshSequence


def _check_npz_magic(path: Path) -> None:
    """A clear message for a file named .npz that is not a zip archive at all."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(8)
    except OSError as exc:
        raise SequenceFormatError(f"{path}: cannot read .npz archive ({exc})") from None
    if head.startswith((b"PK\x03\x04", b"PK\x05\x06")):
        return
    if not head:
        what = "it is empty (0 bytes)"
    elif head.startswith(b"\x93NUMPY"):
        what = "it is a single .npy array (np.save), not an .npz archive (np.savez)"
    else:
        what = f"it starts with {head!r}"
    raise SequenceFormatError(f"{path}: not an .npz archive (a zip of arrays as written by "
                              f"numpy.savez); {what}")


def load_npz(path: Path, fps: float | None, name: str | None) -> MeshSequence:
    _check_npz_magic(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {key: data[key] for key in data.files}
    except Exception as exc:  # zipfile.BadZipFile, ValueError (pickled object), OSError
        raise SequenceFormatError(f"{path}: cannot read .npz archive ({exc})") from None
    missing = [key for key in ("vertices", "faces") if key not in arrays]
    if missing:
        raise SequenceFormatError(f"{path}: the archive has no {' or '.join(missing)} array")
    vertices, faces = arrays["vertices"], arrays["faces"]
    if vertices.ndim != 3 or vertices.shape[2] != 3 or vertices.shape[0] == 0:
        raise SequenceFormatError(
            f"{path}: 'vertices' must have shape (n_frames >= 1, n_vertices, 3); got "
            f"{vertices.shape}")
    if not np.issubdtype(faces.dtype, np.integer):
        raise SequenceFormatError(f"{path}: 'faces' must be integers; got dtype {faces.dtype}")
    check_faces(faces.astype(np.int64), vertices.shape[1], str(path))
    check_frames(vertices, str(path))
    stored_name = str(arrays["name"]) if "name" in arrays else path.stem
    stored_fps = arrays["fps"].item() if "fps" in arrays else None
    return MeshSequence(
        vertices.astype(np.float64), faces.astype(np.int64),
        fps=resolve_fps(fps, stored_fps, path),
        name=name if name is not None else stored_name,
        metadata={"source": str(path), "fps_from": fps_origin(fps, stored_fps)},
    )


def npz_bytes(sequence: MeshSequence) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, vertices=sequence.vertices, faces=sequence.faces,
             fps=np.float64(sequence.fps), name=np.str_(sequence.name))
    return buf.getvalue()
