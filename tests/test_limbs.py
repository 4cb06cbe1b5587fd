"""Joint-centred limb placement: features, their inverse, the source prior, end to end."""

import numpy as np
import pytest
from _datasets import finer_legs_segmentation
from scipy.spatial.transform import Rotation

from sklmotion.datasets.body import make_subject
from sklmotion.datasets.motions import make_motion
from sklmotion.limbs import (
    apply_band_weights,
    apply_limb_priors,
    band_offsets,
    band_placements,
    blend_placements,
    fit_band_weights,
    fit_joint_centre,
    fit_limb_priors,
    gated_band_weight,
    held_out_predictions,
    joint_features,
    placement_from_joint_features,
    rotation_from_6d,
    rotation_to_6d,
    shrink_corrections,
)
from sklmotion.parts import BodyPartPCA
from sklmotion.procrustes import apply_rigid, rigid_align
from sklmotion.rigid import RigidDisplacementEncoder


def _rotations(n, seed=0, scale=2.0):
    return Rotation.from_rotvec(np.random.default_rng(seed).normal(size=(n, 3)) * scale)


def test_6d_round_trip_and_reorthonormalisation():
    R = _rotations(50).as_matrix()
    np.testing.assert_allclose(rotation_from_6d(rotation_to_6d(R)), R, atol=1e-12)
    noisy = rotation_to_6d(R) + np.random.default_rng(1).normal(scale=0.2, size=(50, 6))
    Q = rotation_from_6d(noisy)
    np.testing.assert_allclose(Q @ Q.transpose(0, 2, 1), np.broadcast_to(np.eye(3), Q.shape),
                               atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(Q), 1.0, atol=1e-12)
    # first column keeps the direction of the first three numbers (Gram-Schmidt)
    a = noisy[:, :3] / np.linalg.norm(noisy[:, :3], axis=1, keepdims=True)
    np.testing.assert_allclose(Q[:, :, 0], a, atol=1e-12)


def test_joint_centre_is_the_pivot_of_the_frames():
    rng = np.random.default_rng(2)
    c_limb, c_torso = np.array([0.3, -0.2, 1.0]), np.array([1.0, 2.0, 0.5])
    R = _rotations(40, seed=3, scale=1.0).as_matrix()
    t = c_torso - R @ c_limb + rng.normal(scale=1e-3, size=(40, 3))  # a slightly loose joint
    c1, c2 = fit_joint_centre(R, t, initial=np.zeros(3))
    np.testing.assert_allclose(c1, c_limb, atol=0.02)
    np.testing.assert_allclose(c2, c_torso, atol=0.02)
    F = joint_features(R, t, c1, c2)
    assert np.abs(F[:, 6:]).max() < 0.02  # the joint barely moves
    R2, t2 = placement_from_joint_features(F, c1, c2)
    np.testing.assert_allclose(R2, R, atol=1e-12)
    np.testing.assert_allclose(t2, t, atol=1e-12)
    # frames that do not turn the limb leave the pivot at the initial guess
    c1, _ = fit_joint_centre(np.broadcast_to(np.eye(3), (5, 3, 3)), np.ones((5, 3)),
                             initial=np.array([7.0, 8.0, 9.0]))
    np.testing.assert_allclose(c1, [7.0, 8.0, 9.0])


def test_limb_priors_copy_unexplored_directions_and_learn_explored_ones():
    blocks = {"rigid": slice(0, 6), "arm": slice(6, 9), "placement:arm": slice(9, 18)}
    rng = np.random.default_rng(4)
    X = rng.normal(size=(200, 18))
    X[:, 12] = 0.3  # one rotation column the training frames never vary
    gain = np.diag([0.5, 1.0, 1.0, 2.0, 1.0, 1.0, 1.0, 1.0, 1.0])
    Y = rng.normal(size=(200, 18))
    Y[:, 9:18] = 1.0 + X[:, 9:18] @ gain
    copy = fit_limb_priors(X, Y, blocks, blocks, offset_scale=0.5, regularization=None)
    _, _, xm, ym, W = copy["placement:arm"]
    np.testing.assert_allclose(W, np.diag([1.0] * 6 + [0.5] * 3))
    learnt = fit_limb_priors(X, Y, blocks, blocks, regularization=1e-3)["placement:arm"][4]
    explored = [0, 1, 2, 4, 5, 6, 7, 8]
    np.testing.assert_allclose(learnt[np.ix_(explored, explored)],
                               gain[np.ix_(explored, explored)], atol=0.01)
    assert abs(learnt[3, 3] - 1.0) < 1e-6  # unexplored: keeps copying the source
    # removing then adding a prior is the identity; other blocks are untouched
    priors = fit_limb_priors(X, Y, blocks, blocks)
    res = apply_limb_priors(X, Y, priors, -1.0)
    np.testing.assert_array_equal(res[:, :9], Y[:, :9])
    np.testing.assert_allclose(apply_limb_priors(X, res, priors, 1.0), Y)


@pytest.fixture(scope="module")
def subject_frames():
    subject = make_subject(900, {"height": 1.7}, random_state=1)
    X = np.vstack([make_motion(subject, k, n_frames=15, random_state=i).to_X()
                   for i, k in enumerate(("walk", "jump", "duck"))])
    return subject, RigidDisplacementEncoder().fit_transform(X)


def test_joint_placement_round_trip_is_exact(subject_frames):
    subject, Z = subject_frames
    pca = BodyPartPCA(segmentation=subject.segmentation, n_components=44,
                      child_placement="joint").fit(Z)
    seg = pca.segmentation_
    assert pca.blocks_["placement:left_arm"].stop - pca.blocks_["placement:left_arm"].start == 9
    parts = pca.inverse_transform_parts(pca.transform(Z))
    V = Z[:, 6:].reshape(len(Z), -1, 3)
    # the true frame seen from the torso's reference placement: every part, limbs placed
    # relative to the torso, comes back exactly (all components kept)
    R, t = rigid_align(V[:, seg.parts[seg.root]], parts[seg.root])
    truth = apply_rigid(V, R, t)
    for name in seg.names:
        np.testing.assert_allclose(parts[name], truth[:, seg.parts[name]], atol=1e-9)
    merged = pca.inverse_transform(pca.transform(Z))[:, 6:].reshape(V.shape)
    np.testing.assert_allclose(merged, truth, atol=1e-9)


def test_band_placements_of_true_shapes_are_the_true_placements(subject_frames):
    subject, Z = subject_frames
    pca = BodyPartPCA(segmentation=subject.segmentation, n_components=44,
                      child_placement="joint").fit(Z)
    Y = pca.transform(Z)
    F, residuals = band_placements(pca, Y, return_residuals=True)
    assert max(r.max() for r in residuals.values()) < 1e-8  # true bands fit exactly
    assert set(F) == {"left_arm", "right_arm", "left_leg", "right_leg"}
    for limb, features in F.items():
        np.testing.assert_allclose(features, Y[:, pca.blocks_["placement:" + limb]], atol=1e-8)
    # so pulling the true placements toward their band estimates changes nothing
    band_only = {"weight": 1.0, "scale": np.inf}
    np.testing.assert_allclose(apply_band_weights(pca, Y, dict.fromkeys(F, band_only)), Y,
                               atol=1e-8)
    # while wrong shape coefficients move the band estimate, not the joint one
    wrong = Y.copy()
    wrong[:, pca.blocks_["left_arm"]] += 0.3 * Y[:, pca.blocks_["left_arm"]].std(axis=0)
    moved = apply_band_weights(pca, wrong, {"left_arm": band_only,
                                            "right_arm": {"weight": 0.0, "scale": 1.0}})
    np.testing.assert_array_equal(moved[:, pca.blocks_["placement:right_arm"]],
                                  Y[:, pca.blocks_["placement:right_arm"]])
    assert np.abs(moved[:, pca.blocks_["placement:left_arm"]]
                  - Y[:, pca.blocks_["placement:left_arm"]]).max() > 1e-3


@pytest.mark.parametrize("finer", [False, True])
def test_band_offsets_put_each_limb_where_its_band_lies(subject_frames, finer):
    # true shapes: the true offsets come back (all components kept), whatever the
    # offsets were; on chains (thigh, then shin) as well, parents placed first
    subject, Z = subject_frames
    seg = finer_legs_segmentation(subject) if finer else subject.segmentation
    pca = BodyPartPCA(segmentation=seg, n_components=44, child_placement="joint").fit(Z)
    Y = pca.transform(Z)
    limbs = [c for c in seg.names if seg.parents[c] is not None]
    assert len(limbs) == (6 if finer else 4)
    np.testing.assert_allclose(band_offsets(pca, Y), Y, atol=1e-8)
    wrong = Y.copy()
    for limb in limbs:
        block = pca.blocks_["placement:" + limb]
        wrong[:, block.start + 6:block.stop] += [0.05, -0.03, 0.04]
    np.testing.assert_allclose(band_offsets(pca, wrong), Y, atol=1e-8)
    # the rotation is kept: a turned limb's band centroid still lies on its parent's
    limb = limbs[0]
    block = pca.blocks_["placement:" + limb]
    c_limb, c_torso = pca.joint_centres_[limb]
    R, _ = placement_from_joint_features(Y[:, block], c_limb, c_torso)
    turned = Y.copy()
    turned[:, block] = joint_features(R @ Rotation.from_rotvec([0.0, 0.0, 0.4]).as_matrix(),
                                      np.zeros((len(Y), 3)), c_limb, c_torso)
    out = band_offsets(pca, turned)
    np.testing.assert_allclose(out[:, block.start:block.start + 6],
                               turned[:, block.start:block.start + 6], atol=1e-12)
    parts = pca.inverse_transform_parts(out)
    band = seg.bands[limb]
    on = {name: parts[name][:, np.searchsorted(seg.parts[name], band)].mean(axis=1)
          for name in (limb, seg.parents[limb])}
    np.testing.assert_allclose(on[limb], on[seg.parents[limb]], atol=1e-9)


def test_band_weight_shrinks_where_the_regression_is_surer_than_held_out(subject_frames):
    subject, Z = subject_frames
    pca = BodyPartPCA(segmentation=subject.segmentation, n_components=44,
                      child_placement="joint").fit(Z)
    Y = pca.transform(Z)
    wrong = Y.copy()  # wrong arm shapes: its band estimate differs from the joint one
    wrong[:, pca.blocks_["left_arm"]] += 0.3 * Y[:, pca.blocks_["left_arm"]].std(axis=0)
    F_band = band_placements(pca, wrong)
    block = pca.blocks_["placement:left_arm"]
    ref = 0.2
    std = ref * np.linspace(0.0, 2.0, len(Y))  # from sure to twice as unsure as held out
    model = {"left_arm": {"weight": 0.8, "scale": np.inf, "std_ref": ref}}
    out = apply_band_weights(pca, wrong, model, {"left_arm": std})
    expected = blend_placements(wrong[:, block], F_band["left_arm"],
                                0.8 * np.minimum(1.0, (std / ref) ** 2))
    np.testing.assert_allclose(out[:, block], expected, atol=1e-12)
    np.testing.assert_allclose(out[0, block], blend_placements(
        wrong[:1, block], F_band["left_arm"][:1], 0.0)[0], atol=1e-12)  # sure: joint only
    # without the std, or a model saved before std_ref, the weight is the fitted one
    plain = apply_band_weights(pca, wrong, {"left_arm": {"weight": 0.8, "scale": np.inf}})
    np.testing.assert_allclose(apply_band_weights(pca, wrong, model)[:, block], plain[:, block])
    np.testing.assert_allclose(plain[:, block], blend_placements(
        wrong[:, block], F_band["left_arm"], 0.8), atol=1e-12)


def test_blend_moves_along_the_arc_between_the_estimates():
    rng = np.random.default_rng(5)
    Ra, Rb = _rotations(20, seed=6, scale=0.5), _rotations(20, seed=7, scale=0.5)
    Fa = np.hstack([rotation_to_6d(Ra.as_matrix()), rng.normal(size=(20, 3))])
    Fb = np.hstack([rotation_to_6d(Rb.as_matrix()), rng.normal(size=(20, 3))])
    np.testing.assert_allclose(blend_placements(Fa, Fb, 0.0), Fa, atol=1e-12)
    np.testing.assert_allclose(blend_placements(Fa, Fb, 1.0), Fb, atol=1e-12)
    w = np.linspace(0.0, 1.0, 20)
    mix = blend_placements(Fa, Fb, w)
    Rm = Rotation.from_matrix(rotation_from_6d(mix[:, :6]))
    gap = (Ra.inv() * Rb).magnitude()
    np.testing.assert_allclose((Ra.inv() * Rm).magnitude(), w * gap, atol=1e-9)
    np.testing.assert_allclose((Rm.inv() * Rb).magnitude(), (1 - w) * gap, atol=1e-9)
    np.testing.assert_allclose(mix[:, 6:], Fa[:, 6:] + w[:, None] * (Fb[:, 6:] - Fa[:, 6:]))


def _turned(F, angle, rng):
    turn = Rotation.from_rotvec(rng.normal(size=(len(F), 3)) * np.asarray(angle)[:, None])
    R = (Rotation.from_matrix(rotation_from_6d(F[:, :6])) * turn).as_matrix()
    return np.hstack([rotation_to_6d(R), F[:, 6:]])


def test_band_weights_trust_the_band_where_it_fits_and_not_elsewhere():
    # joint estimate: 0.1 rad off everywhere; band estimate: 0.02 rad off where its
    # bands fit (residual 1), 0.6 rad off on the frames where they do not (residual 10)
    rng = np.random.default_rng(8)
    n = 400
    truth = np.hstack([rotation_to_6d(_rotations(n, seed=9).as_matrix()), np.zeros((n, 3))])
    bad = np.arange(n) % 10 == 0
    joint = _turned(truth, np.full(n, 0.1), rng)
    band = _turned(truth, np.where(bad, 0.6, 0.02), rng)
    residuals = np.where(bad, 10.0, 1.0)
    centres = (np.zeros(3), np.zeros(3))
    points = rng.normal(size=(50, 3))
    model = fit_band_weights({"arm": joint}, {"arm": band}, {"arm": truth}, {"arm": residuals},
                             {"arm": points}, {"arm": centres})["arm"]
    assert model["weight"] >= 0.8
    np.testing.assert_allclose(model["scale"], np.sqrt(np.mean(residuals ** 2)))
    w = gated_band_weight(model["weight"], model["scale"], residuals)
    assert np.all(w[~bad] == model["weight"]) and np.all(w[bad] < 0.15)

    def error(F):
        (R, t), (Rt, tt) = (placement_from_joint_features(G, *centres) for G in (F, truth))
        return np.mean((points @ R.transpose(0, 2, 1) + t[:, None]
                        - points @ Rt.transpose(0, 2, 1) - tt[:, None]) ** 2)

    mixed = blend_placements(joint, band, w)
    assert error(mixed) < 0.5 * min(error(joint), error(band))
    # a band estimate five times worse everywhere gets about the inverse-variance
    # weight of two independent errors, 0.1**2 / (0.1**2 + 0.5**2) = 0.04
    worse = _turned(truth, np.full(n, 0.5), rng)
    assert fit_band_weights({"arm": joint}, {"arm": worse}, {"arm": truth},
                            {"arm": np.ones(n)}, {"arm": points},
                            {"arm": centres})["arm"]["weight"] <= 0.1


def test_held_out_predictions_condition_on_the_other_groups_only():
    from sklearn.gaussian_process.kernels import DotProduct

    from sklmotion.regression import MotionTransferRegressor

    rng = np.random.default_rng(10)
    X = rng.normal(size=(90, 4))
    Y = np.column_stack([X[:, :2] @ [[1.0, -2.0], [0.5, 1.0]], np.sin(3 * X[:, 2:])])
    groups = np.repeat([0, 1, 2], 30)
    blocks = {"lin": slice(0, 2), "sin": slice(2, 4)}
    reg = MotionTransferRegressor(DotProduct(1.0, "fixed"), source_blocks=blocks,
                                  target_blocks=blocks).fit(X, Y)
    mean, std = held_out_predictions(reg, X, Y, groups, ["lin"])
    # a linear kernel extrapolates linear data: held-out rows come out (nearly) right
    np.testing.assert_allclose(mean[:, :2], Y[:, :2], atol=0.05)
    assert np.all(mean[:, 2:] == 0) and std.shape == (90, 1) and np.all(std > 0)
    # the held-out group's own targets are not seen: changing them changes nothing there
    Y2 = Y.copy()
    Y2[groups == 0, :2] += 5.0
    mean2, _ = held_out_predictions(reg, X, Y2, groups, ["lin"])
    np.testing.assert_allclose(mean2[groups == 0], mean[groups == 0])
    assert np.abs(mean2[groups != 0] - mean[groups != 0]).max() > 0.1


def test_shrink_corrections_pulls_far_predictions_to_the_training_mean():
    from sklmotion.regression import MotionTransferRegressor

    rng = np.random.default_rng(3)
    X = rng.normal(size=(60, 4))
    Y = np.column_stack([np.sin(X[:, :2]), 2.0 + np.sin(X[:, 2:])])
    blocks = {"a": slice(0, 2), "b": slice(2, 4)}
    reg = MotionTransferRegressor(source_blocks=blocks, target_blocks=blocks,
                                  random_state=0).fit(X, Y)
    query = np.vstack([X[:5], 30.0 * rng.normal(size=(5, 4))])  # near, then far away
    mean, std = reg.predict(query, return_std=True)
    out = shrink_corrections(mean, std[:, [1]], reg, ["b"], scale=2.0)
    # the formula, written out for block "b"
    keep = 1.0 / (1.0 + (std[:, 1] / (2.0 * reg.y_scale_[1])) ** 2)
    expected = reg.y_mean_[1] + (mean[:, 2:] - reg.y_mean_[1]) * keep[:, None]
    np.testing.assert_allclose(out[:, 2:], expected)
    np.testing.assert_array_equal(out[:, :2], mean[:, :2])  # block "a" is left alone
    # near the training rows nothing changes; far away the correction shrinks
    assert np.all(keep[:5] > 0.99) and np.all(keep[5:] < 0.9)
    assert np.all(np.abs(out[5:, 2:] - reg.y_mean_[1]) < np.abs(mean[5:, 2:] - reg.y_mean_[1]))
    np.testing.assert_array_equal(shrink_corrections(mean, std[:, [1]], reg, ["b"], None), mean)


def test_bad_child_placement_is_named(subject_frames):
    subject, Z = subject_frames
    with pytest.raises(ValueError, match="child_placement"):
        BodyPartPCA(segmentation=subject.segmentation, child_placement="pivot").fit(Z)


@pytest.fixture(scope="module")
def transfer_data():
    from sklmotion.datasets.transfer import make_transfer_dataset

    source = make_subject(900, {"height": 1.65, "girth": 1.15}, name="source", random_state=1)
    target = make_subject(1400, {"height": 1.85, "girth": 0.9}, name="target", random_state=2)
    return make_transfer_dataset(0, subjects=(source, target), train_kinds=("walk", "jump"),
                                 test_kinds=("walk",))


def _arm_rotations(parts: BodyPartPCA, seq) -> np.ndarray:
    """The left arm's rotation relative to the torso in every frame of ``seq``."""
    from sklmotion.rigid import RigidDisplacementEncoder as Encoder

    Z = Encoder().fit(seq.to_X()).transform(seq.to_X())
    F = parts.transform(Z)[:, parts.blocks_["placement:left_arm"]]
    return rotation_from_6d(F[:, :6])


@pytest.fixture(scope="module")
def joint_model(transfer_data):
    from sklmotion.transfer import MotionTransfer

    data = transfer_data
    return MotionTransfer(n_components=6, child_placement="joint", correction=False,
                          random_state=0).fit(
        [p.source for p in data.train], [p.target for p in data.train],
        [p.keyposes for p in data.train],
        source_segmentation=data.source.segmentation,
        target_segmentation=data.target.segmentation)


def test_the_facade_mixes_regressed_and_band_placements(transfer_data, joint_model):
    import copy

    from sklmotion.limbs import apply_limb_priors
    from sklmotion.transfer import MotionTransfer

    model, seq = joint_model, transfer_data.test[0].source
    reg, src = model.regressor_, model.source_parts_
    # the placement GP of a limb reads that limb's source shape coefficients too
    b = reg.block_names_.index("placement:left_arm")
    columns = np.arange(src.blocks_["left_arm"].start, src.blocks_["left_arm"].stop)
    assert set(columns) <= set(np.asarray(reg.source_slices_[b]).tolist())
    # weights chosen on the two training motions held out in turn
    weights = model.limb_band_weights_
    assert set(weights) == {"left_arm", "right_arm", "left_leg", "right_leg"}
    assert all(0.0 <= w["weight"] <= 1.0 and 0.0 < w["scale"] < np.inf
               for w in weights.values())
    assert any(w["weight"] > 0 for w in weights.values())
    # and how unsure the held-out placements were, which scales them per frame
    assert all(np.isfinite(w["std_ref"]) and w["std_ref"] > 0 for w in weights.values())
    X = src.transform(model.source_rigid_.transform(seq.to_X()))
    mean, std = reg.predict(X, return_std=True)
    blocks = list(model.limb_priors_)
    mean = shrink_corrections(mean, std[:, [reg.block_names_.index(b) for b in blocks]], reg,
                              blocks, model.limb_correction_scale)
    regressed = apply_limb_priors(X, mean, model.limb_priors_, 1.0)
    as_regressed = copy.copy(model)
    as_regressed.limb_offset = "regressed"
    mixed = as_regressed.predict_features(seq)
    alone = copy.copy(as_regressed)
    alone.limb_band_weights_ = {c: {"weight": 0.0, "scale": 1.0} for c in weights}
    np.testing.assert_allclose(alone.predict_features(seq), regressed)
    enc = model.target_parts_
    # by default each limb's offset is then where its predicted band lies
    assert model.limb_offset == "band"
    np.testing.assert_allclose(model.predict_features(seq), band_offsets(enc, mixed))
    for limb, w in weights.items():
        block = enc.blocks_["placement:" + limb]
        moved = np.abs(mixed[:, block] - regressed[:, block]).max()
        assert (moved > 1e-6) == (w["weight"] > 0)
    with pytest.raises(ValueError, match="limb_band_weight"):
        MotionTransfer(limb_band_weight=1.5).fit(
            [seq], [transfer_data.test[0].target], [transfer_data.test[0].keyposes])
    with pytest.raises(ValueError, match="limb_offset"):
        MotionTransfer(limb_offset="joint").fit(
            [seq], [transfer_data.test[0].target], [transfer_data.test[0].keyposes])


def test_an_unseen_limb_pose_follows_the_source(transfer_data, joint_model):
    # The source turns its left arm far beyond every training pose. The joint placement
    # corrects "copy the source arm's rotation", so the target arm turns as much (the
    # placement regressed from scratch, child_placement=True, turns it by 1.51 rad
    # instead of 1.3 here).
    from sklmotion.sequence import MeshSequence

    data, model = transfer_data, joint_model
    seq = data.test[0].source
    seg = data.source.segmentation
    V = seq.vertices[:10].copy()
    arm = seg.parts["left_arm"]
    centre = V[:, seg.bands["left_arm"]].mean(axis=1, keepdims=True)
    turn = Rotation.from_rotvec([0.0, 1.3, 0.0]).as_matrix()  # 75 degrees about y
    V[:, arm] = (V[:, arm] - centre) @ turn.T + centre
    raised = MeshSequence(V, seq.faces, fps=seq.fps)
    out = model.transfer(raised)
    probe = BodyPartPCA(segmentation=data.target.segmentation, n_components=6,
                        child_placement="joint").fit(
        RigidDisplacementEncoder().fit_transform(data.train[0].target.to_X()))
    before = _arm_rotations(probe, MeshSequence(model.transfer(
        MeshSequence(seq.vertices[:10], seq.faces, fps=seq.fps)).vertices, out.faces))
    after = _arm_rotations(probe, out)
    # how far the target arm turned when the source arm turned by 1.3 rad
    angle = Rotation.from_matrix(after @ before.transpose(0, 2, 1)).magnitude().mean()
    assert abs(angle - 1.3) < 0.15
    # that far from the training poses the arm's learned correction is shrunk towards
    # its training mean (limb_correction_scale); near them (the walk) it is as regressed
    import copy

    unshrunk = copy.copy(model)
    unshrunk.limb_correction_scale = None
    block = model.target_parts_.blocks_["placement:left_arm"]
    prior = apply_limb_priors(model.source_parts_.transform(
        model.source_rigid_.transform(raised.to_X())), np.zeros_like(model.predict_features(
            raised)), model.limb_priors_, 1.0)[:, block]
    far_default = np.abs(model.predict_features(raised)[:, block] - prior).mean()
    far_unshrunk = np.abs(unshrunk.predict_features(raised)[:, block] - prior).mean()
    assert far_default < 0.9 * far_unshrunk
    walk = MeshSequence(seq.vertices[:10], seq.faces, fps=seq.fps)
    np.testing.assert_allclose(model.predict_features(walk)[:, block],
                               unshrunk.predict_features(walk)[:, block], atol=0.02)
