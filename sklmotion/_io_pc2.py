"""Blender's point cache ``.pc2`` with its mesh as an OBJ beside it (part of
:mod:`sklmotion.io`).

The OBJ's first comment line records the frame rate, the name and a hash of the cache it
was saved with, so a cache beside the mesh of another save is refused on load.
"""

from __future__ import annotations

import hashlib
import re
import struct
from pathlib import Path

import numpy as np

from sklmotion._io_atomic import write_all_atomic
from sklmotion._io_checks import SequenceFormatError, check_frames, fps_origin, resolve_fps
from sklmotion._io_mesh import obj_bytes, read_mesh
from sklmotion.sequence import MeshSequence

_PC2_HEADER = struct.Struct("<12siiffi")
_PC2_MAGIC = b"POINTCACHE2\0"
_PC2_DIGEST_CHARS = 16  # 64 bits of sha256: tells two saves apart, not a security check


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


def load_pc2(path: Path, fps: float | None, name: str | None) -> MeshSequence:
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
    check_frames(vertices, str(path))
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
        fps=resolve_fps(fps, meta.get("fps"), obj),
        name=name if name is not None else meta.get("name", path.stem),
        metadata={"source": str(path), "pc2_start": start, "pc2_sampling": sampling,
                  "fps_from": fps_origin(fps, meta.get("fps"))},
    )


def _pc2_bytes(sequence: MeshSequence, start: float = 0.0, sampling: float = 1.0) -> bytes:
    header = _PC2_HEADER.pack(_PC2_MAGIC, 1, sequence.n_vertices, start, sampling,
                              sequence.n_frames)
    return header + np.ascontiguousarray(sequence.vertices, dtype="<f4").tobytes()


def _obj_comment(sequence: MeshSequence, pc2_digest: str) -> str:
    name = " ".join(str(sequence.name).split())  # one line, no newlines
    return f"sklmotion fps={sequence.fps:.17g} pc2={pc2_digest} name={name}"


def save_pc2(sequence: MeshSequence, path: Path, overwrite: bool) -> None:
    # The two files are renamed one after the other; the OBJ records the hash of the
    # cache it belongs to, so a kill between the renames (a new cache beside the old
    # mesh, or the reverse) is caught by load_sequence instead of pairing them silently.
    obj = path.with_suffix(".obj")
    pc2_data = _pc2_bytes(sequence)
    obj_data = obj_bytes(sequence.vertices[0], sequence.faces,
                          _obj_comment(sequence, _pc2_digest(pc2_data)))
    write_all_atomic([(path, pc2_data), (obj, obj_data)], overwrite)
