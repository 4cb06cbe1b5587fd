"""Segmentation files and painted label files (part of :mod:`sklmotion.io`; the part tree
of painted labels, :func:`parents_from_labels`, is re-exported by
:mod:`sklmotion.segmentation`).

A segmentation file is the JSON object ``sklmotion fit`` reads as ``source_segmentation``
/ ``target_segmentation``: ``{"n_vertices": 7000, "parents": {"torso": null, "left_arm":
"torso", ...}, "curves": {"left_arm": [[parent-side loop], [child-side loop]], ...}}`` (the
loops are vertex ids counted from 0), or ``{"parents": ..., "labels": [...],
"band_width": 3}`` for painted labels segmented when the file is read. ``n_vertices`` and
``mesh_digest`` (:func:`~sklmotion.fingerprint.mesh_fingerprint` of the mesh) are
optional; when present, a file given for the other subject's mesh, or for this mesh with
its vertices renumbered, is named as such.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from sklmotion._io_atomic import atomic_write
from sklmotion.fingerprint import mesh_fingerprint

__all__ = ["read_labels", "parents_from_labels", "save_segmentation", "load_segmentation",
           "segmentation_from_spec"]

_TEXT_SUFFIXES = (".txt", ".csv", ".tsv", ".labels")


def _as_label_array(values, where: str) -> np.ndarray:
    """Integer labels as int64, anything else as str; refuse floats with a fraction."""
    arr = np.asarray(values)
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(f"{where}: labels must be a non-empty flat list (one label per "
                         f"vertex or per face); got shape {arr.shape}")
    if arr.dtype.kind == "b":
        raise ValueError(f"{where}: labels are booleans; give part names or integer ids")
    if arr.dtype.kind in "iu":
        return arr.astype(np.int64)
    if arr.dtype.kind == "f":
        if not (np.all(np.isfinite(arr)) and np.all(arr == np.round(arr))):
            raise ValueError(f"{where}: labels must be part names or integer ids; got "
                             "fractional or non-finite numbers")
        return arr.astype(np.int64)
    if arr.dtype.kind in "US":
        return arr.astype(str)
    if arr.dtype.kind == "O" and all(isinstance(v, str) for v in arr):
        return arr.astype(str)
    if arr.dtype.kind == "O" and all(isinstance(v, int) and not isinstance(v, bool)
                                     for v in arr):
        return arr.astype(np.int64)
    raise ValueError(f"{where}: labels must be all part names or all integer ids")


def _parse_tokens(tokens: list[str]) -> list:
    try:
        return [int(t) for t in tokens]
    except ValueError:
        return tokens


def read_labels(path: str | os.PathLike, key: str | None = None) -> np.ndarray:
    """Read painted part labels, one per vertex (or per face), from a file.

    Parameters
    ----------
    path : path-like
        ``.npy`` (a 1-D array); ``.npz`` (the array ``key``, else the array named
        ``labels``, else its only array); ``.json`` (a list, or an object with a
        ``"labels"`` list); any other suffix is text: labels separated by whitespace,
        commas or new lines, ``#`` starting a comment line.
    key : str, optional
        The array of an ``.npz`` archive holding the labels.

    Returns
    -------
    ndarray of shape (n_labels,)
        Part names (``str``) or integer ids (``int64``) as stored.

    Raises
    ------
    ValueError
        Naming the file: unreadable, no labels, mixed names and numbers, fractional
        numbers, or an ``.npz`` without an unambiguous labels array.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"label file not found: {path}")
    suffix = path.suffix.lower()
    where = str(path)
    if key is not None and suffix != ".npz":
        raise ValueError(f"{where}: a key selects an array of an .npz archive; this is a "
                         f"{suffix or 'suffix-less'} file")
    try:
        if suffix == ".npy":
            values = np.load(path, allow_pickle=False)
        elif suffix == ".npz":
            with np.load(path, allow_pickle=False) as archive:
                names = list(archive.files)
                if key is None:
                    if "labels" in names:
                        key = "labels"
                    elif len(names) == 1:
                        key = names[0]
                    else:
                        raise ValueError(f"{where} holds the arrays {', '.join(names)}; say "
                                         "which one holds the labels (--key, key=...)")
                if key not in names:
                    raise ValueError(f"{where} has no array {key!r}; it holds "
                                     f"{', '.join(names)}")
                values = archive[key]
                where = f"{where}[{key!r}]"
        elif suffix == ".json":
            spec = json.loads(path.read_text(encoding="utf-8-sig"))
            if isinstance(spec, dict):
                if "labels" not in spec:
                    raise ValueError(f"{where}: a JSON object needs a 'labels' list")
                spec = spec["labels"]
            if not isinstance(spec, list):
                raise ValueError(f"{where}: needs a list of labels")
            values = np.array(spec, dtype=object) if spec else np.array([])
        else:
            text = path.read_text(encoding="utf-8-sig")
            lines = [line for line in text.splitlines() if not line.lstrip().startswith("#")]
            tokens = " ".join(lines).replace(",", " ").split()
            values = np.array(_parse_tokens(tokens), dtype=object)
    except UnicodeDecodeError:
        raise ValueError(f"{where}: not a text file; labels are read from .npy, .npz, "
                         ".json or text files") from None
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"{where}: cannot read labels ({exc})") from None
    return _as_label_array(values, where)


def _touching_regions(faces: np.ndarray, face_ids: np.ndarray) -> set:
    """Pairs of label ids whose triangles share an edge."""
    edges = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    _, edge_id = np.unique(edges, axis=0, return_inverse=True)
    order = np.argsort(edge_id.ravel(), kind="stable")
    sorted_ids = edge_id.ravel()[order]
    owner = np.repeat(np.arange(len(faces)), 3)[order]
    same = sorted_ids[1:] == sorted_ids[:-1]
    a, b = face_ids[owner[:-1][same]], face_ids[owner[1:][same]]
    differ = a != b
    return {(int(min(x, y)), int(max(x, y)))
            for x, y in zip(a[differ], b[differ], strict=True)}


def parents_from_labels(n_vertices: int, faces, labels, root: str | None = None,
                        names: list[str] | None = None) -> dict:
    """The part tree of painted labels: who touches whom, rooted at ``root``.

    Painted regions touch exactly along the joints (a limb touches its parent and its
    own children, nothing else; :func:`~sklmotion.segmentation.segment_from_labels`
    refuses other contacts), so the regions' contact graph is the part tree and only
    its root is a choice.

    Parameters
    ----------
    n_vertices : int
    faces : array-like of shape (n_faces, 3)
    labels : array-like of shape (n_vertices,) or (n_faces,)
        Part names, or integer ids with ``names``. Per-vertex labels become per-face
        labels by majority over the three corners, as in
        :func:`~sklmotion.segmentation.segment_from_labels`.
    root : str, optional
        The root part; default the part painted on the most vertices or faces (the
        torso of a body).
    names : list of str, optional
        Name of integer label 0, 1, ...; required for integer labels.

    Returns
    -------
    dict
        Part name -> parent name (``None`` for the root), root first, then breadth-first
        (children in the order of ``names``, else alphabetical): ready for
        :func:`~sklmotion.segmentation.segment_from_labels`.

    Raises
    ------
    ValueError
        Naming the parts: an unknown root, integer labels without names (or an id
        without a name), a part touching no other, or parts touching in a cycle (which
        two to repaint).

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> mesh = trimesh.creation.uv_sphere(radius=1.0, count=[16, 16])
    >>> z = mesh.vertices[:, 2]
    >>> labels = np.where(z > 0.7, "head", np.where(z < -0.7, "foot", "body"))
    >>> parents_from_labels(len(mesh.vertices), mesh.faces, labels)
    {'body': None, 'foot': 'body', 'head': 'body'}
    """
    faces = np.asarray(faces, dtype=np.int64)
    labels = _as_label_array(labels, "labels")
    if len(labels) not in (n_vertices, len(faces)):
        raise ValueError(f"labels has {len(labels)} entries: expected one per vertex "
                         f"({n_vertices}) or per face ({len(faces)})")
    names = _label_names(labels, names)
    lookup = {n: k for k, n in enumerate(names)}
    ids = (np.array([lookup[v] for v in labels.tolist()], dtype=np.int64)
           if labels.dtype.kind == "U" else labels)
    if len(labels) == n_vertices:
        corner = np.sort(ids[faces], axis=1)
        face_ids = np.where((corner[:, 0] == corner[:, 1]) | (corner[:, 1] == corner[:, 2]),
                            corner[:, 1], corner[:, 0])
    else:
        face_ids = ids
    present = sorted(set(face_ids.tolist()))
    if root is None:
        root = names[int(np.argmax(np.bincount(ids, minlength=len(names))))]
    elif root not in [names[i] for i in present]:
        raise ValueError(f"root {root!r} is not one of the painted parts "
                         f"({', '.join(names[i] for i in present)})")
    neighbours = {i: set() for i in present}
    for a, b in _touching_regions(faces, face_ids):
        neighbours[a].add(b)
        neighbours[b].add(a)
    lonely = [names[i] for i in present if not neighbours[i] and len(present) > 1]
    if lonely:
        raise ValueError(f"part {lonely[0]!r} touches no other painted part; every part "
                         "must share a joint with its parent")
    parents = {root: None}
    queue = [lookup[root]]
    while queue:
        current = queue.pop(0)
        for other in sorted(neighbours[current]):  # in the order of names
            if names[other] == parents[names[current]]:
                continue
            if names[other] in parents:
                raise ValueError(
                    f"parts {names[current]!r} and {names[other]!r} touch, and both are "
                    f"already in the tree rooted at {root!r}: a painted part may touch only "
                    "its parent and its children (repaint where those two meet)")
            parents[names[other]] = names[current]
            queue.append(other)
    apart = [names[i] for i in present if names[i] not in parents]
    if apart:
        raise ValueError(f"part {apart[0]!r} is not connected to {root!r} through touching "
                         "painted parts; every part must share a joint with its parent")
    return parents


def _label_names(labels: np.ndarray, names: list[str] | None) -> list[str]:
    if labels.dtype.kind == "U":
        present = sorted(set(labels.tolist()))
        if names is None:
            return present
        missing = [v for v in present if v not in names]
        if missing:
            raise ValueError(f"label {missing[0]!r} is not one of the names "
                             f"({', '.join(names)})")
        return list(names)
    if names is None:
        raise ValueError("the labels are integer ids: give the part name of each id "
                         "(names, --names torso,left_arm,...); both subjects' parts are "
                         "matched by name")
    names = list(names)
    if len(set(names)) != len(names):
        raise ValueError(f"names repeat a part name: {', '.join(names)}")
    if labels.min() < 0 or labels.max() >= len(names):
        bad = sorted(set(labels[(labels < 0) | (labels >= len(names))].tolist()))
        shown = ", ".join(map(str, bad[:10])) + (", ..." if len(bad) > 10 else "")
        raise ValueError(f"label id{'s' if len(bad) > 1 else ''} {shown} "
                         f"{'have' if len(bad) > 1 else 'has'} no name: {len(names)} names "
                         f"cover ids 0 to {len(names) - 1}")
    return names


def segmentation_from_spec(spec, n_vertices: int, faces):
    """A :class:`~sklmotion.segmentation.Segmentation` from a segmentation file's object.

    Raises ``ValueError`` naming what is wrong (no part tree, a loop that is not two
    lists, a file written for a mesh with another vertex count, or what
    :func:`~sklmotion.segmentation.segment_from_curves` /
    :func:`~sklmotion.segmentation.segment_from_labels` refuse).
    """
    from sklmotion.segmentation import segment_from_curves, segment_from_labels

    if not isinstance(spec, dict) or "parents" not in spec or not (
            "curves" in spec or "labels" in spec):
        raise ValueError("needs 'parents' and 'curves' or 'labels'")
    stored = spec.get("n_vertices")
    if stored is not None and stored != n_vertices:
        raise ValueError(f"written for a mesh of {stored} vertices; this mesh has "
                         f"{n_vertices} (the other subject's segmentation?)")
    digest = spec.get("mesh_digest")
    if digest is not None and digest != mesh_fingerprint(faces, n_vertices).digest:
        raise ValueError("written for a mesh with the same vertex count but other triangles "
                         "or another vertex numbering (a mesh re-exported with its vertices "
                         "reordered?): segment a capture of this subject as it is")
    if "curves" in spec:
        if not isinstance(spec["curves"], dict):
            raise ValueError("'curves' must map each limb to [parent-side loop, "
                             "child-side loop]")
        curves = {}
        for c, loops in spec["curves"].items():
            if not isinstance(loops, list) or len(loops) != 2:
                raise ValueError(f"curves[{c!r}] must be [parent-side loop, child-side "
                                 "loop] (two lists of vertex ids)")
            curves[c] = tuple(np.asarray(loop, np.int64) for loop in loops)
        return segment_from_curves(n_vertices, faces, spec["parents"], curves)
    width = {"band_width": spec["band_width"]} if "band_width" in spec else {}
    return segment_from_labels(n_vertices, faces, spec["labels"], spec["parents"], **width)


def load_segmentation(path: str | os.PathLike, n_vertices: int, faces):
    """Read a segmentation file (see :mod:`sklmotion.io`) for a mesh.

    Parameters
    ----------
    path : path-like
        JSON file as :func:`save_segmentation` writes it, or with painted ``labels``.
    n_vertices : int
    faces : array-like of shape (n_faces, 3)
        The mesh the file segments.

    Returns
    -------
    Segmentation

    Raises
    ------
    ValueError
        Naming the file and the problem.
    """
    path = Path(path)
    try:
        spec = json.loads(path.read_text(encoding="utf-8-sig"))
    except FileNotFoundError:
        raise
    except (OSError, ValueError) as exc:  # JSONDecodeError, UnicodeDecodeError
        raise ValueError(f"{path}: cannot read JSON ({exc})") from None
    try:
        return segmentation_from_spec(spec, n_vertices, faces)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{path}: {exc}") from None


def save_segmentation(segmentation, path: str | os.PathLike, overwrite: bool = False) -> Path:
    """Write a segmentation as the JSON file ``sklmotion fit`` reads.

    The file holds the vertex count, a digest of the mesh's triangles
    (:func:`~sklmotion.fingerprint.mesh_fingerprint`), the part tree and each limb's two
    loops (vertex ids from 0, in loop order), so reading it back rebuilds the same parts
    and bands with
    :func:`~sklmotion.segmentation.segment_from_curves`, whichever way the segmentation
    was made. Written atomically; an existing file is replaced only with ``overwrite``.

    Returns
    -------
    Path
        The file written.
    """
    spec = {"n_vertices": int(segmentation.n_vertices),
            "mesh_digest": mesh_fingerprint(segmentation.faces,
                                            segmentation.n_vertices).digest,
            "parents": dict(segmentation.parents),
            "curves": {c: [np.asarray(a).tolist(), np.asarray(b).tolist()]
                       for c, (a, b) in segmentation.loops.items()}}
    text = json.dumps(spec)
    return atomic_write(path, lambda fh: fh.write(text.encode("utf-8")), overwrite)
