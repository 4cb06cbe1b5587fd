import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sklmotion.procrustes import apply_rigid, generalized_procrustes, rigid_align


def test_rigid_align_matches_scipy_align_vectors():
    rng = np.random.default_rng(3)
    src = rng.normal(size=(40, 3))
    tgt = src @ Rotation.random(random_state=4).as_matrix().T + rng.normal(scale=0.05,
                                                                            size=(40, 3))
    w = rng.random(40)
    R, t = rigid_align(src, tgt, w)
    # scipy solves the same weighted problem on centred point sets
    cs, ct = np.average(src, axis=0, weights=w), np.average(tgt, axis=0, weights=w)
    ref, _ = Rotation.align_vectors(tgt - ct, src - cs, weights=w)
    np.testing.assert_allclose(R, ref.as_matrix(), atol=1e-10)
    np.testing.assert_allclose(t, ct - R @ cs, atol=1e-10)


@pytest.mark.parametrize("offset", [1e3, 1e4])
def test_rigid_align_far_from_the_origin(offset):
    # the cross-covariance is formed without centring copies (S^T W T - cs ct^T), which
    # costs about 1e-16 (offset / size)^2 of the rotation: 1e-10 a thousand sizes away
    rng = np.random.default_rng(5)
    src = rng.normal(size=(300, 3))
    R0 = Rotation.random(random_state=6).as_matrix()
    far = np.array([offset, -0.5 * offset, 0.25 * offset])
    R, t = rigid_align(src + far, (src @ R0.T) + 2 * far)
    tol = 1e-15 * offset ** 2
    np.testing.assert_allclose(R, R0, atol=max(tol, 1e-12))
    np.testing.assert_allclose((src + far) @ R.T + t, src @ R0.T + 2 * far,
                               atol=max(tol, 1e-12) * offset)


def test_batched_equals_single_and_is_proper_rotation():
    rng = np.random.default_rng(0)
    frames = rng.normal(size=(6, 30, 3))
    mirror = frames[0] * [-1, 1, 1]  # a reflection must still give det = +1
    R, t = rigid_align(frames, mirror)
    for f in range(6):
        Rf, tf = rigid_align(frames[f], mirror)
        np.testing.assert_allclose(R[f], Rf, atol=1e-12)
        np.testing.assert_allclose(t[f], tf, atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    moved = apply_rigid(frames, R, t)
    np.testing.assert_allclose(moved[2], frames[2] @ R[2].T + t[2])


def test_generalized_procrustes_recovers_shape_of_rigid_copies():
    rng = np.random.default_rng(1)
    shape = rng.normal(size=(25, 3))
    rots = Rotation.random(8, random_state=2).as_matrix()
    frames = np.einsum("fab,pb->fpa", rots, shape) + rng.normal(size=(8, 1, 3))
    mean = generalized_procrustes(frames)
    np.testing.assert_allclose(mean, frames[0], atol=1e-9)  # kept in frame 0's placement


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="equal size"):
        rigid_align(np.zeros((4, 3)), np.zeros((5, 3)))
    with pytest.raises(ValueError, match="weights"):
        rigid_align(np.ones((4, 3)), np.ones((4, 3)), weights=-np.ones(4))
