"""Reading and writing mesh sequences: per-frame mesh folders, ``.npz`` and Blender ``.pc2``.

Three storage layouts are supported by :func:`load_sequence` and :func:`save_sequence`:

* **A folder of per-frame meshes** (``.obj``, ``.ply`` or ``.off``, one format per folder).
  Frames are ordered by a *natural* sort of the file names (``frame2`` before ``frame10``);
  hidden files (``.name``, e.g. macOS ``._frame_00000.obj``) are skipped. Names that are
  one prefix, a number and one suffix must number the frames without a gap or a repeat
  (a constant step, e.g. every other frame, is accepted), so a lost frame is named
  instead of becoming a jump in the motion.
  Vertex order is kept exactly as stored: OBJ files are parsed here (``v`` and ``f`` lines,
  tokens separated by any whitespace, a UTF-8 byte order mark ignored; texture/normal
  indices in ``f 1/2/3`` are ignored and never split a vertex; polygons are
  fan-triangulated), PLY and OFF files are read with trimesh with processing off.
  :func:`save_sequence` writes ``frame_00000.<ext>``, ``frame_00001.<ext>``, ... and a small
  sidecar ``sequence.json`` holding ``fps``, ``name`` and ``n_frames`` (the only place a
  folder can keep them). When loading, an explicit ``fps`` argument wins over the sidecar,
  and without either the frame rate is 25; a folder holding another number of frames than
  the sidecar's ``n_frames`` is refused, naming the missing frame numbers.
* **One ``.npz`` archive** with arrays ``vertices`` (n_frames, n_vertices, 3), ``faces``
  (n_faces, 3), ``fps`` (scalar) and ``name`` (string).
* **Blender's point cache ``.pc2``** (32-byte header ``'<12siiffi'``: ``b"POINTCACHE2\\0"``,
  version 1, vertex count, start frame, sampling, frame count; then float32 little-endian
  ``x, y, z`` per vertex per frame) **with the mesh as an OBJ beside it** (same stem,
  ``.obj``: the first frame and the faces), so Blender can play the motion on the mesh with
  a Mesh Cache modifier. The OBJ's first comment line records the frame rate, a hash of
  the ``.pc2`` it was saved with and the name (``# sklmotion fps=50 pc2=<hash> name=walk``):
  the two files are replaced one after the other, and a cache beside a mesh of another
  save (a save killed between the two renames) is refused on load instead of being read
  with the wrong frame rate. The vertices are stored as float32.

Number formats: OBJ and OFF coordinates are printed with ``%.17g`` and PLY is written as
binary little-endian float64, so these round trips are exact in float64; ``.npz`` is exact;
``.pc2`` is exact to float32 (the loaded vertices equal the float32-cast input).

Every problem found while loading raises :class:`SequenceFormatError` (a ``ValueError``)
naming the file and, where it applies, the frame index; a missing path raises
``FileNotFoundError``. Saving writes into a temporary file or folder next to the target and
moves it into place with :func:`os.replace`, so a failure never leaves a partial file; an
existing target is only replaced with ``overwrite=True`` (``FileExistsError`` otherwise).
A killed process cannot remove its temporary files (``.<name>.<8 characters>.tmp``): the
next save to the same place removes those older than the current run.
:func:`check_sequence_target` raises, before any work, what a save would raise.

Body parts: :func:`read_labels` reads painted part labels (one per vertex or face, from
``.npy``, ``.npz``, ``.json`` or text); :func:`save_segmentation` and
:func:`load_segmentation` write and read the segmentation file ``sklmotion fit`` takes
(``{"n_vertices": ..., "parents": {...}, "curves": {limb: [parent-side loop, child-side
loop]}}``, or painted ``"labels"``).
"""

from __future__ import annotations

import os
import sys
import types
from pathlib import Path

import numpy as np

from sklmotion import _io_atomic
from sklmotion._io_atomic import (
    SIDECAR_NAME,
    atomic_write,
    check_file_target,
    check_folder_target,
    write_bytes_atomic,
)
from sklmotion._io_checks import (
    SequenceFormatError,
    check_finite_vertices,
    fps_origin,
    resolve_fps,
)
from sklmotion._io_folder import load_folder, natural_sort_key, save_folder
from sklmotion._io_mesh import FRAME_WRITERS, MESH_SUFFIXES, obj_bytes, ply_bytes, read_mesh
from sklmotion._io_npz import load_npz, npz_bytes
from sklmotion._io_pc2 import load_pc2, save_pc2
from sklmotion._io_segmentation import (
    load_segmentation,
    read_labels,
    save_segmentation,
    segmentation_from_spec,
)
from sklmotion.sequence import MeshSequence

__all__ = ["load_sequence", "save_sequence", "read_mesh", "natural_sort_key",
           "check_sequence_target", "check_file_target", "atomic_write",
           "SequenceFormatError", "MESH_SUFFIXES", "SIDECAR_NAME", "read_labels",
           "save_segmentation", "load_segmentation", "segmentation_from_spec"]

# Each format and the atomic writes live in a private module (_io_mesh: one mesh file;
# _io_folder: folders of frames; _io_npz; _io_pc2; _io_atomic: atomic writes, overwrite
# protection, clean-up after killed saves; _io_checks: the error and the checks every
# loader makes); this module dispatches on the path. The frame writers and byte encoders
# stay reachable here (sklmotion.io._WRITERS, _obj_bytes, _ply_bytes) for the callers
# that build or patch frame files.
_WRITERS, _obj_bytes, _ply_bytes = FRAME_WRITERS, obj_bytes, ply_bytes
SequenceFormatError.__module__ = __name__  # how users name it in `except` and tracebacks

_FORMATS = ("obj", "ply", "off", "npz", "pc2")


def load_sequence(
    path: str | os.PathLike, fps: float | None = None, name: str | None = None
) -> MeshSequence:
    """Load a mesh sequence from a folder of frames, an ``.npz`` or a Blender ``.pc2``.

    Parameters
    ----------
    path : str or path-like
        A folder of per-frame ``.obj``/``.ply``/``.off`` files (natural sort of the names),
        an ``.npz`` archive, a ``.pc2`` point cache (with its ``.obj`` of the same stem
        beside it), or a single mesh file (a one-frame sequence).
    fps : float, optional
        Frame rate; overrides the stored one (folder sidecar, npz ``fps``, pc2's OBJ
        comment). Without either, 25: ``metadata["fps_from"]`` says which applied
        (``"argument"``, ``"file"`` or ``"default"``), so a caller can tell an assumed
        frame rate from a stored one (frames exported by a capture tool store none).
    name : str, optional
        Sequence name; default the stored name, else the folder or file stem.

    Returns
    -------
    MeshSequence

    Raises
    ------
    FileNotFoundError
        ``path`` does not exist.
    SequenceFormatError
        A malformed file, naming the file and frame: unreadable file, no mesh files, vertex
        count or faces differing from frame 0, non-finite vertex, face index out of range,
        bad ``.pc2`` header or size, missing OBJ beside a ``.pc2``.

    Examples
    --------
    >>> import tempfile, os, numpy as np
    >>> from sklmotion.sequence import MeshSequence
    >>> seq = MeshSequence(np.random.default_rng(0).normal(size=(3, 4, 3)),
    ...                    np.array([[0, 1, 2], [0, 2, 3]]), fps=50, name="demo")
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     _ = save_sequence(seq, os.path.join(tmp, "demo"))  # frame_00000.obj, ...
    ...     back = load_sequence(os.path.join(tmp, "demo"))
    >>> back
    MeshSequence(name='demo', n_frames=3, n_vertices=4, n_faces=2, fps=50)
    >>> bool(np.array_equal(back.vertices, seq.vertices))
    True
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no such file or folder: {path}")
    if path.is_dir():
        return load_folder(path, fps, name)
    suffix = path.suffix.lower()
    if suffix == ".npz":
        return load_npz(path, fps, name)
    if suffix == ".pc2":
        return load_pc2(path, fps, name)
    if suffix in MESH_SUFFIXES:
        vertices, faces = read_mesh(path)
        check_finite_vertices(vertices, f"{path} (frame 0)")
        return MeshSequence(vertices[None], faces, fps=resolve_fps(fps, None, path),
                            name=name if name is not None else path.stem,
                            metadata={"source": str(path), "fps_from": fps_origin(fps, None)})
    raise SequenceFormatError(
        f"{path}: unknown sequence format {suffix!r}; expected a folder of "
        f"{'/'.join(MESH_SUFFIXES)} files, .npz or .pc2")


def _infer_format(path: Path, format: str | None) -> str:
    suffix = path.suffix.lower().lstrip(".")
    if format is not None:
        fmt = str(format).lower().lstrip(".")
        if fmt not in _FORMATS:
            raise ValueError(f"format must be one of {_FORMATS}; got {format!r}")
        if fmt in ("npz", "pc2") and suffix and suffix != fmt:
            raise ValueError(f"format={format!r} does not match the suffix of {path}")
        if fmt in ("obj", "ply", "off") and suffix in ("npz", "pc2"):
            raise ValueError(f"format={format!r} writes a folder; {path} names a .{suffix} file")
        return fmt
    if suffix in ("npz", "pc2"):
        return suffix
    if suffix in ("obj", "ply", "off"):
        raise ValueError(
            f"{path}: a sequence is saved as a folder of frames, not one .{suffix} file; give "
            f"a folder path and format={suffix!r}")
    return "obj"


def check_sequence_target(
    path: str | os.PathLike, overwrite: bool = False, format: str | None = None
) -> Path:
    """Raise the error :func:`save_sequence` would raise for ``path``, before any work.

    Checks the format, that the folder to write in exists and is writable, and that no
    existing file or folder would be replaced without ``overwrite`` (for a ``.pc2``, the
    ``.obj`` beside it too; for a sequence folder, that it holds no files of the user's).
    A command calls it for every output before computing anything.

    Returns
    -------
    Path
        The path :func:`save_sequence` will write (``.npz``/``.pc2`` appended when the
        format is given and the path has no suffix).

    Examples
    --------
    >>> import tempfile, os
    >>> check_sequence_target(os.path.join(tempfile.mkdtemp(), "walk"), format="pc2").name
    'walk.pc2'
    >>> check_sequence_target("/no/such/folder/walk.npz")
    Traceback (most recent call last):
    ...
    FileNotFoundError: folder /no/such/folder does not exist (writing /no/such/folder/walk.npz)
    """
    path = Path(path)
    fmt = _infer_format(path, format)
    if fmt in ("npz", "pc2") and not path.suffix:
        path = path.with_suffix(f".{fmt}")
    if fmt == "npz":
        check_file_target(path, overwrite)
    elif fmt == "pc2":
        check_file_target(path, overwrite)
        check_file_target(path.with_suffix(".obj"), overwrite)
    else:
        check_folder_target(path, overwrite)
    return path


def save_sequence(
    sequence: MeshSequence,
    path: str | os.PathLike,
    overwrite: bool = False,
    format: str | None = None,
) -> Path:
    """Save a mesh sequence as a folder of frames, an ``.npz`` or a Blender ``.pc2`` + OBJ.

    Parameters
    ----------
    sequence : MeshSequence
    path : str or path-like
        ``*.npz`` or ``*.pc2`` for those formats (a ``.pc2`` also writes ``<stem>.obj``
        beside it); any other path is a folder that receives ``frame_00000.<ext>``, ... and
        ``sequence.json`` (``fps``, ``name``).
    overwrite : bool, default=False
        Replace an existing file or a non-empty folder. A folder is only replaced when it
        holds nothing but files this function writes (``frame_<digits>.obj|ply|off`` and
        ``sequence.json``); other files are never deleted. An existing empty folder is
        filled without ``overwrite``.
    format : {"obj", "ply", "off", "npz", "pc2"}, optional
        Default: from the suffix of ``path``; folders default to ``"obj"``. With
        ``"npz"``/``"pc2"`` and a path without suffix, the suffix is appended.

    Returns
    -------
    Path
        The written file (``.npz``/``.pc2``) or folder.

    Raises
    ------
    FileExistsError
        The target exists and ``overwrite`` is False (or the folder holds foreign files).
    FileNotFoundError
        The parent folder of ``path`` does not exist.
    ValueError
        A bad ``format``, or a non-finite vertex (named by frame), which no loader accepts.

    Examples
    --------
    >>> import tempfile, os, numpy as np
    >>> from sklmotion.sequence import MeshSequence
    >>> seq = MeshSequence(np.zeros((2, 3, 3)), np.array([[0, 1, 2]]))
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     out = save_sequence(seq, os.path.join(tmp, "walk.pc2"))
    ...     sorted(os.listdir(tmp)), out.stat().st_size == 32 + 12 * 2 * 3
    (['walk.obj', 'walk.pc2'], True)
    """
    if not isinstance(sequence, MeshSequence):
        raise TypeError(f"sequence must be a MeshSequence; got {type(sequence).__name__}")
    path = Path(path)
    fmt = _infer_format(path, format)
    bad = ~np.isfinite(sequence.vertices)
    if bad.any():
        frame, vertex = (int(k) for k in np.argwhere(bad.any(axis=-1))[0])
        raise ValueError(f"sequence {sequence.name!r}, frame {frame}: vertex {vertex} is not "
                         f"finite (NaN or inf); refusing to write {path}")
    if fmt in ("npz", "pc2") and not path.suffix:
        path = path.with_suffix(f".{fmt}")  # so that load_sequence recognises the file
    check_sequence_target(path, overwrite, fmt)
    if fmt == "npz":
        write_bytes_atomic(path, npz_bytes(sequence), overwrite)
    elif fmt == "pc2":
        save_pc2(sequence, path, overwrite)
    else:
        save_folder(sequence, path, fmt, overwrite)
    return path


class _IOModule(types.ModuleType):
    """``sklmotion.io`` with ``_RUN_STARTED`` (the time before which temporary files count
    as left by killed runs) read from and written to the module that cleans them up, so
    setting ``sklmotion.io._RUN_STARTED`` (as a test simulating a later run does) still
    takes effect."""

    @property
    def _RUN_STARTED(self) -> float:
        return _io_atomic.RUN_STARTED

    @_RUN_STARTED.setter
    def _RUN_STARTED(self, value: float) -> None:
        _io_atomic.RUN_STARTED = value


sys.modules[__name__].__class__ = _IOModule
