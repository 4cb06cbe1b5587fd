import pickle

import igl
import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from sklmotion.reconstruct.poisson import (
    PoissonSolver,
    deformation_gradients,
    triangle_edges,
    triangle_frames,
)


@pytest.fixture(scope="module")
def sphere():
    m = trimesh.creation.icosphere(2)
    return np.asarray(m.vertices, dtype=float), np.asarray(m.faces, dtype=np.int64)


def _wobble(V, seed=0, amount=0.05):
    rng = np.random.default_rng(seed)
    return V * [1.0, 1.3, 0.8] + amount * rng.normal(size=V.shape) + [0.5, -1.0, 2.0]


def test_deformation_gradient_of_similarity_is_the_map(sphere):
    V, F = sphere
    A = 1.7 * Rotation.from_rotvec([0.3, -0.2, 0.9]).as_matrix()
    J = deformation_gradients(V, V @ A.T + [1.0, 2.0, 3.0], F)
    assert J.shape == (len(F), 3, 3)
    np.testing.assert_allclose(J, np.broadcast_to(A, J.shape), atol=1e-12)


def test_deformation_gradient_of_affine_map_matches_in_plane(sphere):
    V, F = sphere
    A = np.array([[1.2, 0.3, -0.1], [0.0, 0.7, 0.4], [0.2, -0.5, 1.5]])
    J = deformation_gradients(V, V @ A.T - 4.0, F)
    E = triangle_frames(V, F)[..., :2]  # reference edge vectors as columns
    np.testing.assert_allclose(J @ E, A @ E, atol=1e-12)
    # and a rigid map gives a proper rotation everywhere
    R = Rotation.from_rotvec([1.0, 0.5, -2.0]).as_matrix()
    J = deformation_gradients(V, V @ R.T, F)
    np.testing.assert_allclose(J, np.broadcast_to(R, J.shape), atol=1e-12)


def test_deformation_gradients_batched_and_broadcast(sphere):
    V, F = sphere
    W = np.stack([_wobble(V, s) for s in range(3)])
    J = deformation_gradients(V, W, F)
    assert J.shape == (3, len(F), 3, 3)
    for i in range(3):
        np.testing.assert_allclose(J[i], deformation_gradients(V, W[i], F))
    # per-triangle frames map exactly
    np.testing.assert_allclose(J @ triangle_frames(V, F), triangle_frames(W, F), atol=1e-12)


def test_poisson_identity_reproduces_mesh(sphere):
    V, F = sphere
    W = _wobble(V)
    solver = PoissonSolver(V, F)
    X = solver.solve(deformation_gradients(V, W, F), centroid=W.mean(axis=0))
    scale = np.linalg.norm(np.ptp(W, axis=0))
    assert np.abs(X - W).max() < 1e-8 * scale
    # default translation gauge: the reference centroid
    X0 = solver.solve(deformation_gradients(V, W, F))
    np.testing.assert_allclose(X0.mean(axis=0), V.mean(axis=0), atol=1e-12)
    np.testing.assert_allclose(X0 - X0.mean(0), W - W.mean(0), atol=1e-8 * scale)


def test_poisson_reference_geometry_other_than_rest(sphere):
    # the system can be built on any non-degenerate geometry of the same faces
    V, F = sphere
    ref = _wobble(V, seed=5, amount=0.02)
    W = _wobble(V, seed=6)
    X = PoissonSolver(ref, F).solve(deformation_gradients(ref, W, F), centroid=W.mean(0))
    np.testing.assert_allclose(X, W, atol=1e-9)


def test_poisson_dirichlet_exact_and_rest_matches(sphere):
    V, F = sphere
    W = _wobble(V, seed=1)
    fixed = np.array([0, 7, 33, 100])
    solver = PoissonSolver(V, F, fixed=fixed)
    X = solver.solve(deformation_gradients(V, W, F), W[fixed])
    np.testing.assert_allclose(X, W, atol=1e-9)
    # inconsistent targets: fixed vertices still exact, others move
    rng = np.random.default_rng(2)
    J = deformation_gradients(V, W, F) + 0.1 * rng.normal(size=(len(F), 3, 3))
    target = W[fixed] + 0.3
    X = solver.solve(J, target)
    np.testing.assert_array_equal(X[fixed], target)
    assert np.all(np.isfinite(X))


def test_poisson_is_weighted_least_squares(sphere):
    # compare with a dense least-squares solve of sum_f a_f |grad_f X - J_f|^2
    V, F = sphere
    rng = np.random.default_rng(3)
    J = rng.normal(size=(len(F), 3, 3))
    fixed = np.array([4, 50])
    known = rng.normal(size=(2, 3))
    X = PoissonSolver(V, F, fixed=fixed).solve(J, known)

    G = igl.grad(V, F).toarray()  # rows d * n_f + f
    a = igl.doublearea(V, F) / 2
    sw = np.sqrt(np.tile(a, 3))[:, None]
    T = J.transpose(2, 0, 1).reshape(3 * len(F), 3)  # row d * n_f + f, column c
    free = np.setdiff1d(np.arange(len(V)), fixed)
    lhs = sw * G[:, free]
    rhs = sw * (T - G[:, fixed] @ known)
    Xfree = np.linalg.lstsq(lhs, rhs, rcond=None)[0]
    np.testing.assert_allclose(X[free], Xfree, atol=1e-9)


def test_laplacian_is_negated_cotmatrix(sphere):
    V, F = sphere
    solver = PoissonSolver(V, F)
    diff = solver.laplacian + igl.cotmatrix(V, F)
    assert abs(diff).max() < 1e-12


def test_batched_solve_and_rhs_level(sphere):
    V, F = sphere
    Ws = np.stack([_wobble(V, s) for s in range(4)])
    J = deformation_gradients(V, Ws, F)
    solver = PoissonSolver(V, F)
    X = solver.solve(J, centroid=Ws.mean(axis=1))
    np.testing.assert_allclose(X, Ws, atol=1e-9)
    B = solver.rhs(J)
    assert B.shape == (len(V), 12)
    Y = solver.solve_rhs(B)
    np.testing.assert_allclose(Y[:, 3:6] - Y[:, 3:6].mean(0), Ws[1] - Ws[1].mean(0), atol=1e-9)


def test_pickle_drops_factor_and_still_solves(sphere):
    V, F = sphere
    W = _wobble(V)
    solver = PoissonSolver(V, F, fixed=[3]).factorize()
    clone = pickle.loads(pickle.dumps(solver))
    assert clone._factorisation is None
    J = deformation_gradients(V, W, F)
    np.testing.assert_allclose(clone.solve(J, W[[3]]), solver.solve(J, W[[3]]))


def test_bad_inputs_raise_clear_errors(sphere):
    V, F = sphere
    Vd = V.copy()
    Vd[F[0, 1]] = Vd[F[0, 0]]
    with pytest.raises(ValueError, match="zero-area"):
        PoissonSolver(Vd, F)
    with pytest.raises(ValueError, match="zero-area"):
        deformation_gradients(Vd, V, F)
    two = np.vstack([V, V + 5.0])
    F2 = np.vstack([F, F + len(V)])
    with pytest.raises(ValueError, match="connected components"):
        PoissonSolver(two, F2)
    with pytest.raises(ValueError, match="no fixed vertex"):
        PoissonSolver(two, F2, fixed=[0])
    PoissonSolver(two, F2, fixed=[0, len(V)])  # one per component is fine
    solver = PoissonSolver(V, F, fixed=[1, 2])
    J = deformation_gradients(V, V, F)
    with pytest.raises(ValueError, match="fixed_positions"):
        solver.solve(J)
    with pytest.raises(ValueError, match="fixed_positions must have shape"):
        solver.solve(J, np.zeros((3, 3)))
    with pytest.raises(ValueError, match="gradients must have shape"):
        solver.solve(J[:-1], np.zeros((2, 3)))
    J_nan = J.copy()
    J_nan[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        solver.solve(J_nan, np.zeros((2, 3)))
    with pytest.raises(ValueError, match="faces"):
        PoissonSolver(V, F + len(V))


def test_solve_edges_equals_gradient_solve(sphere):
    V, F = sphere
    W = np.stack([_wobble(V, s) for s in range(2)])
    fixed = np.array([2, 90])
    solver = PoissonSolver(V, F, fixed=fixed)
    E = triangle_edges(W, F)
    assert E.shape == (2, len(F), 2, 3)
    X = solver.solve_edges(E, W[:, fixed])
    np.testing.assert_allclose(X, W, atol=1e-9)
    # inconsistent targets: identical to the gradient formulation
    rng = np.random.default_rng(8)
    E_noisy = E + 0.05 * rng.normal(size=E.shape)
    ref_edges = triangle_edges(V, F)
    # the map J with J e_ref = e_target (in-plane), built by least squares per face
    frames = triangle_frames(V, F)
    J = np.empty((2, len(F), 3, 3))
    for b in range(2):
        tgt = np.concatenate([E_noisy[b].transpose(0, 2, 1), np.zeros((len(F), 3, 1))], axis=2)
        J[b] = tgt @ np.linalg.inv(frames)
    np.testing.assert_allclose(ref_edges.transpose(0, 2, 1), frames[..., :2])
    np.testing.assert_allclose(solver.solve_edges(E_noisy, W[:, fixed]),
                               solver.solve(J, W[:, fixed]), atol=1e-10)
    np.testing.assert_allclose(solver.edge_rhs(E_noisy), solver.rhs(J), atol=1e-10)
