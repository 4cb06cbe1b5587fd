"""One mesh file: reading OBJ (parsed here, vertex order kept), PLY and OFF (trimesh, no
processing), and the bytes of an OBJ/OFF/PLY frame (part of :mod:`sklmotion.io`)."""

from __future__ import annotations

import os
import re
from collections.abc import Callable
from pathlib import Path

import numpy as np

from sklmotion._io_checks import SequenceFormatError, check_faces

#: Per-frame mesh file suffixes a sequence folder may hold.
MESH_SUFFIXES = (".obj", ".ply", ".off")


def _read_obj(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and triangles of an OBJ file, in file order (``v``/``f`` lines only).

    Tokens are separated by any whitespace (spaces, tabs); a UTF-8 byte order mark is
    ignored. Polygons are split into fans of triangles.
    """
    try:
        text = path.read_text(encoding="utf-8-sig", errors="strict")
    except (OSError, UnicodeDecodeError) as exc:
        raise SequenceFormatError(f"{path}: cannot read OBJ file ({exc})") from None
    mesh = _parse_obj_fast(text)
    return mesh if mesh is not None else _parse_obj_checked(path, text)


def _unusual_line(line: str) -> bool:
    """A line the fast reader would misread: it starts with a blank, or is a ``v``/``f``
    line whose keyword is not followed by a plain space (a tab, another blank, nothing)."""
    head = line[:1]
    if not head:
        return False
    if head.isspace():
        return True
    after = line[1:2]
    return head in ("v", "f") and after != " " and (after == "" or after.isspace())


def _parse_obj_fast(text: str) -> tuple[np.ndarray, np.ndarray] | None:
    """The common case, parsed by numpy's C reader: ``v``/``f`` lines starting the line
    with a space after the keyword, faces all with the same number of corners, indices
    in range. ``None`` for anything else (then :func:`_parse_obj_checked` reads the file,
    naming the line of a problem)."""
    lines = text.splitlines()
    if any(map(_unusual_line, lines)):
        return None
    # the keyword cut off; rows of different lengths raise, as do non-numbers
    v_rows = [line[2:] for line in lines if line.startswith("v ")]
    rows = [line[2:] for line in lines if line.startswith("f ")]
    try:
        vertices = np.loadtxt(v_rows, ndmin=2, comments=None) if v_rows else \
            np.empty((0, 3))
        if vertices.shape[1] < 3:
            return None
        vertices = vertices[:, :3]
        if not rows:
            return vertices, np.empty((0, 3), dtype=np.int64)
        if any("/" in row for row in rows):  # v/vt/vn: the vertex index only
            rows = re.sub(r"/\S*", "", "\n".join(rows)).split("\n")
        idx = np.loadtxt(rows, dtype=np.int64, ndmin=2, comments=None)
    except ValueError:
        return None
    corners = idx.shape[1]
    if corners < 3:
        return None
    if np.any(idx < 0):  # counted back from the last vertex read before the face
        read = np.cumsum([line.startswith("v ") for line in lines])
        seen = read[[i for i, line in enumerate(lines) if line.startswith("f ")]]
        local = np.where(idx > 0, idx - 1, seen[:, None] + idx)
    else:
        local = idx - 1
    if np.any(idx == 0) or np.any(local < 0):
        return None
    fan = [local[:, [0, k, k + 1]] for k in range(1, corners - 1)]
    return vertices, np.stack(fan, axis=1).reshape(-1, 3)


def _parse_obj_checked(path: Path, text: str) -> tuple[np.ndarray, np.ndarray]:
    """Line by line, raising :class:`SequenceFormatError` naming the first bad line."""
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
    check_faces(faces, len(vertices), str(path))
    return vertices, faces


def _rows(fmt: str, array: np.ndarray) -> str:
    """``fmt`` (one row, ending in a newline) applied to every row of ``array``."""
    return (fmt * len(array)) % tuple(array.ravel().tolist())


def obj_bytes(vertices: np.ndarray, faces: np.ndarray, comment: str = "") -> bytes:
    header = f"# {comment}\n" if comment else ""
    text = (header + _rows("v %.17g %.17g %.17g\n", vertices)
            + _rows("f %d %d %d\n", faces + 1))
    return text.encode("ascii")


def _off_bytes(vertices: np.ndarray, faces: np.ndarray) -> bytes:
    text = (f"OFF\n{len(vertices)} {len(faces)} 0\n" + _rows("%.17g %.17g %.17g\n", vertices)
            + _rows("3 %d %d %d\n", faces))
    return text.encode("ascii")


def ply_bytes(vertices: np.ndarray, faces: np.ndarray) -> bytes:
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


FRAME_WRITERS: dict[str, Callable[[np.ndarray, np.ndarray], bytes]] = {
    "obj": obj_bytes, "off": _off_bytes, "ply": ply_bytes,
}
