"""The transfer's expected deviations: vertex and angle units, calibration, honesty."""

import numpy as np
import pytest
from _datasets import small_transfer_dataset
from scipy.spatial.transform import Rotation

from sklmotion._joint_features import rotation_from_6d, rotation_to_6d
from sklmotion._uncertainty import (
    ANGLE_PER_6D_STD,
    fit_std_calibration,
    part_shape_std,
    uncertainty_summary,
)
from sklmotion.limbs import held_out_predictions
from sklmotion.regression import MotionTransferRegressor
from sklmotion.sequence import stack_sequences
from sklmotion.transfer import MotionTransfer


@pytest.fixture(scope="module")
def data():
    return small_transfer_dataset()


@pytest.fixture(scope="module")
def model(data):
    return MotionTransfer(n_components=8, random_state=0).fit(
        [p.source for p in data.train], [p.target for p in data.train],
        [p.keyposes for p in data.train], source_segmentation=data.source.segmentation,
        target_segmentation=data.target.segmentation)


def test_angle_of_a_perturbed_6d_rotation():
    # Each 6-D entry off by sigma: once made a rotation again, it is off by sqrt(3) sigma
    # RMS (for small sigma), whatever the rotation.
    rng = np.random.default_rng(0)
    R = Rotation.random(4000, random_state=1).as_matrix()
    sigma = 1e-3
    noisy = rotation_from_6d(rotation_to_6d(R) + sigma * rng.normal(size=(len(R), 6)))
    angle = Rotation.from_matrix(np.einsum("nba,nbc->nac", R, noisy)).magnitude()
    assert np.sqrt(np.mean(angle ** 2)) == pytest.approx(ANGLE_PER_6D_STD * sigma, rel=0.03)


def test_part_shape_std_is_the_spread_of_decoded_samples(model):
    # Coefficients drawn with the block's deviation, decoded by the part's PCA: their
    # vertices spread by the reported RMS deviation.
    enc = model.target_parts_
    names = list(model.regressor_.block_names_)
    std = np.full((1, len(names)), 0.0)
    std[0, names.index("left_leg")] = 0.02
    reported = part_shape_std(enc, std, names, {"left_leg": 1.5}, scale=2.0)["left_leg"]
    pca = enc.pcas_["left_leg"]
    rng = np.random.default_rng(0)
    z = 0.02 * rng.normal(size=(20000, pca.n_components_))
    moved = (z @ pca.components_).reshape(len(z), -1, 3)
    spread = np.sqrt(np.mean(np.sum(moved ** 2, axis=2)))
    assert reported[0] == pytest.approx(1.5 * spread / 2.0, rel=0.02)


def test_calibration_is_the_held_out_error_over_the_held_out_std():
    # A reference computed another way: each group predicted by scikit-learn's GP with
    # the fitted kernel and noise, conditioned on the other groups. Noisier targets make
    # the factor grow; one group cannot be held out.
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF

    rng = np.random.default_rng(0)
    X = rng.uniform(-2, 2, size=(240, 2))
    K = RBF(1.0)(X) + 1e-2 * np.eye(len(X))
    Y = np.linalg.cholesky(K) @ rng.normal(size=(len(X), 3))
    groups = rng.integers(0, 6, size=len(X))
    reg = MotionTransferRegressor(kernel=RBF(1.0), alpha="learn",
                                  source_blocks={"all": slice(0, 2)},
                                  target_blocks={"all": slice(0, 3)},
                                  random_state=0).fit(X, Y)
    err2, var = [], []
    for g in np.unique(groups):
        held = groups == g
        Xn = (X - reg.x_mean_[0]) / reg.x_scale_[0]
        Yn = (Y - reg.y_mean_[0]) / reg.y_scale_[0]
        gp = GaussianProcessRegressor(reg.kernels_[0], alpha=reg.noise_variance_[0],
                                      optimizer=None).fit(Xn[~held], Yn[~held])
        mean, std = gp.predict(Xn[held], return_std=True)
        err2.append(np.sum((mean * reg.y_scale_[0] + reg.y_mean_[0] - Y[held]) ** 2, axis=1))
        var.append((std[:, 0] if std.ndim == 2 else std) ** 2 * reg.y_scale_[0] ** 2)
    expected = np.sqrt(np.concatenate(err2).mean() / (3 * np.concatenate(var).mean()))
    def calibration(targets):
        held_out = (*held_out_predictions(reg, X, targets, groups, ["all"]), ["all"])
        return fit_std_calibration(reg, targets, held_out)["all"]

    factor = calibration(Y)
    assert factor == pytest.approx(expected, rel=1e-6)
    noisier = Y + 0.5 * rng.normal(size=Y.shape)
    assert calibration(noisier) > 2 * factor
    assert fit_std_calibration(reg, Y, None) == {}


def test_transfer_reports_its_expected_deviations_honestly(data, model):
    pair = data.test[0]
    out = model.transfer(pair.source)
    names = list(model.regressor_.block_names_)
    std = out.metadata["posterior_std"]
    enc = model.target_parts_
    seg = enc.segmentation_
    assert set(out.metadata["shape_std"]) == set(seg.names)
    assert set(out.metadata["limb_angle_std"]) == {n for n in seg.names if n != seg.root}
    for part, s in out.metadata["shape_std"].items():
        k, n = enc.n_components_[part], len(seg.parts[part])
        expected = (std[:, names.index(part)] * np.sqrt(k / n)
                    * model.std_calibration_[part] / model.target_unit_scale_)
        np.testing.assert_allclose(s, expected)
    assert all(v > 0 for v in model.std_calibration_.values())
    # honest: on a new take, the shape coefficients' actual error is of the size reported
    X, lengths = stack_sequences([pair.target])
    truth = enc.transform(model.target_rigid_.transform(X, sequence_lengths=lengths))
    Y = model.predict_features(pair.source)
    ratios = []
    for part, s in out.metadata["shape_std"].items():
        cols = enc.blocks_[part]
        d = Y[:, cols] - truth[pair.correspondence][:, cols]
        err = np.sqrt(np.mean(np.sum(d ** 2, axis=1)) / len(seg.parts[part]))
        ratios.append(err / np.sqrt(np.mean(s ** 2)))
    assert 0.4 < np.median(ratios) < 2.5, ratios
    line = uncertainty_summary(out, "m")
    assert "torso" in line and "degrees" in line and "RMS over their vertices, m" in line


def test_a_model_saved_before_the_calibration_reports_uncalibrated(data, model):
    import copy

    old = copy.copy(model)
    del old.std_calibration_
    out, new = old.transfer(data.test[0].source), model.transfer(data.test[0].source)
    for part, s in new.metadata["shape_std"].items():
        np.testing.assert_allclose(out.metadata["shape_std"][part] * model.std_calibration_[part],
                                   s)
    assert new.metadata["std_calibration"] == "held out"
    assert out.metadata["std_calibration"] == "earlier version"
    assert "fitted by an earlier version" in uncertainty_summary(out)
    assert "not calibrated" not in uncertainty_summary(new)


def test_one_training_motion_reports_uncalibrated_deviations(data):
    pair = data.train[0]
    one = MotionTransfer(n_components=6, random_state=0).fit(
        [pair.source], [pair.target], [pair.keyposes],
        source_segmentation=data.source.segmentation,
        target_segmentation=data.target.segmentation)
    assert one.std_calibration_ == {}
    out = one.transfer(data.test[0].source)
    assert out.metadata["std_calibration"] == "one training motion"
    assert "none to hold out" in uncertainty_summary(out)
    assert np.all(out.metadata["shape_std"]["torso"] > 0)


def test_error_budget_sets_the_actual_errors_beside_the_reported_deviations(data, model):
    from sklmotion.evaluation import error_budget
    from sklmotion.sequence import MeshSequence

    pair = data.test[0]
    source = MeshSequence(pair.source.vertices[:12], pair.source.faces, fps=pair.source.fps)
    frames = pair.correspondence[:12]
    budget = error_budget(model, source, pair.target, frames)
    out = model.transfer(source)
    enc, seg = model.target_parts_, model.target_parts_.segmentation_
    X, lengths = stack_sequences([MeshSequence(pair.target.vertices[frames],
                                               pair.target.faces, fps=pair.target.fps)])
    truth = enc.transform(model.target_rigid_.transform(X * model.target_unit_scale_,
                                                        sequence_lengths=lengths))
    Y = model.predict_features(source)
    for part, (actual, reported) in budget.deviations["shape"].items():
        d = Y[:, enc.blocks_[part]] - truth[:, enc.blocks_[part]]
        per_frame = np.sqrt(np.sum(d ** 2, axis=1) / len(seg.parts[part]))
        assert actual == pytest.approx(np.sqrt(np.mean(per_frame ** 2))
                                       / model.target_unit_scale_)
        assert reported == pytest.approx(np.sqrt(np.mean(out.metadata["shape_std"][part] ** 2)))
    for limb, (actual, reported) in budget.deviations["angle"].items():
        cols = enc.blocks_["placement:" + limb]
        Rp = Rotation.from_matrix(rotation_from_6d(Y[:, cols][:, :6]))
        Rt = Rotation.from_matrix(rotation_from_6d(truth[:, cols][:, :6]))
        assert actual == pytest.approx(np.degrees(np.sqrt(np.mean((Rp.inv() * Rt).magnitude()
                                                                  ** 2))), rel=1e-6)
        assert reported == pytest.approx(
            np.sqrt(np.mean(out.metadata["limb_angle_std"][limb] ** 2)))
    table = budget.to_table(1000, "mm")
    assert "expected deviation" in table and "limb rotations" in table


def test_vertex_deviation_is_the_spread_of_sampled_shapes_and_turns(data, model):
    # A limb's shape coefficients and its rotation about the joint, drawn with the
    # deviations the metadata give: each of its vertices (those no other part shares)
    # spreads by the vertex deviation.
    from sklmotion.evaluation import vertex_deviation
    from sklmotion.sequence import MeshSequence

    enc, seg = model.target_parts_, model.target_parts_.segmentation_
    limb = "left_arm"
    scale = model.target_unit_scale_
    out = MeshSequence(np.zeros((1, enc.n_vertices_, 3)), data.target.faces, metadata={
        "shape_std": {p: np.array([0.02 if p == limb else 0.0]) for p in seg.names},
        "limb_angle_std": {c: np.array([4.0 if c == limb else 0.0])
                           for c in seg.names if c != seg.root}})
    dev = vertex_deviation(model, out)[0]
    rng = np.random.default_rng(0)
    pca = enc.pcas_[limb]
    k, n = pca.n_components_, len(seg.parts[limb])
    coef_std = 0.02 * scale / np.sqrt(k / n)  # gives an RMS vertex deviation of 0.02
    shapes = (coef_std * rng.normal(size=(4000, k)) @ pca.components_).reshape(4000, n, 3)
    axes = rng.normal(size=(4000, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    turns = Rotation.from_rotvec(axes * np.radians(4.0) * rng.normal(size=(4000, 1)))
    centre = enc.joint_centres_[limb][0]
    ref = enc.references_[limb] - centre
    moved = np.einsum("sab,vb->sva", turns.as_matrix(), ref) - ref
    spread = np.sqrt(np.mean(np.sum((shapes + moved) ** 2, axis=2), axis=0)) / scale
    own = ~np.isin(seg.parts[limb], np.concatenate(
        [seg.parts[p] for p in seg.names if p != limb]))
    np.testing.assert_allclose(dev[seg.parts[limb]][own], spread[own], rtol=0.08)
    assert np.all(dev[seg.parts["right_leg"]] == 0)  # nothing uncertain there
