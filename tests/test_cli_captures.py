"""The command line on captures as a user has them: folders of OBJ and PLY frames with no
``sequence.json`` (a capture studio's export), segmentations and pairs as JSON files.

Each test reproduces what a new user met following the README (failing before its fix).
The subjects are small tube meshes (98 and 142 vertices), so a fit takes a fraction of a
second.
"""

from __future__ import annotations

import json

import pytest
from _tube import bend_sequence, three_part_tube

from sklmotion.cli import main
from sklmotion.io import SIDECAR_NAME, save_sequence
from sklmotion.sequence import MeshSequence

KEYPOSES = [[0, 0], [12, 24], [23, 46]]


def _export(sequence: MeshSequence, folder, fmt: str) -> None:
    """Frames as a capture tool writes them: one mesh file each, no sidecar."""
    save_sequence(sequence, folder, format=fmt)
    (folder / SIDECAR_NAME).unlink()


def _segmentation_json(seg) -> dict:
    return {"parents": seg.parents,
            "curves": {c: [a.tolist(), b.tolist()] for c, (a, b) in seg.loops.items()}}


@pytest.fixture(scope="module")
def captures(tmp_path_factory):
    """Source "dan" at 25 fps as OBJ frames, target "thomas" at 50 fps as PLY frames
    (twice as many frames per motion), two training motions, a novel motion of each."""
    root = tmp_path_factory.mktemp("captures")
    vs, fs, seg_s = three_part_tube(12, 8)
    vt, ft, seg_t = three_part_tube(15, 9)
    for who in ("dan", "thomas"):
        (root / who).mkdir()
    pairs = []
    for k, motion in enumerate(("walk", "run", "duck")):
        source = MeshSequence(bend_sequence(vs, 24, k), fs, fps=25, name=motion)
        target = MeshSequence(bend_sequence(vt, 48, 10 + k), ft, fps=50, name=motion)
        _export(source, root / "dan" / motion, "obj")
        _export(target, root / "thomas" / motion, "ply")
        if motion != "duck":
            pairs.append({"source": f"dan/{motion}", "target": f"thomas/{motion}",
                          "keyposes": KEYPOSES})
    for who, seg in (("dan", seg_s), ("thomas", seg_t)):
        (root / f"{who}_parts.json").write_text(json.dumps(_segmentation_json(seg)))
    spec = {"pairs": pairs, "source_segmentation": "dan_parts.json",
            "target_segmentation": "thomas_parts.json"}
    (root / "train_pairs.json").write_text(json.dumps(spec))
    assert main(["fit", str(root / "train_pairs.json"), "--model",
                 str(root / "model.skops"), "--n-components", "3"]) == 0
    return root


def _run(args, capsys):
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    return code, out, err


def test_inspect_reads_the_skops_model_that_fit_writes(captures, capsys):
    root = captures
    code, out, err = _run(["inspect", root / "model.skops", root / "dan" / "duck",
                           root / "thomas" / "duck", "--scale", "1000", "--unit", "mm"],
                          capsys)
    assert code == 0, err
    assert "corrected" in out and "limb placement share" in out
