"""The ``sklmotion`` command line: the demo writes the dataset and refuses to clobber."""

import json

import numpy as np
import pytest

from sklmotion.cli import DEMO_STEPS, demo_outputs, main
from sklmotion.io import load_sequence, save_sequence
from sklmotion.persistence import load_model
from sklmotion.sequence import MeshSequence


@pytest.fixture(scope="module")
def demo_dir(tmp_path_factory):
    """One quick demo run into a folder that already holds a file of the user's."""
    out = tmp_path_factory.mktemp("demo")
    (out / "notes.txt").write_text("mine")
    assert main(["demo", "--out", str(out), "--quick", "--overwrite"]) == 0
    return out


def test_demo_writes_dataset_and_preview(demo_dir, capsys):
    root = demo_dir / "dataset"
    walk_s = load_sequence(root / "source" / "walk.npz")
    walk_t = load_sequence(root / "target" / "walk.npz")
    assert walk_s.fps == 25.0 and walk_t.fps == 50.0
    assert walk_s.n_vertices != walk_t.n_vertices
    assert (root / "target" / "duck.npz").is_file()
    pc2 = load_sequence(root / "blender" / "source_walk.pc2")
    np.testing.assert_allclose(pc2.vertices, walk_s.vertices, atol=1e-5)  # float32 cache
    meta = json.loads((root / "pairs.json").read_text())
    pairs = {p["kind"]: p for p in meta["pairs"]}
    assert set(pairs) == {"walk", "duck"}
    assert pairs["walk"]["split"] == "train" and pairs["duck"]["split"] == "test"
    assert len(pairs["walk"]["correspondence"]) == walk_s.n_frames
    assert len(pairs["walk"]["keyposes"]) == 5
    png = demo_dir / "preview.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000


def test_demo_refuses_non_empty_output_without_overwrite(demo_dir, capsys):
    before = (demo_dir / "preview.png").stat().st_mtime_ns
    assert main(["demo", "--out", str(demo_dir), "--quick"]) == 2
    err = capsys.readouterr().err
    assert "not empty" in err and "--overwrite" in err and "Traceback" not in err
    assert (demo_dir / "preview.png").stat().st_mtime_ns == before


def test_demo_with_overwrite_keeps_foreign_files(demo_dir):
    assert (demo_dir / "notes.txt").read_text() == "mine"


def test_demo_outputs_lists_what_the_demo_writes(demo_dir):
    written = {p for p in demo_dir.rglob("*") if p.is_file()} - {demo_dir / "notes.txt"}
    assert written == set(demo_outputs(demo_dir, quick=True))


def test_demo_refuses_a_folder_in_the_way_before_any_work(tmp_path, capsys):
    (tmp_path / "transfer" / "duck.npz").mkdir(parents=True)
    assert main(["demo", "--out", str(tmp_path), "--quick", "--overwrite"]) == 2
    captured = capsys.readouterr()
    assert "duck.npz is a folder" in captured.err and "[1/" not in captured.out
    assert not (tmp_path / "dataset").exists()


def test_usage_errors_exit_2(tmp_path, capsys):
    assert main([]) == 2
    assert main(["demo"]) == 2  # --out is required
    assert main(["demo", "--out", str(tmp_path), "--seed", "x"]) == 2
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["demo", "--out", str(f)]) == 2
    assert "is a file" in capsys.readouterr().err
    assert main(["demo", "--out", str(tmp_path / "no" / "such")]) == 2
    assert main(["--version"]) == 0


def test_demo_is_made_of_named_steps():
    titles = [t for t, _ in DEMO_STEPS]
    assert titles[0].startswith("build") and len(titles) >= 3


def test_demo_transfers_the_novel_motion(demo_dir, capsys):
    out = load_sequence(demo_dir / "transfer" / "duck.pc2")
    walk_t = load_sequence(demo_dir / "dataset" / "target" / "walk.npz")
    duck_s = load_sequence(demo_dir / "dataset" / "source" / "duck.npz")
    assert out.n_vertices == walk_t.n_vertices and out.n_frames == duck_s.n_frames
    np.testing.assert_array_equal(out.faces, walk_t.faces)
    assert np.all(np.isfinite(out.vertices))
    png = demo_dir / "transfer.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_demo_draws_the_truth_at_the_source_s_frame_times():
    from sklmotion._demo import truth_at_source_frames
    from sklmotion.datasets.transfer import make_transfer_dataset

    pair = make_transfer_dataset(0, train_kinds=("walk",), test_kinds=("duck",)).test[0]
    assert pair.target.fps == 2 * pair.source.fps  # the labels would say half the time
    truth = truth_at_source_frames(pair)
    assert truth.fps == pair.source.fps and truth.n_frames == pair.source.n_frames
    np.testing.assert_array_equal(truth.vertices[7], pair.target.vertices[pair.correspondence[7]])
    np.testing.assert_array_equal(truth.metadata["phase"],
                                  pair.target.metadata["phase"][pair.correspondence])


@pytest.fixture(scope="module")
def demo_model(demo_dir, tmp_path_factory):
    pairs = demo_dir / "dataset" / "train_pairs.json"  # written by the demo for `fit`
    model = tmp_path_factory.mktemp("model") / "model.skops"
    assert main(["fit", str(pairs), "--model", str(model), "--n-components", "6"]) == 0
    assert load_model(model).mirrored_  # the demo's pairs file names the rest poses
    return model


def test_fit_mirrors_the_pairs_with_the_rest_poses_of_the_pairs_file(tmp_path, demo_dir,
                                                                       capsys):
    spec = json.loads((demo_dir / "dataset" / "train_pairs.json").read_text())
    assert spec["source_rest"] == "source_rest.obj"  # written by the demo
    root = demo_dir / "dataset"
    # the target's rest mesh with its vertices in another order (its triangles renumbered)
    from sklmotion.io import read_mesh

    vertices, faces = read_mesh(root / "target_rest.obj")
    order = np.random.default_rng(0).permutation(len(vertices))
    (tmp_path / "shuffled.obj").write_text("".join(f"v {x} {y} {z}\n" for x, y, z in
                                                   vertices[order]) + "".join(
        f"f {a} {b} {c}\n" for a, b, c in np.argsort(order)[faces] + 1))
    (root / "shuffled_rest.obj").write_bytes((tmp_path / "shuffled.obj").read_bytes())
    def fit(pairs: dict, model: str, *options: str) -> int:
        """``sklmotion fit`` on a pairs file holding ``pairs``, beside the demo's data."""
        path = root / "test_pairs.json"
        path.write_text(json.dumps(pairs))
        try:
            return main(["fit", str(path), "--model", str(tmp_path / model), *options])
        finally:
            path.unlink()

    for change, message in (({"target_rest": None}, "source_rest is given but not "
                                                    "target_rest"),
                            ({"target_rest": "source_rest.obj"}, "it must be the same mesh"),
                            ({"target_rest": "shuffled_rest.obj"}, "other triangles")):
        bad = {k: v for k, v in {**spec, **change}.items() if v is not None}
        assert fit(bad, "m.skops") == 2
        assert message in capsys.readouterr().err
    (root / "shuffled_rest.obj").unlink()
    # whole-body mode (no segmentations): the rest poses are read, the pairs not mirrored
    whole = {k: v for k, v in spec.items() if not k.endswith("_segmentation")}
    assert fit(whole, "w.skops", "--n-components", "4") == 0
    assert "mirror images help models of body parts only" in capsys.readouterr().out
    # no rest poses: the most symmetric training frames are looked for; the quick demo's
    # one walk has none (its best frame, which fit names, is over 1% from symmetric)
    plain = {k: v for k, v in spec.items() if not k.endswith("_rest")}
    assert fit(plain, "p.skops", "--n-components", "6") == 0
    out = capsys.readouterr().out
    model = load_model(tmp_path / "p.skops")
    assert not model.mirrored_
    who, pose = list(model.mirror_poses_.items())[-1]
    assert pose["asymmetry"] > 0.01
    assert f"no training frame is a symmetric pose (the nearest, {who}: frame " \
        f"{pose['frame']} of " in out and f"{pose['asymmetry']:.2%}" in out


# the 6-component model of one walk and its mirror image predicts 2-3 of the duck's
# 120 000 leg triangles folded, and says so: a warning, not a failure here
_FOLDS_REPORTED = pytest.mark.filterwarnings(
    "ignore::sklmotion.reconstruct.correction.DegenerateTriangleWarning")


@_FOLDS_REPORTED
def test_fit_and_transfer_own_captures(tmp_path, demo_dir, demo_model, capsys):
    pairs = demo_dir / "dataset" / "train_pairs.json"
    model = demo_model
    assert model.is_file()
    assert main(["fit", str(pairs), "--model", str(model)]) == 2  # refuses to overwrite
    assert "exists" in capsys.readouterr().err
    duck = demo_dir / "dataset" / "source" / "duck.npz"
    out = tmp_path / "duck_frames"
    assert main(["transfer", str(model), str(duck), "--out", str(out),
                 "--preview", str(tmp_path / "p.png")]) == 0
    seq = load_sequence(out)
    assert seq.n_frames == load_sequence(duck).n_frames
    assert (tmp_path / "p.png").is_file()
    printed = capsys.readouterr().out
    assert "posterior std" in printed and "left_arm" in printed
    # an existing output is refused (a user error), and left as it was
    assert main(["transfer", str(model), str(duck), "--out", str(out)]) == 2
    assert load_sequence(out).n_frames == seq.n_frames


def test_fit_reports_bad_pairs_files(tmp_path, demo_dir, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    assert main(["fit", str(bad), "--model", str(tmp_path / "m.joblib")]) == 2
    assert "not valid JSON" in capsys.readouterr().err
    bad.write_text(json.dumps({"pairs": [{"source": "nope.npz"}]}))
    assert main(["fit", str(bad), "--model", str(tmp_path / "m.joblib")]) == 2
    assert "pairs[0] needs" in capsys.readouterr().err
    missing = tmp_path / "missing.json"
    missing.write_text(json.dumps({"pairs": [{"source": "nope.npz", "target": "nope.npz",
                                              "keyposes": [[0, 0]]}]}))
    assert main(["fit", str(missing), "--model", str(tmp_path / "m.joblib")]) == 2
    assert "nope.npz" in capsys.readouterr().err
    assert not (tmp_path / "m.joblib").exists()
    pairs = demo_dir / "dataset" / "train_pairs.json"
    assert main(["fit", str(pairs), "--model", str(tmp_path / "m.joblib"),
                 "--keypose-tolerance", "-1"]) == 2
    assert "argument --keypose-tolerance: must be at least 0" in capsys.readouterr().err
    assert not (tmp_path / "m.joblib").exists()


@_FOLDS_REPORTED
def test_contact_window_holds_the_feet_of_a_jittering_capture(tmp_path, demo_dir, demo_model,
                                                              capsys):
    # the duck with its whole body shifted by 2 mm of noise in every frame
    duck = load_sequence(demo_dir / "dataset" / "source" / "duck.npz")
    noise = 0.002 * np.random.default_rng(0).normal(size=(duck.n_frames, 1, 3))
    shaky = tmp_path / "shaky.npz"
    save_sequence(MeshSequence(duck.vertices + noise, duck.faces, fps=duck.fps), shaky)

    def standing(*options):
        capsys.readouterr()
        out = tmp_path / f"out{len(options)}.npz"
        assert main(["transfer", str(demo_model), str(shaky), "--out", str(out),
                     *options]) == 0
        line = [ln for ln in capsys.readouterr().out.splitlines() if "foot stands" in ln][0]
        return int(line.split("% of")[0].split()[-1])

    assert standing() < 50 < 90 < standing("--contact-window", "0.2")
    assert main(["transfer", str(demo_model), str(shaky), "--out", str(tmp_path / "x.npz"),
                 "--contact-window", "-1"]) == 2
    assert "--contact-window" in capsys.readouterr().err
