"""error_budget: each block swapped for its truth, on small synthetic subjects."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sklmotion.datasets.body import make_subject
from sklmotion.datasets.transfer import make_transfer_dataset
from sklmotion.evaluation import error_budget, placement_metrics
from sklmotion.sequence import MeshSequence
from sklmotion.transfer import MotionTransfer


@pytest.fixture(scope="module")
def data():
    source = make_subject(900, {"height": 1.65, "girth": 1.15}, name="source", random_state=1)
    target = make_subject(1400, {"height": 1.85, "girth": 0.9}, name="target", random_state=2)
    return make_transfer_dataset(0, subjects=(source, target),
                                 train_kinds=("walk", "jump"), test_kinds=("walk",))


@pytest.fixture(scope="module")
def source(data):
    s = data.test[0].source  # a short clip keeps the dozen reconstructions cheap
    return MeshSequence(s.vertices[:12], s.faces, fps=s.fps)


@pytest.fixture(scope="module")
def model(data):
    # without the part correction the limbs reach the stitching exactly as placed; the
    # band re-attachment keeps the bands of limb and torso together, so the stitching
    # barely moves a limb
    return MotionTransfer(n_components=6, correction=False, child_placement=False,
                          random_state=0).fit(
        [p.source for p in data.train], [p.target for p in data.train],
        [p.keyposes for p in data.train],
        source_segmentation=data.source.segmentation,
        target_segmentation=data.target.segmentation)


@pytest.fixture(scope="module")
def output(source, model):
    return model.transfer(source)


def _moved_limb(seq: MeshSequence, seg, limb: str, angle: float) -> MeshSequence:
    """``seq`` with one limb turned rigidly about its band centre, every frame."""
    V = seq.vertices.copy()
    idx = seg.parts[limb]
    centre = V[:, seg.bands[limb]].mean(axis=1, keepdims=True)
    R = Rotation.from_rotvec([angle, 0.3 * angle, 0.0]).as_matrix()
    V[:, idx] = (V[:, idx] - centre) @ R.T + centre
    return MeshSequence(V, seq.faces, fps=seq.fps)


def test_budget_of_the_output_itself_is_zero(source, model, output):
    budget = error_budget(model, source, output, np.arange(source.n_frames))
    scale = np.ptp(output.vertices[0], axis=0).max()
    assert budget["corrected"]["shape"] < 1e-9 * scale
    assert budget["corrected"]["placed"] < 1e-9 * scale
    # placement metrics of the output: on the ground it stands on, planted feet
    assert budget.placement["floor_error"] < 1e-9 * scale
    assert 0 <= budget.placement["foot_skating"] < 0.05
    skating = 1000 * budget.placement["foot_skating"]
    assert f"feet skating {skating:.3g} mm/s, floor error " in budget.to_table(1000, "mm")
    assert f"feet skating {budget.placement['foot_skating']:.3g} per second" in \
        budget.to_table()
    # nothing left to remove: no share (it was a ratio of rounding errors)
    assert np.isnan(budget.share("parts")) and np.isnan(budget.placement_share)
    parts_row = next(r for r in budget.to_table().splitlines() if r.startswith("parts "))
    assert " - " in parts_row and "%" not in parts_row
    # the output's own world placement is the true one: placed as the truth, the
    # output's aligned shapes are the output again
    assert budget["rigid"]["placed"] < 1e-3 * scale
    assert budget["floor"]["placed"] == pytest.approx(budget["floor"]["shape"], rel=1e-6)
    assert budget["raw"]["shape"] > 1e-6 * scale  # the stitching does change it
    for limb in budget.children:  # a limb already where the truth has it stays there
        assert budget[f"placement {limb}"]["shape"] < 1e-4 * scale
        # and, placed anew by the grounded placement, lands where the output stands
        assert budget[f"placement {limb}"]["placed"] < 1e-3 * scale
    # the truth is a shape the model itself placed: placing its floor lands on it too
    assert budget["world placement"]["shape"] == budget["floor"]["shape"]
    assert budget["world placement"]["placed"] < 1e-3 * scale


def test_world_placement_row_finds_a_target_standing_elsewhere(source, model, output):
    # the same motion captured 0.3 m to the side: every shape is right, only the world
    # placement is wrong, and every variant placed by the model keeps that error
    V = output.vertices.copy()
    V[..., 0] += 0.3
    budget = error_budget(model, source, MeshSequence(V, output.faces, fps=output.fps),
                          np.arange(source.n_frames))
    assert budget["world placement"]["placed"] == pytest.approx(0.3, rel=0.01)
    assert budget["parts"]["placed"] == pytest.approx(0.3, rel=0.01)
    assert budget["rigid"]["placed"] < 1e-3  # the true placement fixes it
    assert budget["world placement"]["shape"] == pytest.approx(budget["floor"]["shape"])
    assert "world placement" in budget.to_table(1000, "mm")


def test_integrated_placement_has_no_world_placement_row(data, source):
    model = MotionTransfer(n_components=6, correction=False, child_placement=False,
                           placement="integrated", random_state=0).fit(
        [p.source for p in data.train], [p.target for p in data.train],
        [p.keyposes for p in data.train],
        source_segmentation=data.source.segmentation,
        target_segmentation=data.target.segmentation)
    output = model.transfer(source)
    budget = error_budget(model, source, output, np.arange(source.n_frames))
    names = [row["name"] for row in budget.rows]
    assert "world placement" not in names and "floor" in names
    scale = np.ptp(output.vertices[0], axis=0).max()
    for limb in budget.children:  # each variant takes the output's own placement
        assert budget[f"placement {limb}"]["placed"] < 1e-4 * scale


def test_a_misplaced_limb_is_found(source, model, output):
    seg = model.target_parts_.segmentation_
    limb = budget_limb = seg.children(seg.root)[0]
    truth = _moved_limb(output, seg, limb, 0.4)
    budget = error_budget(model, source, truth, np.arange(source.n_frames))
    total = budget["corrected"]["shape"]
    assert budget[f"placement {budget_limb}"]["shape"] < 0.3 * total
    for other in budget.children:
        if other != limb:
            assert budget[f"placement {other}"]["shape"] > 0.9 * total
    assert budget.placement_share > 0.9
    table = budget.to_table(1000, "mm")
    assert f"placement {limb}" in table and "floor" in table


def test_placement_metrics_on_chosen_frames(model, output):
    full = placement_metrics(model, output, output.vertices)  # the output as its own truth
    assert full["floor_error"] < 1e-9 and 0 < full["contact_share"] <= 1
    every_other = np.arange(0, output.n_frames, 2)
    lowered = output.vertices[every_other].copy()
    lowered[..., 2] -= 0.01  # the truth 1 cm lower in the compared frames
    part = placement_metrics(model, output, lowered, frames=every_other)
    touching = output.metadata["contacts"][every_other].any(axis=1)
    assert touching.any() and part["floor_error"] == pytest.approx(0.01)
    assert part["foot_skating"] == full["foot_skating"]


def test_fractional_frame_map_interpolates_and_bad_maps_are_named(source, model, output):
    n = source.n_frames
    with pytest.raises(ValueError, match="one target frame per source frame"):
        error_budget(model, source, output, np.arange(n - 1))
    with pytest.raises(ValueError, match=r"must lie in \[0, "):
        error_budget(model, source, output, np.arange(n) + 0.5)
    # a frame map half-way between two frames of a sequence whose consecutive frames
    # are equal pairs compares with that frame exactly
    doubled = MeshSequence(np.repeat(output.vertices, 2, axis=0), output.faces)
    budget = error_budget(model, source, doubled, 2 * np.arange(n) + 0.5)
    assert budget["corrected"]["shape"] < 1e-9


def test_cli_inspect_prints_the_budget(tmp_path, source, model, output, capsys):
    import joblib

    from sklmotion.cli import main
    from sklmotion.io import save_sequence

    joblib.dump(model, tmp_path / "model.joblib")
    save_sequence(source, tmp_path / "source.npz")
    save_sequence(output, tmp_path / "truth.npz")
    np.save(tmp_path / "map.npy", np.arange(source.n_frames))
    args = ["inspect", str(tmp_path / "model.joblib"), str(tmp_path / "source.npz"),
            str(tmp_path / "truth.npz"), "--frame-map", str(tmp_path / "map.npy")]
    assert main(args) == 2  # a pickle loads only when trusted
    assert "joblib/pickle" in capsys.readouterr().err
    code = main(args + ["--trust-model", "--scale", "1000", "--unit", "mm"])
    printed = capsys.readouterr().out
    assert code == 0
    corrected = next(line for line in printed.splitlines() if line.startswith("corrected"))
    assert float(corrected.split()[1]) < 1e-6  # the output against itself
    assert "placement left_arm" in printed and "limb placement share" in printed
    np.save(tmp_path / "short.npy", np.arange(3))
    assert main(["inspect", str(tmp_path / "model.joblib"), str(tmp_path / "source.npz"),
                 str(tmp_path / "truth.npz"), "--frame-map", str(tmp_path / "short.npy"),
                 "--trust-model"]) != 0
    assert "one target frame per source frame" in capsys.readouterr().err


def test_true_shapes_move_the_limbs_with_their_bands(data, source):
    # with limb_offset="band" (the default) a limb's joint sits where its predicted band
    # lies on the torso's: the "parts" row swaps in the true shapes and so moves the
    # limbs with the true bands, as the transfer would
    from sklmotion.limbs import band_offsets
    from sklmotion.metrics import shape_rmse

    model = MotionTransfer(n_components=6, correction=False, random_state=0).fit(
        [p.source for p in data.train], [p.target for p in data.train],
        [p.keyposes for p in data.train], source_segmentation=data.source.segmentation,
        target_segmentation=data.target.segmentation)
    assert model.limb_offset == "band"
    pair = data.test[0]
    truth = MeshSequence(pair.target.vertices[pair.correspondence[:source.n_frames]],
                         pair.target.faces, fps=pair.target.fps)
    budget = error_budget(model, source, truth, np.arange(source.n_frames))
    enc, rec = model.target_parts_, model.reconstructor_
    Y_pred = model.predict_features(source)
    Y_true = enc.transform(model.target_rigid_.transform(truth.to_X()))
    swapped = Y_pred.copy()
    for name in enc.segmentation_.names:
        swapped[:, enc.blocks_[name]] = Y_true[:, enc.blocks_[name]]

    def shape_of(Y):
        return shape_rmse(truth.vertices, rec.reconstruct(enc.inverse_transform_parts(Y)))

    assert budget["parts"]["shape"] == pytest.approx(shape_of(band_offsets(enc, swapped)),
                                                     rel=1e-9)
    assert abs(shape_of(swapped) - budget["parts"]["shape"]) > 1e-4
