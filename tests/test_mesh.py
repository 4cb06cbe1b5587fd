"""Tests of the shared mesh-edge helpers (sklmotion._mesh), against trimesh where it has them."""

import numpy as np
import pytest
import trimesh

from sklmotion._mesh import (
    boundary_half_edges,
    corner_edge_keys,
    edge_face_pairs,
    edge_ids,
    face_adjacency,
    mesh_edges,
    order_loop,
)


@pytest.fixture(scope="module")
def sphere():
    return trimesh.creation.icosphere(subdivisions=2)


def test_mesh_edges_match_trimesh(sphere):
    edges, face_edge = mesh_edges(sphere.faces)
    expected = np.unique(np.sort(sphere.edges_unique, axis=1), axis=0)
    np.testing.assert_array_equal(edges, expected)
    # every face corner edge id points at that corner's edge
    F = sphere.faces
    for k in range(3):
        np.testing.assert_array_equal(edges[face_edge[:, k]],
                                      np.sort(F[:, [k, (k + 1) % 3]], axis=1))
    assert np.all(np.bincount(face_edge.ravel()) == 2)  # closed manifold


def test_edge_ids_and_corner_keys(sphere):
    n = len(sphere.vertices)
    edges, face_edge = mesh_edges(sphere.faces)
    pairs = sphere.faces[:, [1, 0]]  # reversed corner edges
    np.testing.assert_array_equal(edge_ids(edges, n, pairs), face_edge[:, 0])
    assert edge_ids(edges, n, np.array([[0, 0]]))[0] == -1
    keys = corner_edge_keys(sphere.faces, n).reshape(-1, 3)
    np.testing.assert_array_equal(keys, (edges[:, 0] * n + edges[:, 1])[face_edge])


def test_edge_face_pairs_match_trimesh(sphere):
    edges, face_edge = mesh_edges(sphere.faces)
    pairs = np.sort(edge_face_pairs(face_edge, len(edges)), axis=1)
    expected = np.sort(sphere.face_adjacency, axis=1)
    assert {tuple(p) for p in pairs.tolist()} == {tuple(p) for p in expected.tolist()}
    with pytest.raises(ValueError, match="closed and manifold"):
        e, fe = mesh_edges(sphere.faces[1:])
        edge_face_pairs(fe, len(e))


def test_face_adjacency_edge_and_vertex(sphere):
    adj = face_adjacency(sphere.faces)
    expected = {tuple(sorted(p)) for p in sphere.face_adjacency.tolist()}
    r, c = adj.nonzero()
    assert {(a, b) for a, b in zip(r.tolist(), c.tolist(), strict=True) if a < b} == expected
    assert set(adj.data.tolist()) == {1.0}
    vadj = face_adjacency(sphere.faces, shared="vertex").toarray()
    F = sphere.faces
    shared = (F[:, None, :, None] == F[None, :, None, :]).any(-1).sum(-1)
    np.fill_diagonal(shared, 0)
    np.testing.assert_array_equal(vadj, shared)
    with pytest.raises(ValueError, match="shared"):
        face_adjacency(F, shared="corner")


def test_boundary_half_edges_follow_the_outline(sphere):
    inside = sphere.triangles_center[:, 2] > 0.3
    half = boundary_half_edges(sphere.faces, inside)
    sub = trimesh.Trimesh(sphere.vertices, sphere.faces[inside], process=False)
    outline = {tuple(sorted(e)) for e in sub.edges[trimesh.grouping.group_rows(
        sub.edges_sorted, require_count=1)].tolist()}
    assert {tuple(sorted(e)) for e in half.tolist()} == outline
    loop = order_loop(half, directed=True)
    # directed: consecutive loop vertices are the boundary half-edges themselves
    assert {(a, b) for a, b in zip(loop.tolist(), np.roll(loop, -1).tolist(), strict=True)} == \
        {tuple(e) for e in half.tolist()}


def test_order_loop_rejects_pinches_and_pieces():
    square = np.array([[0, 1], [1, 2], [2, 3], [0, 3]])
    assert sorted(order_loop(square, "x").tolist()) == [0, 1, 2, 3]
    eight = np.vstack([square, [[0, 4], [4, 5], [0, 5]]])
    with pytest.raises(ValueError, match="vertex 0 has 4 boundary edges"):
        order_loop(eight, "the boundary")
    two = np.vstack([square, [[5, 6], [6, 7], [5, 7]]])
    with pytest.raises(ValueError, match="several pieces"):
        order_loop(two, "the boundary")
    with pytest.raises(ValueError, match="several pieces"):
        order_loop(np.array([[0, 1], [1, 2], [2, 0], [3, 4], [4, 5], [5, 3]]), directed=True)
    with pytest.raises(ValueError, match="starts two edges"):
        order_loop(np.array([[0, 1], [0, 2], [1, 2], [2, 0]])[[0, 1, 2]], directed=True)
