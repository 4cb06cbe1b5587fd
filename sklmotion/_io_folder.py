"""Sequence folders of per-frame meshes: frame order, the ``sequence.json`` sidecar, the
frame-count and numbering checks, loading and saving (part of :mod:`sklmotion.io`)."""

from __future__ import annotations

import json
import os
import re
import shutil
import tempfile
from pathlib import Path

import numpy as np

from sklmotion._io_atomic import (
    SIDECAR_NAME,
    check_folder_target,
    clean_stale_temps,
    default_mode,
    swap_folder,
)
from sklmotion._io_checks import (
    SequenceFormatError,
    check_finite_vertices,
    fps_origin,
    resolve_fps,
)
from sklmotion._io_mesh import FRAME_WRITERS, MESH_SUFFIXES, read_mesh
from sklmotion.sequence import MeshSequence

_FRAME_NUMBER = re.compile(r"frame_(\d+)\.(?:obj|ply|off)", re.IGNORECASE)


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


def load_folder(folder: Path, fps: float | None, name: str | None) -> MeshSequence:
    files = _frame_files(folder)
    meta = _read_sidecar(folder)
    _check_frame_count(folder, files, meta)
    _check_numbering(folder, files)
    vertices0, faces0 = read_mesh(files[0])
    check_finite_vertices(vertices0, f"{files[0]} (frame 0)")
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
        check_finite_vertices(vertices, where)
        frames[i] = vertices
    return MeshSequence(
        frames, faces0,
        fps=resolve_fps(fps, meta.get("fps"), folder / SIDECAR_NAME),
        name=name if name is not None else str(meta.get("name", folder.name)),
        metadata={"source": str(folder), "files": [p.name for p in files],
                  "fps_from": fps_origin(fps, meta.get("fps"))},
    )


def save_folder(sequence: MeshSequence, folder: Path, fmt: str, overwrite: bool) -> None:
    clean_stale_temps(folder)
    existing = check_folder_target(folder, overwrite)
    tmp = Path(tempfile.mkdtemp(dir=folder.parent, prefix=f".{folder.name}.", suffix=".tmp"))
    os.chmod(tmp, default_mode(directory=True))
    try:
        writer = FRAME_WRITERS[fmt]
        for i, frame in enumerate(sequence.vertices):
            (tmp / f"frame_{i:05d}.{fmt}").write_bytes(writer(frame, sequence.faces))
        (tmp / SIDECAR_NAME).write_text(
            json.dumps({"fps": sequence.fps, "name": sequence.name,
                        "n_frames": sequence.n_frames, "format": fmt}, indent=1) + "\n",
            encoding="utf-8")
        if existing:
            swap_folder(tmp, folder)
        else:
            os.replace(tmp, folder)  # replaces an empty folder atomically on POSIX
    except BaseException:
        if tmp.exists():
            shutil.rmtree(tmp)  # our own temporary folder, nothing else
        raise
