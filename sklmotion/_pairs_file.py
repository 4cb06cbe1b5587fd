"""The training description ``sklmotion fit`` reads (see :func:`load_pairs_file`,
re-exported by :mod:`sklmotion.cli`)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from sklmotion._cli_errors import UsageError

__all__ = ["load_pairs_file"]


def _resolve(base: Path, value, what: str) -> Path:
    if not isinstance(value, str) or not value:
        raise UsageError(f"{what} must be a path string; got {value!r}")
    path = Path(value)
    return path if path.is_absolute() else base / path


def _load_segmentation(spec, base: Path, n_vertices: int, faces, where: str):
    """A segmentation from the pairs file: inline dict or a path to a JSON file (see
    :func:`sklmotion.io.load_segmentation`).

    ``where`` (``"PAIRS.json: source_segmentation"``) starts every error message; the
    segmentation file's path is added when it is one.
    """
    from sklmotion.io import load_segmentation, segmentation_from_spec

    if spec is None:
        return None
    if isinstance(spec, str):
        path = _resolve(base, spec, where)
        try:  # its errors start with the path
            return load_segmentation(path, n_vertices, faces)
        except OSError as exc:  # a missing file included
            raise UsageError(f"{where} {path}: cannot read JSON ({exc})") from None
        except ValueError as exc:
            raise UsageError(f"{where} {exc}") from None
    try:
        return segmentation_from_spec(spec, n_vertices, faces)
    except (TypeError, ValueError) as exc:
        raise UsageError(f"{where}: {exc}") from None


def _frame_rate(value, what: str) -> float | None:
    """A frame rate from a JSON file: None, or a positive number."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float) or not (
            np.isfinite(value) and value > 0):
        raise UsageError(f"{what} must be a positive number of frames per second; got "
                         f"{value!r}")
    return float(value)


def _keyposes(value, where: str) -> np.ndarray:
    """The ``(n, 2)`` integer keyposes of a pair; whole numbers written as ``12.0`` (as
    some tools write JSON numbers) are frame indices too."""
    shape_error = UsageError(f"{where} must be a list of [source frame, target frame] "
                             "integer pairs")
    if isinstance(value, list) and not value:
        raise UsageError(f"{where} is empty: give at least one [source frame, target frame] "
                         "pair (the start, the end and the extremes between work best)")
    try:
        keys = np.asarray(value)
    except ValueError:  # ragged lists
        raise shape_error from None
    if keys.ndim != 2 or keys.shape[1] != 2 or keys.dtype.kind not in "iuf":
        raise shape_error
    if keys.dtype.kind == "f":
        fractional = np.flatnonzero(~np.all(np.isfinite(keys) & (keys == np.round(keys)),
                                            axis=1))
        if fractional.size:
            j = int(fractional[0])
            raise UsageError(f"{where}[{j}] {keys[j].tolist()}: frames are whole numbers "
                             "(indices counted from 0)")
        keys = keys.astype(np.int64)
    return keys


_PAIRS_FILE_KEYS = ("pairs", "source_fps", "target_fps", "source_segmentation",
                    "target_segmentation", "source_rest", "target_rest")


_PAIR_KEYS = ("source", "target", "keyposes", "source_fps", "target_fps")


def _check_keys(spec: dict, known: tuple[str, ...], where: str) -> None:
    """Refuse keys a pairs file does not use: a misspelt one would be ignored silently
    (a misspelt segmentation key would fit without parts)."""
    unknown = [key for key in spec if key not in known]
    if unknown:
        import difflib

        close = difflib.get_close_matches(unknown[0], known, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise UsageError(f"{where}: unknown key {unknown[0]!r}{hint}; the keys are "
                         f"{', '.join(known)}")


def load_pairs_file(path: str | os.PathLike) -> dict:
    """Read a training description for ``sklmotion fit``.

    The JSON file holds ``{"pairs": [{"source": PATH, "target": PATH, "keyposes":
    [[i_s, i_t], ...]}, ...], "source_segmentation": SEG, "target_segmentation": SEG}``.
    Paths (sequence folders of OBJ/PLY/OFF frames, ``.npz``, ``.pc2``) are relative to
    the file. Keyposes are frame indices counted from 0 in the loaded order: in a folder
    the first file (natural order) is frame 0 whatever number its name carries.
    ``"source_fps"`` and ``"target_fps"`` (optional, at the top level for all pairs or in
    a pair for its own sequences) give the frame rates of captures that store none (frame
    folders without ``sequence.json``; otherwise 25 is assumed) and override stored ones.
    ``SEG`` (optional, both or neither) is a path to a JSON file or an inline object:
    ``{"parents": {"torso": null, "left_arm": "torso", ...}, "curves": {"left_arm":
    [[parent-side loop vertex ids], [child-side loop vertex ids]], ...}}``
    or ``{"parents": ..., "labels": [part name per vertex], "band_width": 2}``.
    ``"source_rest"`` and ``"target_rest"`` (optional, both or neither) are paths to
    each subject's mesh in a symmetric rest pose (OBJ/PLY/OFF, the captures' vertex
    order), from which the training pairs' mirror images are made
    (``MotionTransfer(mirror=...)``).
    Other keys are refused (a misspelt key would otherwise be ignored).

    Returns
    -------
    dict with ``source``, ``target`` (lists of MeshSequence), ``keyposes``, the two
    segmentations and the two rest poses' vertices (None when not given).
    """
    from sklmotion.io import load_sequence

    path = Path(path)
    try:
        spec = json.loads(path.read_text(encoding="utf-8-sig"))
    except OSError as exc:
        raise UsageError(f"cannot read {path}: {exc.strerror}") from None
    except json.JSONDecodeError as exc:
        raise UsageError(f"{path} is not valid JSON: {exc}") from None
    except UnicodeDecodeError:
        raise UsageError(f"{path} is not a JSON text file (it is not UTF-8 text; a model "
                         "or a capture given instead of the pairs file?)") from None
    pairs = spec.get("pairs") if isinstance(spec, dict) else None
    if not isinstance(pairs, list) or not pairs:
        raise UsageError(f"{path}: needs a non-empty list 'pairs' of "
                         "{source, target, keyposes} objects")
    _check_keys(spec, _PAIRS_FILE_KEYS, str(path))
    base = path.parent
    out = {"source": [], "target": [], "keyposes": []}
    default_fps = {who: _frame_rate(spec.get(f"{who}_fps"), f"{path}: {who}_fps")
                   for who in ("source", "target")}
    for k, pair in enumerate(pairs):
        if not isinstance(pair, dict) or not {"source", "target", "keyposes"} <= set(pair):
            raise UsageError(f"{path}: pairs[{k}] needs 'source', 'target' and 'keyposes'")
        _check_keys(pair, _PAIR_KEYS, f"{path}: pairs[{k}]")
        for who in ("source", "target"):
            fps = _frame_rate(pair.get(f"{who}_fps"), f"{path}: pairs[{k}].{who}_fps")
            where = _resolve(base, pair[who], f"{path}: pairs[{k}].{who}")
            if not where.exists():
                raise UsageError(
                    f"{path}: pairs[{k}].{who} {pair[who]!r}: no such file or folder "
                    f"{where} (paths in a pairs file are relative to its folder, "
                    f"{base.resolve()})")
            seq = load_sequence(where, fps=default_fps[who] if fps is None else fps)
            first = out[who][0] if out[who] else seq
            if seq.n_vertices != first.n_vertices:
                raise UsageError(
                    f"{path}: pairs[{k}].{who} {pair[who]} has {seq.n_vertices} vertices, "
                    f"pairs[0].{who} {pairs[0][who]} has {first.n_vertices}: every {who} "
                    "capture must be one mesh of the same person")
            out[who].append(seq)
        keys = _keyposes(pair["keyposes"], f"{path}: pairs[{k}].keyposes")
        for column, who in enumerate(("source", "target")):
            n_frames = out[who][-1].n_frames
            outside = np.flatnonzero((keys[:, column] < 0) | (keys[:, column] >= n_frames))
            if outside.size:
                j = int(outside[0])
                raise UsageError(
                    f"{path}: pairs[{k}].keyposes[{j}] {keys[j].tolist()}: {who} frame "
                    f"{keys[j, column]} is out of range; {pair[who]} has {n_frames} frames "
                    f"(0 to {n_frames - 1}: frames count from 0, the first file is 0 "
                    "whatever its number)")
        out["keyposes"].append(keys)
    given = [who for who in ("source", "target") if spec.get(f"{who}_segmentation") is not None]
    if len(given) == 1:
        other = "target" if given == ["source"] else "source"
        raise UsageError(f"{path}: {given[0]}_segmentation is given but not "
                         f"{other}_segmentation; give both, or neither (whole-body transfer)")
    for who in ("source", "target"):
        first = out[who][0]
        out[f"{who}_segmentation"] = _load_segmentation(
            spec.get(f"{who}_segmentation"), base, first.n_vertices, first.faces,
            f"{path}: {who}_segmentation")
    rests = [who for who in ("source", "target") if spec.get(f"{who}_rest") is not None]
    if len(rests) == 1:
        other = "target" if rests == ["source"] else "source"
        raise UsageError(f"{path}: {rests[0]}_rest is given but not {other}_rest; give "
                         "both, or neither")
    for who in ("source", "target"):
        out[f"{who}_rest"] = None if not rests else _load_rest(
            spec[f"{who}_rest"], base, out[who][0], f"{path}: {who}_rest")
    return out


def _load_rest(value, base: Path, first, where: str) -> np.ndarray:
    """The vertices of a rest-pose mesh file named in the pairs file, checked to be the
    mesh of ``first`` (the subject's first capture)."""
    from sklmotion.fingerprint import mesh_fingerprint
    from sklmotion.io import read_mesh

    mesh = _resolve(base, value, where)
    try:
        vertices, faces = read_mesh(mesh)
    except (OSError, ValueError) as exc:
        raise UsageError(f"{where} {value!r}: {exc}") from None
    if len(vertices) != first.n_vertices:
        raise UsageError(f"{where} {value!r} has {len(vertices)} vertices; the captures "
                         f"have {first.n_vertices}: it must be the same mesh in its rest "
                         "pose")
    n = first.n_vertices
    if mesh_fingerprint(faces, n).digest != mesh_fingerprint(first.faces, n).digest:
        raise UsageError(f"{where} {value!r} has other triangles than the captures (the "
                         "same number of vertices in another order?): it must be the same "
                         "mesh in its rest pose")
    return vertices
