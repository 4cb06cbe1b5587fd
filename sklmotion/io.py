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
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import re
import shutil
import struct
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from sklmotion.sequence import MeshSequence

__all__ = ["load_sequence", "save_sequence", "read_mesh", "natural_sort_key",
           "check_sequence_target", "check_file_target", "atomic_write",
           "SequenceFormatError", "MESH_SUFFIXES", "SIDECAR_NAME"]

#: Per-frame mesh file suffixes a sequence folder may hold.
MESH_SUFFIXES = (".obj", ".ply", ".off")
#: Name of the sidecar file holding ``fps`` and ``name`` in a sequence folder.
SIDECAR_NAME = "sequence.json"
DEFAULT_FPS = 25.0
# Temporary files of saves older than this are leftovers of killed runs (see
# _clean_stale_temps); newer ones may belong to a save in progress.
_RUN_STARTED = time.time()

_PC2_HEADER = struct.Struct("<12siiffi")
_PC2_MAGIC = b"POINTCACHE2\0"
_PC2_DIGEST_CHARS = 16  # 64 bits of sha256: tells two saves apart, not a security check
_FORMATS = ("obj", "ply", "off", "npz", "pc2")
_FRAME_FILE = re.compile(r"frame_\d+\.(obj|ply|off)")
_FRAME_NUMBER = re.compile(r"frame_(\d+)\.(?:obj|ply|off)", re.IGNORECASE)


class SequenceFormatError(ValueError):
    """A sequence file or folder is malformed; the message names the file and frame."""


# ----------------------------------------------------------------------------- helpers


def natural_sort_key(name: str) -> list:
    """Sort key that orders digit runs by value: ``frame2`` before ``frame10``.

    Examples
    --------
    >>> sorted(["f10.obj", "f2.obj", "f1.obj"], key=natural_sort_key)
    ['f1.obj', 'f2.obj', 'f10.obj']
    """
    # re.split with a capture group alternates text, number, text, ... so the key's
    # positions always compare like types.
    return [int(tok) if i % 2 else tok.lower() for i, tok in enumerate(re.split(r"(\d+)", name))]


def _check_finite(vertices: np.ndarray, where: str) -> None:
    bad = ~np.isfinite(vertices)
    if bad.any():
        vertex = int(np.argwhere(bad.any(axis=-1))[0][0])
        raise SequenceFormatError(f"{where}: vertex {vertex} is not finite (NaN or inf)")


def _check_faces(faces: np.ndarray, n_vertices: int, where: str) -> None:
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise SequenceFormatError(f"{where}: faces must be triangles; got shape {faces.shape}")
    if faces.size and (faces.min() < 0 or faces.max() >= n_vertices):
        bad = int(np.argwhere((faces < 0) | (faces >= n_vertices))[0][0])
        raise SequenceFormatError(
            f"{where}: face {bad} {faces[bad].tolist()} has a vertex index out of range "
            f"[0, {n_vertices - 1}]"
        )


# ----------------------------------------------------------------------------- mesh files


def _read_obj(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and triangles of an OBJ file, in file order (``v``/``f`` lines only).

    Tokens are separated by any whitespace (spaces, tabs); a UTF-8 byte order mark is
    ignored.
    """
    try:
        text = path.read_text(encoding="utf-8-sig", errors="strict")
    except (OSError, UnicodeDecodeError) as exc:
        raise SequenceFormatError(f"{path}: cannot read OBJ file ({exc})") from None
    coords: list[list[str]] = []
    faces: list[tuple[int, int, int]] = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "v":
            if len(parts) < 4:
                raise SequenceFormatError(f"{path}, line {lineno}: vertex needs x y z: {line!r}")
            coords.append(parts[1:4])
        elif parts[0] == "f":
            try:
                idx = [int(tok.split("/", 1)[0]) for tok in parts[1:]]
            except ValueError:
                raise SequenceFormatError(
                    f"{path}, line {lineno}: malformed face {line!r}") from None
            if len(idx) < 3:
                raise SequenceFormatError(
                    f"{path}, line {lineno}: face needs at least 3 vertices: {line!r}")
            n_seen = len(coords)
            # OBJ indices are 1-based; negative ones count back from the last vertex read.
            idx = [i - 1 if i > 0 else n_seen + i if i < 0 else -(2**40) for i in idx]
            if min(idx) < 0:
                raise SequenceFormatError(
                    f"{path}, line {lineno}: face {line.strip()!r} has a vertex index out of "
                    f"range (0 is not a valid OBJ index; negative indices count back)")
            faces.extend((idx[0], idx[k], idx[k + 1]) for k in range(1, len(idx) - 1))
    try:
        vertices = np.array(coords, dtype=np.float64).reshape(-1, 3)
    except ValueError:
        raise SequenceFormatError(_bad_coordinate(path, text)) from None
    return vertices, np.array(faces, dtype=np.int64).reshape(-1, 3)


def _bad_coordinate(path: Path, text: str) -> str:
    """The message naming the first ``v`` line of ``text`` with a coordinate that is not a
    number (e.g. a decimal comma)."""
    for lineno, line in enumerate(text.splitlines(), start=1):
        parts = line.split()
        if parts and parts[0] == "v":
            for token in parts[1:4]:
                try:
                    float(token)
                except ValueError:
                    return (f"{path}, line {lineno}: vertex coordinate {token!r} is not a "
                            f"number: {line.strip()!r}")
    return f"{path}: a vertex coordinate is not a number"


def _read_trimesh(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and faces of a PLY/OFF file via trimesh, with processing (reordering) off."""
    import trimesh

    try:
        mesh = trimesh.load(str(path), force="mesh", process=False)
        vertices = np.asarray(mesh.vertices, dtype=np.float64)
        faces = np.asarray(getattr(mesh, "faces", np.empty((0, 3))), dtype=np.int64)
    except Exception as exc:  # trimesh raises many types (IndexError, KeyError, ...)
        raise SequenceFormatError(f"{path}: cannot read mesh file ({exc})") from None
    return vertices, faces.reshape(-1, 3) if faces.size == 0 else faces  # no-face files


def read_mesh(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """Vertices ``(n_vertices, 3)`` and triangles ``(n_faces, 3)`` of one OBJ/PLY/OFF file.

    Vertex order is the file's. Raises :class:`SequenceFormatError` naming the file when it
    cannot be read, has no vertices, has non-finite vertices or out-of-range face indices.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"mesh file not found: {path}")
    suffix = path.suffix.lower()
    if suffix == ".obj":
        vertices, faces = _read_obj(path)
    elif suffix in (".ply", ".off"):
        vertices, faces = _read_trimesh(path)
    else:
        raise SequenceFormatError(
            f"{path}: unsupported mesh format {suffix!r}; expected one of {MESH_SUFFIXES}")
    if len(vertices) == 0:
        raise SequenceFormatError(f"{path}: no vertices found (empty or not a mesh file)")
    _check_faces(faces, len(vertices), str(path))
    return vertices, faces


def _rows(fmt: str, array: np.ndarray) -> str:
    """``fmt`` (one row, ending in a newline) applied to every row of ``array``."""
    return (fmt * len(array)) % tuple(array.ravel().tolist())


def _obj_bytes(vertices: np.ndarray, faces: np.ndarray, comment: str = "") -> bytes:
    header = f"# {comment}\n" if comment else ""
    text = (header + _rows("v %.17g %.17g %.17g\n", vertices)
            + _rows("f %d %d %d\n", faces + 1))
    return text.encode("ascii")


def _off_bytes(vertices: np.ndarray, faces: np.ndarray) -> bytes:
    text = (f"OFF\n{len(vertices)} {len(faces)} 0\n" + _rows("%.17g %.17g %.17g\n", vertices)
            + _rows("3 %d %d %d\n", faces))
    return text.encode("ascii")


def _ply_bytes(vertices: np.ndarray, faces: np.ndarray) -> bytes:
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment written by sklmotion\n"
        f"element vertex {len(vertices)}\n"
        "property double x\nproperty double y\nproperty double z\n"
        f"element face {len(faces)}\n"
        "property list uchar int vertex_indices\nend_header\n"
    ).encode("ascii")
    face_rec = np.empty(len(faces), dtype=[("n", "u1"), ("idx", "<i4", (3,))])
    face_rec["n"] = 3
    face_rec["idx"] = faces
    return header + np.ascontiguousarray(vertices, dtype="<f8").tobytes() + face_rec.tobytes()


_WRITERS: dict[str, Callable[[np.ndarray, np.ndarray], bytes]] = {
    "obj": _obj_bytes, "off": _off_bytes, "ply": _ply_bytes,
}


# ----------------------------------------------------------------------------- loading


def _read_sidecar(folder: Path) -> dict:
    sidecar = folder / SIDECAR_NAME
    if not sidecar.is_file():
        return {}
    try:
        meta = json.loads(sidecar.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise SequenceFormatError(f"{sidecar}: cannot read sidecar JSON ({exc})") from None
    if not isinstance(meta, dict):
        raise SequenceFormatError(f"{sidecar}: sidecar must hold a JSON object")
    return meta


def _frame_files(folder: Path) -> list[Path]:
    # Hidden files (".name", e.g. macOS "._frame_00000.obj" resource forks) are not frames.
    files = [p for p in folder.iterdir() if p.is_file() and not p.name.startswith(".")
             and p.suffix.lower() in MESH_SUFFIXES]
    if not files:
        inner = sorted((p.name for p in folder.iterdir() if p.is_dir()
                        and not p.name.startswith(".")), key=natural_sort_key)
        hint = ""
        if inner:  # e.g. a subject's folder given instead of one of its motions
            shown = ", ".join(inner[:5]) + (", ..." if len(inner) > 5 else "")
            hint = (f"; it holds folder{'s' if len(inner) > 1 else ''} {shown}: give the "
                    "folder of one sequence")
        raise SequenceFormatError(
            f"{folder}: no mesh files ({', '.join(MESH_SUFFIXES)}) in the folder{hint}")
    suffixes = sorted({p.suffix.lower() for p in files})
    if len(suffixes) > 1:
        raise SequenceFormatError(
            f"{folder}: the folder mixes mesh formats {suffixes}; keep one format per sequence")
    return sorted(files, key=lambda p: natural_sort_key(p.name))


def _check_frame_count(folder: Path, files: list[Path], meta: dict) -> None:
    """Compare the frame files with the sidecar's ``n_frames`` and name the missing ones."""
    if "n_frames" not in meta:
        return
    where = folder / SIDECAR_NAME
    expected = meta["n_frames"]
    if isinstance(expected, bool) or not isinstance(expected, int) or expected < 1:
        raise SequenceFormatError(f"{where}: n_frames must be a positive integer; got "
                                  f"{expected!r}")
    if len(files) == expected:
        return
    matches = [_FRAME_NUMBER.fullmatch(p.name) for p in files]
    detail = ""
    if all(matches):  # our frame_<number> names: say which numbers are missing or extra
        numbers = {int(m.group(1)) for m in matches}
        for label, found in (("missing", set(range(expected)) - numbers),
                             ("unexpected", numbers - set(range(expected)))):
            if found:
                found = sorted(found)
                shown = ", ".join(map(str, found[:10])) + (", ..." if len(found) > 10 else "")
                detail += f"; {label} frame number{'s' if len(found) > 1 else ''} {shown}"
    raise SequenceFormatError(
        f"{folder}: {SIDECAR_NAME} says {expected} frames but the folder holds "
        f"{len(files)} frame files{detail}")


_NUMBERED = re.compile(r"(.*?)(\d+)(\D*)")


def _check_numbering(folder: Path, files: list[Path]) -> None:
    """Refuse numbered frame files whose numbers repeat or skip: a lost or duplicated
    frame of an export (``walk_0001.obj``, ``walk_0002.obj``, ``walk_0004.obj``).

    Applies when every name is one prefix, a number and one suffix; a constant step
    (every other frame exported) is accepted.
    """
    matches = [_NUMBERED.fullmatch(p.name) for p in files]
    if len(files) < 3 or not all(matches):
        return
    if len({(m.group(1).lower(), m.group(3).lower()) for m in matches}) > 1:
        return
    numbers = np.array([int(m.group(2)) for m in matches])
    steps = np.diff(numbers)  # the natural sort makes them >= 0
    if steps.min() == 0:
        k = int(np.flatnonzero(steps == 0)[0])
        raise SequenceFormatError(
            f"{folder}: {files[k].name} and {files[k + 1].name} have the same frame number "
            f"{numbers[k]}; keep one of them")
    step = int(steps.min())  # a lost frame makes one step a multiple of the others
    if np.all(steps == step):
        return
    k = int(np.flatnonzero(steps != step)[0])
    between = f"between {files[k].name} and {files[k + 1].name}"
    if steps[k] % step == 0:
        missing = numbers[k] + step * np.arange(1, steps[k] // step)
        shown = ", ".join(map(str, missing[:10])) + (", ..." if len(missing) > 10 else "")
        detail = f"frame number{'s' if len(missing) > 1 else ''} {shown} missing {between}"
    else:
        detail = f"the numbers step by {step} but by {steps[k]} {between}"
    raise SequenceFormatError(
        f"{folder}: the frame files are numbered {numbers[0]} to {numbers[-1]} with "
        f"{detail}; a sequence needs every frame (restore or renumber the files)")


def _load_folder(folder: Path, fps: float | None, name: str | None) -> MeshSequence:
    files = _frame_files(folder)
    meta = _read_sidecar(folder)
    _check_frame_count(folder, files, meta)
    _check_numbering(folder, files)
    vertices0, faces0 = read_mesh(files[0])
    _check_finite(vertices0, f"{files[0]} (frame 0)")
    frames = np.empty((len(files), *vertices0.shape))
    frames[0] = vertices0
    for i, path in enumerate(files[1:], start=1):
        vertices, faces = read_mesh(path)
        where = f"{path} (frame {i})"
        if len(vertices) != len(vertices0):
            raise SequenceFormatError(
                f"{where}: has {len(vertices)} vertices; frame 0 ({files[0].name}) has "
                f"{len(vertices0)}")
        if faces.shape != faces0.shape or not np.array_equal(faces, faces0):
            raise SequenceFormatError(
                f"{where}: faces differ from frame 0 ({files[0].name}); a sequence needs one "
                "topology")
        _check_finite(vertices, where)
        frames[i] = vertices
    return MeshSequence(
        frames, faces0,
        fps=_resolve_fps(fps, meta.get("fps"), folder / SIDECAR_NAME),
        name=name if name is not None else str(meta.get("name", folder.name)),
        metadata={"source": str(folder), "files": [p.name for p in files],
                  "fps_from": _fps_origin(fps, meta.get("fps"))},
    )


def _fps_origin(fps: float | None, stored) -> str:
    """Where :func:`_resolve_fps` takes the frame rate from (``metadata["fps_from"]``)."""
    return "argument" if fps is not None else "file" if stored is not None else "default"


def _resolve_fps(fps: float | None, stored, where) -> float:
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


def _check_frames(vertices: np.ndarray, where: str) -> None:
    bad = ~np.isfinite(vertices)
    if bad.any():
        frame, vertex = (int(k) for k in np.argwhere(bad.any(axis=-1))[0])
        raise SequenceFormatError(f"{where} (frame {frame}): vertex {vertex} is not finite")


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


def _load_npz(path: Path, fps: float | None, name: str | None) -> MeshSequence:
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
    _check_faces(faces.astype(np.int64), vertices.shape[1], str(path))
    _check_frames(vertices, str(path))
    stored_name = str(arrays["name"]) if "name" in arrays else path.stem
    stored_fps = arrays["fps"].item() if "fps" in arrays else None
    return MeshSequence(
        vertices.astype(np.float64), faces.astype(np.int64),
        fps=_resolve_fps(fps, stored_fps, path),
        name=name if name is not None else stored_name,
        metadata={"source": str(path), "fps_from": _fps_origin(fps, stored_fps)},
    )


def _read_pc2(path: Path) -> tuple[np.ndarray, float, float, str]:
    """Vertices, start frame, sampling and the content hash (:func:`_pc2_digest`)."""
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise SequenceFormatError(f"{path}: cannot read .pc2 file ({exc})") from None
    if len(raw) < _PC2_HEADER.size:
        raise SequenceFormatError(
            f"{path}: missing header ({len(raw)} bytes; a .pc2 header has {_PC2_HEADER.size})")
    magic, _version, n_vertices, start, sampling, n_frames = _PC2_HEADER.unpack_from(raw)
    if magic != _PC2_MAGIC:
        raise SequenceFormatError(f"{path}: invalid header: magic {magic!r}, expected "
                                  f"{_PC2_MAGIC!r}")
    if n_vertices <= 0 or n_frames <= 0:
        raise SequenceFormatError(
            f"{path}: invalid header: {n_vertices} vertices, {n_frames} frames (both must "
            "be positive)")
    expected = _PC2_HEADER.size + 12 * n_vertices * n_frames
    if len(raw) != expected:
        raise SequenceFormatError(
            f"{path}: size mismatch: the header says {n_frames} frames x {n_vertices} vertices "
            f"= {expected} bytes, the file has {len(raw)} bytes")
    body = np.frombuffer(raw, dtype="<f4", offset=_PC2_HEADER.size)
    return body.reshape(n_frames, n_vertices, 3), float(start), float(sampling), _pc2_digest(raw)


def _pc2_digest(data: bytes) -> str:
    """The hash of a ``.pc2`` file's bytes that its OBJ records (``pc2=`` in the header)."""
    return hashlib.sha256(data).hexdigest()[:_PC2_DIGEST_CHARS]


def _parse_obj_comment(path: Path) -> dict:
    """``fps``/``pc2``/``name`` from a ``# sklmotion fps=.. pc2=.. name=..`` first line."""
    with open(path, encoding="utf-8-sig", errors="replace") as fh:
        first = fh.readline().strip()
    if not first.startswith("# sklmotion "):
        return {}
    meta: dict = {}
    match = re.search(r"\bfps=(\S+)", first)
    if match:
        meta["fps"] = match.group(1)
    match = re.search(r"\bpc2=([0-9a-f]+)", first)
    if match:
        meta["pc2"] = match.group(1)
    match = re.search(r"\bname=(.*)$", first)
    if match:
        meta["name"] = match.group(1)
    return meta


def _load_pc2(path: Path, fps: float | None, name: str | None) -> MeshSequence:
    obj = path.with_suffix(".obj")
    if not obj.is_file():
        raise SequenceFormatError(
            f"{path}: the mesh OBJ beside it ({obj.name}) is missing; a .pc2 file holds "
            "vertex positions only, its faces come from that OBJ")
    vertices, start, sampling, digest = _read_pc2(path)
    obj_vertices, faces = read_mesh(obj)
    if len(obj_vertices) != vertices.shape[1]:
        raise SequenceFormatError(
            f"{path}: vertex count mismatch: the cache has {vertices.shape[1]} vertices, "
            f"{obj.name} has {len(obj_vertices)}")
    _check_frames(vertices, str(path))
    meta = _parse_obj_comment(obj)
    if "pc2" in meta and meta["pc2"] != digest:
        raise SequenceFormatError(
            f"{path} and {obj.name} are not from the same save: {obj.name} was written with "
            f"a cache of hash {meta['pc2']}, this cache hashes to {digest} (a save was "
            "interrupted between replacing the two files, or one was replaced by hand). "
            f"Save the sequence again; if you replaced the .pc2 on purpose (e.g. re-baked "
            f"in Blender), delete 'pc2={meta['pc2']}' from the first line of {obj.name}")
    return MeshSequence(
        vertices.astype(np.float64), faces,
        fps=_resolve_fps(fps, meta.get("fps"), obj),
        name=name if name is not None else meta.get("name", path.stem),
        metadata={"source": str(path), "pc2_start": start, "pc2_sampling": sampling,
                  "fps_from": _fps_origin(fps, meta.get("fps"))},
    )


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
        return _load_folder(path, fps, name)
    suffix = path.suffix.lower()
    if suffix == ".npz":
        return _load_npz(path, fps, name)
    if suffix == ".pc2":
        return _load_pc2(path, fps, name)
    if suffix in MESH_SUFFIXES:
        vertices, faces = read_mesh(path)
        _check_finite(vertices, f"{path} (frame 0)")
        return MeshSequence(vertices[None], faces, fps=_resolve_fps(fps, None, path),
                            name=name if name is not None else path.stem,
                            metadata={"source": str(path), "fps_from": _fps_origin(fps, None)})
    raise SequenceFormatError(
        f"{path}: unknown sequence format {suffix!r}; expected a folder of "
        f"{'/'.join(MESH_SUFFIXES)} files, .npz or .pc2")


# ----------------------------------------------------------------------------- saving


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


def _default_mode(directory: bool = False) -> int:
    """Permissions a plain ``open()``/``mkdir()`` would give under the current umask.

    ``tempfile`` creates private (0600/0700) files and folders; outputs renamed into place
    must not stay private.
    """
    mask = os.umask(0)
    os.umask(mask)
    return (0o777 if directory else 0o666) & ~mask


def atomic_write(path: str | os.PathLike, write, overwrite: bool = False) -> Path:
    """Write a file atomically: ``write(binary_file)`` into a temporary file beside
    ``path``, flushed to disk, then renamed over ``path``.

    Refuses to replace an existing file unless ``overwrite`` (``FileExistsError``); on
    any failure the temporary file is removed and ``path`` is left as it was.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> target = pathlib.Path(tempfile.mkdtemp()) / "note.txt"
    >>> atomic_write(target, lambda fh: fh.write(b"hello")).read_text()
    'hello'
    """
    target = Path(path)
    _write_atomic_many([(target, write)], overwrite)
    return target


def _write_atomic(target: Path, data: bytes, overwrite: bool) -> None:
    """Write ``data`` to a temporary file next to ``target``, then ``os.replace`` it."""
    _write_atomic_many([(target, data)], overwrite)


def _write_atomic_many(items: list, overwrite: bool) -> None:
    """Write each ``(target, bytes or writer)`` to a temporary file beside it, then move
    all into place.

    Every target is checked and every temporary file written before the first rename, so
    a refusal or a failed write leaves no target touched and no temporary file behind.
    """
    for target, _ in items:
        check_file_target(target, overwrite)
    for target, _ in items:
        _clean_stale_temps(target)
    temps: list[str] = []
    try:
        for target, data in items:
            fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.",
                                       suffix=".tmp")
            temps.append(tmp)
            with os.fdopen(fd, "wb") as fh:
                if callable(data):
                    data(fh)
                else:
                    fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
            os.chmod(tmp, _default_mode())
        for (target, _), tmp in zip(items, temps, strict=True):
            os.replace(tmp, target)
    except BaseException:
        for tmp in temps:
            if os.path.exists(tmp):
                os.unlink(tmp)
        raise


def _check_parent_writable(target: Path) -> None:
    """Raise unless the folder that would hold ``target`` exists and is writable."""
    parent = target.parent
    if not parent.exists():
        raise FileNotFoundError(f"folder {parent} does not exist (writing {target})")
    if not parent.is_dir():
        raise NotADirectoryError(f"{parent} is a file, not a folder (writing {target})")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise PermissionError(f"folder {parent} is not writable (writing {target})")


def check_file_target(path: str | os.PathLike, overwrite: bool = False) -> Path:
    """Raise the error that writing the file ``path`` would raise, before any work.

    Raises
    ------
    FileNotFoundError
        The folder of ``path`` does not exist.
    NotADirectoryError
        The "folder" of ``path`` is a file.
    PermissionError
        The folder of ``path`` is not writable.
    IsADirectoryError
        ``path`` is a folder.
    FileExistsError
        ``path`` exists and ``overwrite`` is False.
    """
    target = Path(path)
    _check_parent_writable(target)
    if target.is_dir():
        raise IsADirectoryError(f"{target} is a folder; refusing to replace it with a file")
    if target.exists() and not overwrite:
        raise FileExistsError(f"{target} exists; pass overwrite=True to replace it")
    return target


def _temp_name_pattern(target: Path) -> re.Pattern:
    # tempfile.mkstemp/mkdtemp names: prefix + 8 characters of [a-z0-9_] + suffix.
    return re.compile(rf"\.{re.escape(target.name)}\.[a-z0-9_]{{8}}\.(tmp|old)")


def _clean_stale_temps(target: Path) -> None:
    """Remove what saves to ``target`` killed in earlier runs left beside it.

    Saves write ``.<name>.<8 characters>.tmp`` (the file or folder being written) and,
    while a folder is swapped, ``.<name>.<8 characters>.old`` (the previous folder).
    Only entries last modified before this process started are touched, so a save
    running concurrently in another process keeps its files, and a temporary folder is
    only deleted while it holds nothing but files this module writes. A stale ``.old``
    folder is the only copy of the previous sequence if the kill came between the two
    renames of a swap (``target`` missing): it is moved back instead of deleted.
    """
    pattern = _temp_name_pattern(target)
    try:
        stale = [entry for entry in target.parent.iterdir() if pattern.fullmatch(entry.name)
                 and not entry.is_symlink() and entry.stat().st_mtime < _RUN_STARTED]
    except OSError:
        return
    stale.sort(key=lambda entry: entry.stat().st_mtime, reverse=True)
    for entry in stale:
        try:
            if entry.name.endswith(".old") and entry.is_dir() and not target.exists():
                os.replace(entry, target)  # the interrupted swap's previous sequence
            elif entry.is_dir():
                ours, foreign = _owned_entries(entry)
                if not foreign:
                    for item in ours:
                        item.unlink()
                    entry.rmdir()
            else:
                entry.unlink()
        except OSError:  # removed meanwhile by another process, or not ours to remove
            continue


def _npz_bytes(sequence: MeshSequence) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, vertices=sequence.vertices, faces=sequence.faces,
             fps=np.float64(sequence.fps), name=np.str_(sequence.name))
    return buf.getvalue()


def _pc2_bytes(sequence: MeshSequence, start: float = 0.0, sampling: float = 1.0) -> bytes:
    header = _PC2_HEADER.pack(_PC2_MAGIC, 1, sequence.n_vertices, start, sampling,
                              sequence.n_frames)
    return header + np.ascontiguousarray(sequence.vertices, dtype="<f4").tobytes()


def _obj_comment(sequence: MeshSequence, pc2_digest: str) -> str:
    name = " ".join(str(sequence.name).split())  # one line, no newlines
    return f"sklmotion fps={sequence.fps:.17g} pc2={pc2_digest} name={name}"


def _save_pc2(sequence: MeshSequence, path: Path, overwrite: bool) -> None:
    # The two files are renamed one after the other; the OBJ records the hash of the
    # cache it belongs to, so a kill between the renames (a new cache beside the old
    # mesh, or the reverse) is caught by load_sequence instead of pairing them silently.
    obj = path.with_suffix(".obj")
    pc2_data = _pc2_bytes(sequence)
    obj_data = _obj_bytes(sequence.vertices[0], sequence.faces,
                          _obj_comment(sequence, _pc2_digest(pc2_data)))
    _write_atomic_many([(path, pc2_data), (obj, obj_data)], overwrite)


def _owned_entries(folder: Path) -> tuple[list[Path], list[Path]]:
    """Split a folder's entries into files this module writes and everything else."""
    ours, foreign = [], []
    for entry in folder.iterdir():
        if entry.is_file() and (entry.name == SIDECAR_NAME or _FRAME_FILE.fullmatch(entry.name)):
            ours.append(entry)
        else:
            foreign.append(entry)
    return ours, foreign


def _check_folder_target(folder: Path, overwrite: bool) -> bool:
    """Raise what saving a sequence folder at ``folder`` would raise; True if it holds
    a previous sequence to replace."""
    _check_parent_writable(folder)
    if folder.exists() and not folder.is_dir():
        raise FileExistsError(f"{folder} exists and is not a folder")
    existing = folder.is_dir() and any(folder.iterdir())
    if existing:
        if not overwrite:
            raise FileExistsError(f"{folder} exists and is not empty; pass overwrite=True "
                                  "to replace the sequence in it")
        _, foreign = _owned_entries(folder)
        if foreign:
            raise FileExistsError(
                f"{folder} holds files save_sequence did not write ({foreign[0].name}, ...); "
                "refusing to delete them: choose another folder")
    return existing


def _save_folder(sequence: MeshSequence, folder: Path, fmt: str, overwrite: bool) -> None:
    _clean_stale_temps(folder)
    existing = _check_folder_target(folder, overwrite)
    tmp = Path(tempfile.mkdtemp(dir=folder.parent, prefix=f".{folder.name}.", suffix=".tmp"))
    os.chmod(tmp, _default_mode(directory=True))
    try:
        writer = _WRITERS[fmt]
        for i, frame in enumerate(sequence.vertices):
            (tmp / f"frame_{i:05d}.{fmt}").write_bytes(writer(frame, sequence.faces))
        (tmp / SIDECAR_NAME).write_text(
            json.dumps({"fps": sequence.fps, "name": sequence.name,
                        "n_frames": sequence.n_frames, "format": fmt}, indent=1) + "\n",
            encoding="utf-8")
        if existing:
            _swap_folder(tmp, folder)
        else:
            os.replace(tmp, folder)  # replaces an empty folder atomically on POSIX
    except BaseException:
        if tmp.exists():
            shutil.rmtree(tmp)  # our own temporary folder, nothing else
        raise


def _swap_folder(new: Path, folder: Path) -> None:
    """Move ``new`` into place of ``folder`` (holding only our files), then delete the old."""
    old = Path(tempfile.mkdtemp(dir=folder.parent, prefix=f".{folder.name}.", suffix=".old"))
    os.rmdir(old)
    os.replace(folder, old)
    try:
        os.replace(new, folder)
    except BaseException:
        os.replace(old, folder)
        raise
    ours, foreign = _owned_entries(old)
    for entry in ours:
        entry.unlink()
    if not foreign:
        old.rmdir()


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
        _check_folder_target(path, overwrite)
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
        _write_atomic(path, _npz_bytes(sequence), overwrite)
    elif fmt == "pc2":
        _save_pc2(sequence, path, overwrite)
    else:
        _save_folder(sequence, path, fmt, overwrite)
    return path
