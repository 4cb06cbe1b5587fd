"""Joint-centred limb placement: features, their inverse, the source prior, end to end."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sklmotion.datasets.body import make_subject
from sklmotion.datasets.motions import make_motion
from sklmotion.limbs import (
    apply_limb_priors,
    fit_joint_centre,
    fit_limb_priors,
    joint_features,
    placement_from_joint_features,
    rotation_from_6d,
    rotation_to_6d,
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


def test_an_unseen_limb_pose_follows_the_source(transfer_data):
    # The source turns its left arm far beyond every training pose. The joint placement
    # corrects "copy the source arm's rotation", so the target arm turns as much (the
    # placement regressed from scratch, child_placement=True, turns it by 1.51 rad
    # instead of 1.3 here).
    from sklmotion.sequence import MeshSequence
    from sklmotion.transfer import MotionTransfer

    data = transfer_data
    model = MotionTransfer(n_components=6, child_placement="joint",
                           correction=False, random_state=0).fit(
        [p.source for p in data.train], [p.target for p in data.train],
        [p.keyposes for p in data.train],
        source_segmentation=data.source.segmentation,
        target_segmentation=data.target.segmentation)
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
