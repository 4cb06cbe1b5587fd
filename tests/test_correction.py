import warnings

import igl
import joblib
import numpy as np
import pytest
from _tube import tube_mesh
from scipy.linalg import polar
from scipy.spatial.transform import Rotation
from sklearn.base import clone

from sklmotion.datasets.body import make_subject
from sklmotion.datasets.skeleton import forward_kinematics, linear_blend_skinning
from sklmotion.procrustes import apply_rigid, rigid_align
from sklmotion.reconstruct.correction import (
    DegenerateTriangleWarning,
    PartCorrector,
    neighbor_weights,
)
from sklmotion.reconstruct.poisson import deformation_gradients
from sklmotion.reconstruct.polar import polar_decomposition, polar_rotation
from sklmotion.segmentation import mesh_edges

# ----------------------------------------------------------------------------- polar


def _check_polar(F, R, S):
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-10)
    np.testing.assert_allclose(R.swapaxes(-1, -2) @ R, np.broadcast_to(np.eye(3), R.shape),
                               atol=1e-10)
    np.testing.assert_allclose(S, S.swapaxes(-1, -2), atol=1e-12)
    np.testing.assert_allclose(R @ S, F, atol=1e-10 * max(1.0, np.abs(F).max()))


def test_polar_matches_scipy_on_random_matrices():
    rng = np.random.default_rng(0)
    F = rng.normal(size=(400, 3, 3))
    F[np.linalg.det(F) < 0] *= -1  # det > 0: the orthogonal factor is a rotation
    F[:100] = Rotation.random(100, random_state=1).as_matrix() @ (
        np.eye(3) + 0.1 * rng.normal(size=(100, 3, 3)))
    R, S = polar_decomposition(F)
    _check_polar(F, R, S)
    for i in range(len(F)):
        u, p = polar(F[i])
        np.testing.assert_allclose(R[i], u, atol=1e-12)
        np.testing.assert_allclose(S[i], p, atol=1e-12)
    assert np.all(np.linalg.eigvalsh(S) > 0)


def test_polar_near_singular_matches_scipy():
    rng = np.random.default_rng(1)
    U = Rotation.random(50, random_state=2).as_matrix()
    V = Rotation.random(50, random_state=3).as_matrix()
    for smallest in (1e-3, 1e-6, 1e-9):
        F = U @ (np.diag([1.0, 0.5, smallest])[None] * rng.uniform(0.5, 2, (50, 1, 1))) @ V
        R, S = polar_decomposition(F)
        _check_polar(F, R, S)
        for i in range(0, 50, 5):
            u, _ = polar(F[i])
            # the rotation is determined to ~ eps / smallest singular value
            np.testing.assert_allclose(R[i], u, atol=max(1e-10, 1e-15 / smallest))


def test_polar_reflections_give_proper_rotation_like_igl():
    rng = np.random.default_rng(4)
    F = rng.normal(size=(60, 3, 3))
    F[np.linalg.det(F) > 0] *= -1  # all flipped
    R, S = polar_decomposition(F)
    _check_polar(F, R, S)
    for i in range(len(F)):
        R_igl = igl.polar_svd(F[i])[0]
        np.testing.assert_allclose(R[i], R_igl, atol=1e-10)
        # the proper polar factor is the rotation closest to F
        u, _ = polar(F[i])
        assert np.trace(R[i].T @ F[i]) >= np.trace(Rotation.random(random_state=i)
                                                   .as_matrix().T @ F[i]) - 1e-12
        assert np.linalg.det(u) < 0  # scipy's factor is the reflection
    assert np.all(np.linalg.eigvalsh(S).min(axis=1) < 0)  # one negative stretch


def test_polar_singular_and_zero_are_finite_rotations():
    F = np.array([
        np.zeros((3, 3)),
        np.diag([1.0, 2.0, 0.0]),  # rank 2
        np.outer([1.0, 2.0, 3.0], [0.0, 1.0, 1.0]),  # rank 1
        np.diag([1.0, -1.0, 0.0]),
    ])
    R, S = polar_decomposition(F)
    assert np.all(np.isfinite(R)) and np.all(np.isfinite(S))
    _check_polar(F, R, S)
    np.testing.assert_allclose(R[1], np.eye(3), atol=1e-12)


def test_polar_shapes_and_errors():
    rng = np.random.default_rng(5)
    F = rng.normal(size=(2, 4, 3, 3)) + 3 * np.eye(3)
    R = polar_rotation(F)
    assert R.shape == F.shape
    np.testing.assert_allclose(R[1, 2], polar(F[1, 2])[0], atol=1e-12)
    assert polar_rotation(np.zeros((0, 3, 3))).shape == (0, 3, 3)
    with pytest.raises(ValueError, match="shape"):
        polar_rotation(np.zeros((4, 2, 2)))
    with pytest.raises(ValueError, match="NaN"):
        polar_rotation(np.full((3, 3), np.nan))


# -------------------------------------------------------------------- test subject data


def _poses(subject, n_frames, rng, amplitude=0.35):
    n_j = subject.skeleton.n_joints
    rotvec = amplitude * rng.normal(size=(n_frames, n_j, 3))
    rotvec[:, 0] = 0.0
    R = Rotation.from_rotvec(rotvec.reshape(-1, 3)).as_matrix().reshape(n_frames, n_j, 3, 3)
    A, t = forward_kinematics(subject.skeleton, R, np.zeros((n_frames, 3)))
    return linear_blend_skinning(subject.vertices, subject.skinning_weights, A, t)


@pytest.fixture(scope="module")
def posed_subject():
    subject = make_subject(n_vertices=1500, random_state=0)
    return subject, _poses(subject, 41, np.random.default_rng(7))


def _part_frames(posed_subject, name):
    """One part's meshes of LBS-posed frames, in part coordinates (aligned to rest)."""
    subject, posed = posed_subject
    idx, faces = subject.segmentation.submesh(name)
    frames = posed[:, idx]
    R, t = rigid_align(frames, subject.vertices[idx])
    frames = apply_rigid(frames, R, t)
    return frames[:-1], frames[-1], faces  # training, held-out truth, faces


@pytest.fixture(scope="module")
def leg_data(posed_subject):
    return _part_frames(posed_subject, "left_leg")


def _edge_length_error(V, V_true, faces):
    e, _ = mesh_edges(faces)
    lt = np.linalg.norm(V_true[e[:, 0]] - V_true[e[:, 1]], axis=1)
    lv = np.linalg.norm(V[e[:, 0]] - V[e[:, 1]], axis=1)
    return float(np.mean(np.abs(lv - lt) / lt))


def _bbox_diag(V):
    return float(np.linalg.norm(np.ptp(V, axis=0)))


# ------------------------------------------------------------------------- correction


def test_neighbor_weights():
    w = neighbor_weights(np.array([[1.0, 2.0, 4.0], [0.0, 1.0, 1.0]]))
    np.testing.assert_allclose(w.sum(axis=1), 1.0)
    assert np.all(np.diff(w[0]) < 0)
    assert w[1, 0] > 1 - 1e-9  # an exact match takes all the weight
    g = neighbor_weights(np.array([1.0, 2.0, 4.0]), "gaussian")
    assert np.all(np.diff(g) < 0) and np.isclose(g.sum(), 1.0)
    np.testing.assert_allclose(neighbor_weights(np.array([1.0, 5.0]), "uniform"), 0.5)
    with pytest.raises(ValueError, match="weighting"):
        neighbor_weights(np.ones(3), "cosine")


def test_kneighbors_match_brute_force_alignment(leg_data):
    train, truth, faces = leg_data
    pc = PartCorrector(n_neighbors=4).fit(train, faces)
    turned = truth @ Rotation.from_rotvec([0.4, -0.2, 1.0]).as_matrix().T + 0.3
    d, idx = pc.kneighbors(np.stack([truth, turned]))
    R, t = rigid_align(train, truth)
    brute = np.sqrt(np.mean(np.sum((apply_rigid(train, R, t) - truth) ** 2, -1), -1))
    order = np.argsort(brute)[:4]
    for row in range(2):  # the rigid turn changes nothing when aligning
        np.testing.assert_array_equal(idx[row], order)
        np.testing.assert_allclose(d[row], brute[order], atol=1e-9)
    plain = PartCorrector(n_neighbors=2, align=False).fit(train, faces)
    d2, idx2 = plain.kneighbors(truth)
    raw = np.sqrt(np.mean(np.sum((train - truth) ** 2, -1), -1))
    np.testing.assert_array_equal(idx2[0], np.argsort(raw)[:2])
    np.testing.assert_allclose(d2[0], np.sort(raw)[:2], atol=1e-9)


def test_kneighbors_with_screening_match_brute_force(posed_subject):
    # the torso has more vertices than the screening subsample: shortlist, then exact
    train, truth, faces = _part_frames(posed_subject, "torso")
    assert train.shape[1] > 256
    pc = PartCorrector(n_neighbors=3).fit(train, faces)
    rng = np.random.default_rng(2)
    preds = np.stack([truth, 0.95 * train[4] + 0.003 * rng.normal(size=truth.shape)])
    d, idx = pc.kneighbors(preds)
    for row in range(2):
        R, t = rigid_align(train, preds[row])
        brute = np.sqrt(np.mean(np.sum((apply_rigid(train, R, t) - preds[row]) ** 2, -1), -1))
        np.testing.assert_array_equal(idx[row], np.argsort(brute)[:3])
        np.testing.assert_allclose(d[row], np.sort(brute)[:3], atol=1e-9)


def test_identity_training_mesh_comes_back_unchanged(leg_data):
    train, _, faces = leg_data
    pc = PartCorrector().fit(train, faces)
    out = pc.correct(train[[3, 17, 30]])
    err = np.abs(out - train[[3, 17, 30]]).max()
    assert err < 1e-6 * _bbox_diag(train[3])
    # also when it is rigidly moved away from part coordinates
    R = Rotation.from_rotvec([0.3, 0.1, -0.5]).as_matrix()
    moved = train[5] @ R.T + [0.1, 0.2, -0.3]
    np.testing.assert_allclose(pc.correct(moved)[0], moved, atol=1e-6 * _bbox_diag(moved))


def _shrink_and_bump(V, faces, centre_vertex, radius, gain=1.6):
    c = V.mean(axis=0)
    P = c + 0.9 * (V - c)
    dist = np.linalg.norm(V - V[centre_vertex], axis=1)
    fall = np.clip(1 - dist / radius, 0, None) ** 2
    bump_centre = P[centre_vertex]
    return P + (gain - 1) * fall[:, None] * (P - bump_centre)


@pytest.mark.parametrize("placement", ["rigid", "centroid"])
def test_shrunk_and_magnified_prediction_is_brought_back(leg_data, placement):
    train, truth, faces = leg_data
    radius = 0.25 * _bbox_diag(truth)
    pred = _shrink_and_bump(truth, faces, centre_vertex=len(truth) // 2, radius=radius)
    out = PartCorrector(placement=placement).fit(train, faces).correct(pred)[0]
    before = _edge_length_error(pred, truth, faces)
    after = _edge_length_error(out, truth, faces)
    assert after <= 0.5 * before, (before, after)
    # it stays where the prediction is
    assert np.linalg.norm(out.mean(0) - pred.mean(0)) < 1e-9
    rmse_before = np.sqrt(np.mean(np.sum((pred - truth) ** 2, 1)))
    rmse_after = np.sqrt(np.mean(np.sum((out - truth) ** 2, 1)))
    assert rmse_after < rmse_before


def test_frames_are_independent_and_batches_agree(leg_data):
    train, truth, faces = leg_data
    rng = np.random.default_rng(3)
    preds = np.stack([0.95 * truth, truth + 0.002 * rng.normal(size=truth.shape),
                      train[2] * 0.9])
    pc = PartCorrector(batch_size=2).fit(train, faces)
    together = pc.correct(preds)
    for i in range(3):
        np.testing.assert_allclose(together[i], pc.correct(preds[i])[0], atol=1e-12)
    flat = pc.correct(preds.reshape(3, -1))
    np.testing.assert_allclose(flat, together, atol=1e-12)


def test_degenerate_triangles_finite_output_one_warning(leg_data):
    train, truth, faces = leg_data
    preds = np.stack([truth.copy(), truth.copy()])
    f0, f1 = faces[0], faces[10]
    preds[0, f0[1]] = preds[0, f0[0]]  # zero-area triangles around an edge
    preds[0, f1] = preds[0, f1[0]]  # a triangle collapsed to a point
    # flip: move a vertex far through the opposite side of its neighbourhood
    v = faces[40, 0]
    preds[1, v] = 2 * preds[1].mean(axis=0) - preds[1, v]
    pc = PartCorrector().fit(train, faces)
    with pytest.warns(DegenerateTriangleWarning):  # the far flipped vertex alone is seen
        assert pc.correct(preds[1:], return_n_degenerate=True)[1] > 0
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        out, n_bad = pc.correct(preds, return_n_degenerate=True)
    mine = [w for w in caught if issubclass(w.category, DegenerateTriangleWarning)]
    assert len(mine) == 1
    assert n_bad > 0 and str(n_bad) in str(mine[0].message)
    share = f"({100 * n_bad / (2 * len(faces)):.2g}% of its {len(faces)} triangles"
    assert share in str(mine[0].message)
    assert np.all(np.isfinite(out))
    # the damage stays local: far from the collapsed vertices the mesh is still good
    assert _edge_length_error(out[0], truth, faces) < 0.05
    quiet = clone(pc).set_params(warn_degenerate=False).fit(train, faces)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        quiet.correct(preds)


def test_a_crease_the_training_meshes_share_is_not_regularised(leg_data):
    # Skinned captures fold where thighs or buttocks press together, in the training
    # meshes as much as in a prediction. A prediction folded where its neighbours are
    # folded alike keeps its own rotations and is not counted; a fold no neighbour has
    # is still counted.
    train, truth, faces = leg_data
    rest = train.mean(axis=0)  # the template: no crease
    v = faces[40, 0]
    ring = np.setdiff1d(faces[(faces == v).any(axis=1)], [v])

    def creased(V):  # v pushed two edge lengths into the surface, past its one-ring
        out = V.copy()
        centre = V[..., ring, :].mean(axis=-2)
        outward = V[..., v, :] - centre
        outward /= np.linalg.norm(outward, axis=-1, keepdims=True)
        edge = np.linalg.norm(V[..., ring, :] - V[..., [v], :], axis=-1).mean(axis=-1)
        out[..., v, :] = centre - 2.0 * edge[..., None] * outward
        return out

    pc = PartCorrector().fit(creased(train), faces, reference=rest)
    prediction = creased(truth)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out, n_bad = pc.correct(prediction, return_n_degenerate=True)
    assert n_bad == 0
    assert np.linalg.norm(out[0, v] - prediction[v]) < 0.05 * _bbox_diag(truth)
    plain = PartCorrector().fit(train, faces, reference=rest)
    with pytest.warns(DegenerateTriangleWarning):
        assert plain.correct(prediction, return_n_degenerate=True)[1] > 0


def test_sharp_tip_of_the_template_is_not_a_fold():
    # A needle tip (valence-3 apex): its three triangles pass the fold test on the
    # template itself. Correcting a training mesh regularises nothing and stays silent;
    # a real flip of one of them is still seen.
    V, F = tube_mesh(n_rings=6, n_around=3)
    V[-1, 2] += 3.0
    rng = np.random.default_rng(0)
    train = np.stack([V @ Rotation.random(random_state=k).as_matrix().T
                      + 0.002 * rng.normal(size=V.shape) for k in range(6)])
    pc = PartCorrector(n_neighbors=2).fit(train, F)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out, n_bad = pc.correct(train[1], return_n_degenerate=True)
    assert n_bad == 0
    assert np.abs(out[0] - train[1]).max() < 0.05
    flipped = train[1].copy()
    flipped[-1] = 2 * flipped[-2] - flipped[-1]  # the apex pushed through the tip
    with pytest.warns(DegenerateTriangleWarning):
        pc.correct(flipped)


def test_persistence_and_clone(leg_data, tmp_path):
    train, truth, faces = leg_data
    pc = PartCorrector(n_neighbors=2, name="left_leg").fit(train, faces)
    path = tmp_path / "pc.joblib"
    joblib.dump(pc, path)
    loaded = joblib.load(path)
    pred = 0.92 * truth
    np.testing.assert_array_equal(loaded.correct(pred), pc.correct(pred))
    # the file holds the training meshes once: the arrays derived from them are rebuilt
    state = pc.__getstate__()
    assert "training_vertices_" in state and "_train_centred_t" not in state
    np.testing.assert_array_equal(loaded._train_centred_t, pc._train_centred_t)
    assert clone(pc).get_params() == pc.get_params()


def test_bad_inputs_raise_clear_errors(leg_data):
    train, truth, faces = leg_data
    with pytest.raises(ValueError, match="n_neighbors=50 exceeds"):
        PartCorrector(n_neighbors=50, name="left_leg").fit(train, faces)
    with pytest.raises(ValueError, match="placement"):
        PartCorrector(placement="nowhere").fit(train, faces)
    with pytest.raises(ValueError, match="faces"):
        PartCorrector().fit(train, faces + len(truth))
    pc = PartCorrector(name="left_leg").fit(train, faces)
    with pytest.raises(ValueError, match="'left_leg'.*vertices per frame"):
        pc.correct(truth[:-1])
    bad = np.stack([truth, truth])
    bad[1, 0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN.*frame 1"):
        pc.correct(bad)
    from sklearn.exceptions import NotFittedError

    with pytest.raises(NotFittedError):
        PartCorrector().correct(truth)


def test_triangle_rotations_are_polar_factors_of_deformation_gradients(leg_data):
    train, truth, faces = leg_data
    rng = np.random.default_rng(11)
    pred = _shrink_and_bump(truth, faces, 5, 0.2 * _bbox_diag(truth))
    pred = pred + 0.002 * rng.normal(size=pred.shape)
    pc = PartCorrector(n_neighbors=2).fit(train, faces)
    R, idx = pc.triangle_rotations(pred)
    assert R.shape == (1, 2, len(faces), 3, 3)
    for k in range(2):
        neighbour = pc.training_vertices_[idx[0, k]].astype(float)  # as stored
        D = deformation_gradients(neighbour, pred, faces)
        np.testing.assert_allclose(R[0, k], polar_rotation(D), atol=1e-9)
        for f in range(0, len(faces), 37):
            np.testing.assert_allclose(R[0, k, f], polar(D[f])[0], atol=1e-9)


# ----------------------------------------------- fixed (band) vertices, prediction weight


def _boundary(faces):
    return np.sort(np.asarray(igl.boundary_loop(faces), dtype=np.int64))  # the hip ring


def test_fixed_vertices_keep_the_prediction_and_the_rest_is_corrected(leg_data):
    train, truth, faces = leg_data
    fixed = _boundary(faces)  # where stitching attaches the leg
    pc = PartCorrector().fit(train, faces, fixed=fixed)
    # identity: a training mesh, rigidly moved, comes back unchanged
    R = Rotation.from_rotvec([0.3, 0.1, -0.5]).as_matrix()
    moved = train[5] @ R.T + [0.1, 0.2, -0.3]
    np.testing.assert_allclose(pc.correct(moved)[0], moved, atol=1e-6 * _bbox_diag(moved))
    pred = _shrink_and_bump(truth, faces, centre_vertex=len(truth) // 2,
                            radius=0.25 * _bbox_diag(truth))
    out = pc.correct(pred)[0]
    assert np.array_equal(out[fixed], pred[fixed])
    # away from the pinned ring the edge lengths are brought back as without it
    far = np.ones(len(truth), bool)
    far[fixed] = False
    keep = far[faces].all(axis=1)
    free_faces = faces[keep]
    before = _edge_length_error(pred, truth, free_faces)
    after = _edge_length_error(out, truth, free_faces)
    assert after <= 0.5 * before, (before, after)


def test_prediction_weight_blends_prediction_and_correction_linearly(leg_data):
    train, truth, faces = leg_data
    pred = _shrink_and_bump(truth, faces, 7, 0.2 * _bbox_diag(truth))[None]
    for fixed in (None, _boundary(faces)):
        base = PartCorrector(placement="centroid").fit(train, faces, fixed=fixed)
        full = base.correct(pred)
        half = clone(base).set_params(prediction_weight=0.3).fit(
            train, faces, fixed=fixed).correct(pred)
        np.testing.assert_allclose(half, 0.3 * pred + 0.7 * full,
                                   atol=1e-9 * _bbox_diag(truth))
    # the paper's blend is the default; the weight must be in [0, 1)
    assert PartCorrector().prediction_weight == 0.0
    for bad in (1.0, -0.1, "half"):
        with pytest.raises(ValueError, match="prediction_weight"):
            PartCorrector(prediction_weight=bad).fit(train, faces)
    with pytest.raises(ValueError, match="fixed vertices of part 'leg'"):
        PartCorrector(name="leg").fit(train, faces, fixed=[0, len(truth)])
    with pytest.raises(ValueError, match="duplicates"):
        PartCorrector().fit(train, faces, fixed=[0, 0])


def test_capped_training_meshes_keep_one_of_each_duplicate(leg_data):
    # Long captures repeat themselves: ten distinct training meshes, each three times
    # (slightly jittered). Capped at ten, the correction keeps one of each; a kept mesh
    # still comes back unchanged, and the cap must leave room for the neighbours.
    train, truth, faces = leg_data
    distinct = train[:10]
    rng = np.random.default_rng(0)
    repeated = np.concatenate([distinct + 1e-5 * rng.normal(size=distinct.shape)
                               for _ in range(3)])
    pc = PartCorrector(max_training_meshes=10).fit(repeated, faces)
    kept = pc.training_indices_ % 10
    assert sorted(kept.tolist()) == list(range(10))
    np.testing.assert_array_equal(pc.training_vertices_,
                                  repeated[pc.training_indices_].astype(np.float32))
    out = pc.correct(repeated[pc.training_indices_[3]])
    assert np.abs(out[0] - repeated[pc.training_indices_[3]]).max() < 1e-4 * _bbox_diag(truth)
    everything = PartCorrector(max_training_meshes=None).fit(repeated, faces)
    assert len(everything.training_vertices_) == 30
    with pytest.raises(ValueError, match="fewer meshes than n_neighbors"):
        PartCorrector(n_neighbors=4, max_training_meshes=3).fit(repeated, faces)
