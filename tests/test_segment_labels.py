"""From painted per-vertex labels to the segmentation file ``sklmotion fit`` reads:
``sklmotion segment``, :func:`sklmotion.io.read_labels`,
:func:`sklmotion.segmentation.parents_from_labels` and the segmentation file's writer and
reader. Before ``sklmotion segment`` a user with a label file had no documented way to
the file ``fit`` reads but to write the JSON by hand."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from sklmotion.cli import load_pairs_file, main
from sklmotion.datasets import make_subject
from sklmotion.io import (
    load_segmentation,
    read_labels,
    save_segmentation,
    save_sequence,
)
from sklmotion.segmentation import parents_from_labels, segment_from_labels
from sklmotion.sequence import MeshSequence


@pytest.fixture(scope="module")
def subject():
    return make_subject(900, random_state=1)


def _painted(segmentation) -> np.ndarray:
    """One part name per vertex, each band painted as its child part."""
    labels = np.empty(segmentation.n_vertices, dtype=object)
    for name in segmentation.names:  # root first: children paint over their bands
        labels[segmentation.parts[name]] = name
    return labels.astype(str)


def _sphere_regions(kind: str):
    mesh = trimesh.creation.uv_sphere(radius=1.0, count=[24, 24])
    x, y, z = mesh.vertices.T
    if kind == "chain":
        labels = np.where(z > 0.7, "cap", np.where(z < -0.7, "foot", "body"))
    else:  # three wedges around the z axis: each touches the other two
        angle = np.arctan2(y, x)
        labels = np.where(angle < -1.0, "a", np.where(angle < 1.2, "b", "c"))
    return len(mesh.vertices), mesh.faces, labels


def _same_segmentation(a, b) -> None:
    assert a.parents == b.parents
    for name in a.names:
        np.testing.assert_array_equal(a.parts[name], b.parts[name])
    for child in a.bands:
        np.testing.assert_array_equal(a.bands[child], b.bands[child])


def test_parents_from_labels_reads_the_tree_from_which_parts_touch(subject):
    labels = _painted(subject.segmentation)
    parents = parents_from_labels(subject.n_vertices, subject.faces, labels)
    assert parents == subject.segmentation.parents and next(iter(parents)) == "torso"
    names = ["torso", "right_leg", "left_leg", "right_arm", "left_arm"]
    ids = np.array([names.index(v) for v in labels])
    assert list(parents_from_labels(subject.n_vertices, subject.faces, ids, names=names)) \
        == names  # children in the order of the names


def test_parents_from_labels_roots_a_chain_where_asked():
    n, faces, labels = _sphere_regions("chain")
    assert parents_from_labels(n, faces, labels) == {"body": None, "cap": "body",
                                                     "foot": "body"}
    assert parents_from_labels(n, faces, labels, root="cap") == {
        "cap": None, "body": "cap", "foot": "body"}


def test_parents_from_labels_names_a_cycle_and_integer_labels_without_names():
    n, faces, labels = _sphere_regions("wedges")
    with pytest.raises(ValueError, match="touch, and both are already in the tree"):
        parents_from_labels(n, faces, labels)
    n, faces, labels = _sphere_regions("chain")
    ids = np.unique(labels, return_inverse=True)[1]
    with pytest.raises(ValueError, match="integer ids: give the part name"):
        parents_from_labels(n, faces, ids)
    with pytest.raises(ValueError, match="label id 2 has no name"):
        parents_from_labels(n, faces, ids, names=["body", "cap"])
    assert parents_from_labels(n, faces, ids, names=["body", "cap", "foot"]) == {
        "body": None, "cap": "body", "foot": "body"}
    with pytest.raises(ValueError, match="root 'head' is not one of the painted parts"):
        parents_from_labels(n, faces, labels, root="head")


@pytest.mark.parametrize("suffix", ["txt", "csv", "json", "json-object", "npy", "npz"])
def test_read_labels_reads_every_format_it_documents(tmp_path, suffix):
    names = np.array(["torso", "left_arm", "torso", "left_leg"])
    ids = np.array([0, 3, 0, 2])
    if suffix == "txt":  # names, one per line, a comment line
        path = tmp_path / "labels.txt"
        path.write_text("# painted in Blender\n" + "\n".join(names) + "\n")
        expected = names
    elif suffix == "csv":  # integer ids separated by commas
        path = tmp_path / "labels.csv"
        path.write_text(",".join(map(str, ids)))
        expected = ids
    elif suffix == "json":
        path = tmp_path / "labels.json"
        path.write_text(json.dumps(ids.tolist()))
        expected = ids
    elif suffix == "json-object":
        path = tmp_path / "labels.json"
        path.write_text(json.dumps({"labels": names.tolist()}))
        expected = names
    elif suffix == "npy":
        path = tmp_path / "labels.npy"
        np.save(path, ids.astype(np.int8))
        expected = ids
    else:
        path = tmp_path / "labels.npz"
        np.savez(path, core=ids, weights=np.ones((4, 5)))
        expected = ids
    got = read_labels(path, key="core" if suffix == "npz" else None)
    np.testing.assert_array_equal(got, expected)
    assert got.dtype.kind == ("U" if expected.dtype.kind == "U" else "i")


def test_read_labels_names_bad_files(tmp_path):
    mixed = tmp_path / "mixed.json"
    mixed.write_text(json.dumps(["torso", 1]))
    with pytest.raises(ValueError, match="mixed.json: labels must be all part names or all"):
        read_labels(mixed)
    archive = tmp_path / "parts.npz"
    np.savez(archive, core=np.zeros(3), weights=np.ones(3))
    with pytest.raises(ValueError, match="holds the arrays core, weights; say which"):
        read_labels(archive)
    with pytest.raises(ValueError, match="has no array 'labels'"):
        read_labels(archive, key="labels")
    fractional = tmp_path / "f.npy"
    np.save(fractional, np.array([0.0, 0.5]))
    with pytest.raises(ValueError, match="fractional"):
        read_labels(fractional)


def test_saved_segmentation_reads_back_the_same_parts_and_bands(subject, tmp_path):
    seg = segment_from_labels(subject.n_vertices, subject.faces,
                              _painted(subject.segmentation), subject.segmentation.parents)
    path = save_segmentation(seg, tmp_path / "parts.json")
    _same_segmentation(load_segmentation(path, subject.n_vertices, subject.faces), seg)
    with pytest.raises(FileExistsError):
        save_segmentation(seg, path)
    order = np.random.default_rng(0).permutation(subject.n_vertices)  # a re-export
    renumbered = np.argsort(order)[subject.faces]
    with pytest.raises(ValueError, match="same vertex count but other triangles or another "
                                         "vertex numbering"):
        load_segmentation(path, subject.n_vertices, renumbered)
    other = make_subject(800, random_state=2)
    with pytest.raises(ValueError, match="written for a mesh of 900 vertices; this mesh "
                                         "has 800 .the other subject's segmentation"):
        load_segmentation(path, other.n_vertices, other.faces)


def _run(args, capsys):
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    return code, out, err


def test_segment_command_writes_the_file_fit_reads(subject, tmp_path, capsys):
    mesh = tmp_path / "rest.obj"
    mesh.write_text("".join(f"v {x:.17g} {y:.17g} {z:.17g}\n" for x, y, z in subject.vertices)
                    + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in subject.faces))
    names = list(subject.segmentation.parents)
    painted = _painted(subject.segmentation)
    ids = np.array([names.index(v) for v in painted])
    np.save(tmp_path / "labels.npy", ids)
    code, out, err = _run(["segment", mesh, tmp_path / "labels.npy", "--out",
                           tmp_path / "parts.json", "--names", ",".join(names)], capsys)
    assert code == 0, err
    assert "root torso" in out and "left_arm (parent torso)" in out
    direct = segment_from_labels(subject.n_vertices, subject.faces, painted,
                                 subject.segmentation.parents)
    # the pairs file of `sklmotion fit` takes it as a segmentation
    save_sequence(MeshSequence(np.repeat(subject.vertices[None], 3, axis=0), subject.faces),
                  tmp_path / "still.npz")
    (tmp_path / "pairs.json").write_text(json.dumps({
        "pairs": [{"source": "still.npz", "target": "still.npz", "keyposes": [[0, 0]]}],
        "source_segmentation": "parts.json", "target_segmentation": "parts.json"}))
    loaded = load_pairs_file(tmp_path / "pairs.json")
    _same_segmentation(loaded["source_segmentation"], direct)
    # a second run does not replace the file unless asked
    before = (tmp_path / "parts.json").read_bytes()
    code, _, err = _run(["segment", mesh, tmp_path / "labels.npy", "--out",
                         tmp_path / "parts.json", "--names", ",".join(names),
                         "--band-width", "1"], capsys)
    assert code == 2 and "--overwrite" in err
    assert (tmp_path / "parts.json").read_bytes() == before


@pytest.mark.parametrize("args, message", [
    ([], "the labels are integer ids: give the part name of each id"),
    (["--names", "torso,left_arm"], "label ids 2, 3, 4 have no name: 2 names cover ids 0"),
    (["--root", "head", "--names", "torso,left_arm,right_arm,left_leg,right_leg"],
     "root 'head' is not one of the painted parts"),
])
def test_segment_command_names_the_label_file_and_the_problem(subject, tmp_path, capsys,
                                                              args, message):
    save_sequence(MeshSequence(subject.vertices[None], subject.faces), tmp_path / "rest.npz")
    names = list(subject.segmentation.parents)
    np.save(tmp_path / "labels.npy",
            np.array([names.index(v) for v in _painted(subject.segmentation)]))
    code, _, err = _run(["segment", tmp_path / "rest.npz", tmp_path / "labels.npy",
                         "--out", tmp_path / "parts.json", *args], capsys)
    assert code == 2
    assert f"{tmp_path / 'labels.npy'}: " in err and message in err
    assert not (tmp_path / "parts.json").exists()


def test_segment_command_names_labels_of_the_other_subject(subject, tmp_path, capsys):
    save_sequence(MeshSequence(subject.vertices[None], subject.faces), tmp_path / "rest.npz")
    (tmp_path / "labels.txt").write_text("\n".join(["torso"] * 600))
    code, _, err = _run(["segment", tmp_path / "rest.npz", tmp_path / "labels.txt",
                         "--out", tmp_path / "parts.json"], capsys)
    assert code == 2 and "labels has 600 entries: expected one per vertex (900)" in err
