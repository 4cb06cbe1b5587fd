"""Segmentation from curves and from painted labels: structure, validation, errors."""

import numpy as np
import pytest
from _tube import THREE_PARTS, ring, three_part_curves, three_part_tube, tube_mesh
from scipy.spatial.transform import Rotation

from sklmotion.segmentation import (
    Segmentation,
    mesh_edges,
    segment_from_curves,
    segment_from_labels,
)

N_RINGS, N_AROUND = 12, 8


def rings(*ks):
    return np.sort(np.concatenate([ring(k, N_AROUND) for k in ks]))


@pytest.fixture(scope="module")
def tube():
    return tube_mesh(N_RINGS, N_AROUND)


def test_tube_parts_bands_and_cover():
    vertices, faces, seg = three_part_tube(N_RINGS, N_AROUND)
    assert seg.names == ["torso", "top", "bottom"]
    assert seg.root == "torso" and seg.children("torso") == ["top", "bottom"]
    # top: loops ring 8 (parent side) and ring 10 (child side); bottom: rings 3 and 1
    np.testing.assert_array_equal(seg.bands["top"], rings(8, 9, 10))
    np.testing.assert_array_equal(seg.bands["bottom"], rings(1, 2, 3))
    top_pole = len(vertices) - 1
    np.testing.assert_array_equal(seg.parts["top"], np.append(rings(8, 9, 10, 11), top_pole))
    np.testing.assert_array_equal(seg.parts["torso"], rings(*range(1, 11)))
    # overlap of parent and child is exactly the band; the parts cover the mesh
    np.testing.assert_array_equal(np.intersect1d(seg.parts["torso"], seg.parts["top"]),
                                  seg.bands["top"])
    covered = np.unique(np.concatenate(list(seg.parts.values())))
    np.testing.assert_array_equal(covered, np.arange(len(vertices)))
    # every face in exactly one part, except band faces which are in two
    counts = np.bincount(np.concatenate(list(seg.part_faces.values())),
                         minlength=len(faces))
    band_faces = np.concatenate(list(seg.band_faces.values()))
    assert np.all(counts[band_faces] == 2)
    assert np.all(np.delete(counts, band_faces) == 1)
    idx, local = seg.submesh("top")
    np.testing.assert_array_equal(idx[local], faces[seg.part_faces["top"]])


def test_whole_body_segmentation():
    seg = Segmentation.whole_body(10)
    assert seg.names == ["body"] and seg.root == "body"
    np.testing.assert_array_equal(seg.parts["body"], np.arange(10))


def test_mesh_edges_of_tube(tube):
    vertices, faces = tube
    edges, face_edge = mesh_edges(faces)
    # closed genus-0 mesh: V - E + F = 2, every edge in two faces
    assert len(vertices) - len(edges) + len(faces) == 2
    assert np.all(np.bincount(face_edge.ravel()) == 2)


def test_parents_given_in_any_order_come_out_root_first(tube):
    vertices, faces = tube
    parents = {"top": "torso", "bottom": "torso", "torso": None}
    seg = segment_from_curves(len(vertices), faces, parents, three_part_curves(N_RINGS))
    assert seg.names[0] == "torso"


def test_chain_tree(tube):
    vertices, faces = tube
    parents = {"torso": None, "upper": "torso", "hand": "upper"}
    curves = {"upper": (ring(4), ring(5)), "hand": (ring(8), ring(9))}
    seg = segment_from_curves(len(vertices), faces, parents, curves)
    np.testing.assert_array_equal(seg.parts["upper"], rings(*range(4, 10)))
    np.testing.assert_array_equal(np.intersect1d(seg.parts["torso"], seg.parts["hand"]), [])


@pytest.mark.parametrize("which", ["top", "bottom"])
def test_swapped_pair_names_its_own_part(tube, which):
    vertices, faces = tube
    curves = three_part_curves(N_RINGS)
    curves[which] = curves[which][::-1]
    with pytest.raises(ValueError, match=f"loops of part '{which}' are swapped"):
        segment_from_curves(len(vertices), faces, THREE_PARTS, curves)


def test_swapped_pair_in_chain_names_its_part(tube):
    vertices, faces = tube
    parents = {"torso": None, "upper": "torso", "hand": "upper"}
    curves = {"upper": (ring(5), ring(4)), "hand": (ring(8), ring(9))}
    with pytest.raises(ValueError, match="part 'upper' are swapped"):
        segment_from_curves(len(vertices), faces, parents, curves)


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda c: {**c, "top": (c["top"][0], c["top"][1][:-1])},
         r"loop 1 \(child side\) of part 'top': not closed along mesh edges"),
        (lambda c: {**c, "top": (c["top"][0], np.append(c["top"][1], c["top"][1][0]))},
         r"loop 1 \(child side\) of part 'top': not simple"),
        (lambda c: {**c, "top": (c["top"][0], c["top"][1][[0, 2, 1, 3, 4, 5, 6, 7]])},
         r"loop 1 \(child side\) of part 'top': not closed"),
        (lambda c: {**c, "bottom": (c["top"][0], c["bottom"][1])},
         r"loop 0 \(parent side\) of part 'bottom' intersects loop 0 of part 'top'"),
        (lambda c: {**c, "top": (c["top"][0], [1, 2])}, r"part 'top': needs at least 3"),
        (lambda c: {**c, "top": (c["top"][0], c["top"][1] + 1000)}, "out of range"),
        (lambda c: {"top": c["top"]}, "curves must be given for exactly the child parts"),
        (lambda c: {**c, "top": c["top"][0]}, r"curves\['top'\] must be a pair"),
    ],
)
def test_bad_loops_are_named(tube, edit, message):
    vertices, faces = tube
    curves = edit(three_part_curves(N_RINGS))
    with pytest.raises(ValueError, match=message):
        segment_from_curves(len(vertices), faces, THREE_PARTS, curves)


def test_bad_tree_and_faces(tube):
    vertices, faces = tube
    curves = three_part_curves(N_RINGS)
    with pytest.raises(ValueError, match="exactly one root"):
        segment_from_curves(len(vertices), faces, {"a": None, "b": None}, {})
    with pytest.raises(ValueError, match="unknown parent 'arm'"):
        segment_from_curves(len(vertices), faces, {"torso": None, "top": "arm"}, curves)
    with pytest.raises(ValueError, match="faces must have shape"):
        segment_from_curves(len(vertices), faces[:, :2], THREE_PARTS, curves)
    with pytest.raises(ValueError, match="out of range for n_vertices=50"):
        segment_from_curves(50, faces, THREE_PARTS, curves)


def torus_mesh(n=12, m=8):
    """Grid torus; vertex (i, j) is i * m + j."""
    i, j = np.meshgrid(np.arange(n), np.arange(m), indexing="ij")
    a, b = i * m + j, ((i + 1) % n) * m + j
    c, d = ((i + 1) % n) * m + (j + 1) % m, i * m + (j + 1) % m
    faces = np.vstack([np.stack([a, b, c], -1).reshape(-1, 3),
                       np.stack([a, c, d], -1).reshape(-1, 3)])
    return n * m, faces


def torus_link(i, j, n=12, m=8):
    """Ordered 1-ring of vertex (i, j) of the grid torus (a small separating loop)."""
    steps = [(1, 0), (1, 1), (0, 1), (-1, 0), (-1, -1), (0, -1)]
    return np.array([((i + di) % n) * m + (j + dj) % m for di, dj in steps])


def test_loop_that_does_not_separate():
    n_v, faces = torus_mesh()
    meridian = lambda i: i * 8 + np.arange(8)  # noqa: E731
    with pytest.raises(ValueError,
                       match=r"loop 0 \(parent side\) of part 'b' does not separate"):
        segment_from_curves(n_v, faces, {"a": None, "b": "a"}, {"b": (meridian(0),
                                                                       meridian(3))})


def test_band_that_is_not_a_cylinder():
    # two small loops far apart on a torus: the "band" between them holds the handle
    n_v, faces = torus_mesh()
    with pytest.raises(ValueError, match="band of part 'b' .* is not a cylinder"):
        segment_from_curves(n_v, faces, {"a": None, "b": "a"},
                            {"b": (torus_link(0, 0), torus_link(6, 4))})


# ---------------------------------------------------------------- from labels
L_RINGS = 16  # a longer tube for the label tests: room for bands of two rings


@pytest.fixture(scope="module")
def long_tube():
    return tube_mesh(L_RINGS, N_AROUND, length=4.0)


def tube_labels(faces, n_vertices, top_from=10, bottom_to=4):
    """Per-face labels: 1 top (faces above ring top_from), 2 bottom (below bottom_to)."""
    low = (faces.min(axis=1) - 1) // N_AROUND
    high = np.where(faces.max(axis=1) == n_vertices - 1, L_RINGS,
                    (faces.max(axis=1) - 1) // N_AROUND)
    lab = np.zeros(len(faces), np.int64)
    lab[low >= top_from] = 1
    lab[(high <= bottom_to) | (faces.min(axis=1) == 0)] = 2
    return lab


@pytest.mark.parametrize("band_width", [1, 2])
def test_labels_band_grows_rings_on_both_sides(long_tube, band_width):
    vertices, faces = long_tube
    lab = tube_labels(faces, len(vertices))
    seg = segment_from_labels(len(vertices), faces, lab, THREE_PARTS, band_width=band_width)
    # the label boundary of "top" is ring 10, of "bottom" ring 4
    parent_loop, child_loop = seg.loops["top"]
    assert set(parent_loop) == set(ring(10 - band_width))
    assert set(child_loop) == set(ring(10 + band_width))
    assert set(seg.loops["bottom"][0]) == set(ring(4 + band_width))
    assert set(seg.loops["bottom"][1]) == set(ring(4 - band_width))
    np.testing.assert_array_equal(seg.bands["top"],
                                  rings(*range(10 - band_width, 10 + band_width + 1)))


def test_labels_bands_that_would_meet_are_narrowed_all_around(long_tube):
    vertices, faces = long_tube
    lab = tube_labels(faces, len(vertices))
    # 3 rings from each boundary meet at ring 7: each band stops one ring short of it
    seg = segment_from_labels(len(vertices), faces, lab, THREE_PARTS, band_width=3)
    assert set(seg.loops["top"][0]) == set(ring(8))
    assert set(seg.loops["top"][1]) == set(ring(13))
    assert set(seg.loops["bottom"][0]) == set(ring(6))
    assert set(seg.loops["bottom"][1]) == set(ring(1))
    assert not np.intersect1d(seg.bands["top"], seg.bands["bottom"]).size


def crotch_tube(n_around=16):
    """A finer tube labelled like a crotch: "bottom" (below ring 4) sends a tongue up
    three columns to ring 7, three rings below "top" (above ring 10)."""
    vertices, faces = tube_mesh(L_RINGS, n_around, length=4.0)
    low = (faces.min(axis=1) - 1) // n_around
    high = np.where(faces.max(axis=1) == len(vertices) - 1, L_RINGS,
                    (faces.max(axis=1) - 1) // n_around)
    column = (faces.min(axis=1) - 1) % n_around
    lab = np.zeros(len(faces), np.int64)
    lab[low >= 10] = 1
    lab[(high <= 4) | (faces.min(axis=1) == 0) | ((low < 7) & (column < 3))] = 2
    return vertices, faces, lab


def test_labels_bands_are_narrowed_only_where_joints_come_close():
    n_around = 16
    vertices, faces, lab = crotch_tube(n_around)
    n = len(vertices)
    seg = segment_from_labels(n, faces, lab, THREE_PARTS, band_width=2)
    top, bottom = seg.bands["top"], seg.bands["bottom"]
    assert not np.intersect1d(top, bottom).size
    # on the far side of the tube the top band keeps its full two rings below ring 10 ...
    far = np.arange(8, 13)
    assert set(ring(8, n_around)[far]) <= set(seg.loops["top"][0])
    # ... above the tongue it stops short: ring 8 is nearer to the tongue
    assert not set(ring(8, n_around)[:3]) & set(top)
    assert set(ring(8, n_around)[:3]) <= set(bottom)
    assert set(ring(12, n_around)) == set(seg.loops["top"][1])  # child side untouched
    for name in ("top", "bottom"):  # each band is still a cylinder between its loops
        bf = faces[seg.band_faces[name]]
        n_e = len(np.unique(np.sort(np.concatenate(
            [bf[:, [0, 1]], bf[:, [1, 2]], bf[:, [2, 0]]]), axis=1), axis=0))
        assert len(np.unique(bf)) - n_e + len(bf) == 0


def test_labels_mesh_units_match_rings(long_tube):
    vertices, faces = long_tube
    lab = tube_labels(faces, len(vertices))
    spacing = 4.0 / (L_RINGS - 1)
    by_rings = segment_from_labels(len(vertices), faces, lab, THREE_PARTS, band_width=2)
    by_units = segment_from_labels(len(vertices), faces, lab, THREE_PARTS,
                                   band_width=1.5 * spacing, vertices=vertices)
    for name in THREE_PARTS:
        np.testing.assert_array_equal(by_rings.parts[name], by_units.parts[name])
    tiny = segment_from_labels(len(vertices), faces, lab, THREE_PARTS,
                               band_width=1e-6, vertices=vertices)
    assert set(tiny.loops["top"][1]) == set(ring(11))  # at least one ring per side


def test_labels_per_vertex_and_by_name(long_tube):
    vertices, faces = long_tube
    names = np.array(list(THREE_PARTS))
    z = vertices[:, 2]
    vertex_lab = np.where(z > 0.5, 1, np.where(z < -0.6, 2, 0))
    by_index = segment_from_labels(len(vertices), faces, vertex_lab, THREE_PARTS,
                                   band_width=1)
    by_name = segment_from_labels(len(vertices), faces, names[vertex_lab], THREE_PARTS,
                                  band_width=1)
    for name in THREE_PARTS:
        np.testing.assert_array_equal(by_index.parts[name], by_name.parts[name])
    # the same split painted per face (majority of corners) gives the same segmentation
    face_lab = np.sort(vertex_lab[faces], axis=1)[:, 1]
    by_face = segment_from_labels(len(vertices), faces, face_lab, THREE_PARTS,
                                  band_width=1, labels_on="faces")
    for name in THREE_PARTS:
        np.testing.assert_array_equal(by_index.parts[name], by_face.parts[name])


def test_labels_errors(long_tube):
    vertices, faces = long_tube
    n = len(vertices)
    lab = tube_labels(faces, n)
    short_top = tube_labels(faces, n, 13, 4)  # "top" is rings 13-15 and the pole
    with pytest.raises(ValueError, match="covers the whole 'top' side"):
        segment_from_labels(n, faces, short_top, THREE_PARTS, band_width=3)
    with pytest.raises(ValueError, match="width 4 swallow part 'top': .* joint.s. with "
                                         "'torso'"):
        segment_from_labels(n, faces, short_top, THREE_PARTS, band_width=4)
    # the torso spans rings 4-10: no vertex is 4 rings from both of its joints
    for width in (4, 7):
        with pytest.raises(ValueError, match=f"width {width} swallow part 'torso': .* "
                                             "with 'top', 'bottom'"):
            segment_from_labels(n, faces, lab, THREE_PARTS, band_width=width)
    split = lab.copy()
    low = (faces.min(axis=1) - 1) // N_AROUND
    split[(lab == 0) & (low == 6) & ((faces.min(axis=1) - 1) % N_AROUND < 2)] = 1
    with pytest.raises(ValueError, match="part 'top' is painted in 2 disconnected pieces"):
        segment_from_labels(n, faces, split, THREE_PARTS)
    with pytest.raises(ValueError, match="parts 'top' and 'bottom' touch"):
        strip = (lab == 0) & ((faces.min(axis=1) - 1) % N_AROUND < 2)
        segment_from_labels(n, faces, np.where(strip, 1, lab), THREE_PARTS)
    with pytest.raises(ValueError, match="part 'bottom' has no faces"):
        segment_from_labels(n, faces, np.where(lab == 2, 0, lab), THREE_PARTS)
    with pytest.raises(ValueError, match="unknown parts \\['leg'\\]"):
        segment_from_labels(n, faces, np.array(["torso"] * (n - 1) + ["leg"]), THREE_PARTS)
    with pytest.raises(ValueError, match="label 7 is not a part index"):
        segment_from_labels(n, faces, np.full(n, 7), THREE_PARTS)
    with pytest.raises(ValueError, match="expected one per vertex"):
        segment_from_labels(n, faces, lab[:-1], THREE_PARTS)
    with pytest.raises(ValueError, match="band_width must be a positive number"):
        segment_from_labels(n, faces, lab, THREE_PARTS, band_width=0)
    with pytest.raises(ValueError, match="mesh must be closed"):
        segment_from_labels(n, faces[1:], lab[1:], THREE_PARTS)


def test_labels_on_synthetic_subject():
    body = pytest.importorskip("sklmotion.datasets.body")
    if not hasattr(body, "make_subject"):
        pytest.skip("make_subject not available")
    subject = body.make_subject(1500, random_state=0)
    seg = subject.segmentation
    labels = np.zeros(subject.n_vertices, np.int64)
    for k, name in enumerate(seg.names[1:], 1):
        labels[np.setdiff1d(seg.parts[name], seg.bands[name])] = k
    out = segment_from_labels(subject.n_vertices, subject.faces, labels, seg.parents,
                              band_width=2)
    assert out.names == seg.names
    for k, name in enumerate(seg.names):
        painted = np.flatnonzero(labels == k)
        # every painted vertex stays in its part; bands straddle the painted boundary
        assert np.isin(painted, out.parts[name]).all()
        if name != seg.root:
            assert np.isin(out.bands[name], painted).any()
            assert (~np.isin(out.bands[name], painted)).any()


def test_band_loop_pinch_is_absorbed_into_the_band(tube):
    import scipy.sparse as sp

    from sklmotion._segment_labels import _band_outer_loop  # segment_from_labels' band loops

    vertices, faces = tube
    edges, face_edge = mesh_edges(faces)
    n_f = len(faces)
    vertex_faces = sp.csr_matrix(
        (np.ones(faces.size), (faces.ravel(), np.repeat(np.arange(n_f), 3))),
        shape=(len(vertices), n_f))

    def strip(k, tri, j):  # tube face order: fan, then per ring-strip T1s then T2s
        return N_AROUND + 2 * N_AROUND * k + tri * N_AROUND + j

    low = (faces.min(axis=1) - 1) // N_AROUND
    side = (low >= 8) & (faces.min(axis=1) > 0)  # every face above ring 8
    band = side & (low == 8)  # the strip between rings 8 and 9 ...
    band[strip(9, 1, 3)] = True  # ... plus one triangle touching ring 9 at a vertex only
    pinch = ring(9)[3]
    loop, grown = _band_outer_loop(band, side, face_edge, len(edges), edges, vertex_faces,
                                   "top", "top")
    assert len(np.unique(loop)) == len(loop)  # simple
    pairs = np.sort(np.stack([loop, np.roll(loop, -1)], axis=1), axis=1)
    assert all((edges == p).all(axis=1).any() for p in pairs)  # closed along edges
    around = np.flatnonzero((faces == pinch).any(axis=1) & side)
    assert grown[around].all() and pinch not in loop
    assert grown.sum() == band.sum() + 2  # the two far faces at the pinch joined


@pytest.fixture(scope="module")
def close_thighs():
    """A synthetic body whose thighs nearly touch, painted like a user would: each leg
    label reaches up to the crotch, one ring of torso faces between the two legs."""
    from sklmotion.datasets.body import PART_PARENTS, make_subject

    subject = make_subject(1200, {"hip_width": 0.165, "girth": 1.1}, random_state=0)
    labels = np.zeros(subject.n_vertices, np.int64)
    for k, name in enumerate(list(PART_PARENTS)[1:], 1):
        labels[subject.segmentation.parts[name]] = k
    return subject, labels


def _edge_gap(faces, n_vertices, a, b):
    """Fewest mesh edges between vertex sets a and b."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import dijkstra

    e, _ = mesh_edges(faces)
    graph = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n_vertices,) * 2)
    return dijkstra(graph.tocsr(), directed=False, indices=a, min_only=True)[b].min()


def test_labels_on_body_with_touching_thighs_give_wide_bands_that_stitch(close_thighs):
    import trimesh

    from sklmotion.reconstruct.stitching import PartStitcher

    subject, labels = close_thighs
    n, faces = subject.n_vertices, subject.faces
    painted = [np.flatnonzero(labels == k) for k in (3, 4)]
    # the two leg labels are a ring apart at the crotch: two-ring bands would overlap
    assert _edge_gap(faces, n, painted[0], painted[1]) <= 2
    one = segment_from_labels(n, faces, labels, subject.segmentation.parents, band_width=1)
    seg = segment_from_labels(n, faces, labels, subject.segmentation.parents, band_width=2)
    for name in seg.names[1:]:
        assert len(seg.bands[name]) > 1.4 * len(one.bands[name])  # wider almost everywhere
    assert not np.intersect1d(seg.bands["left_leg"], seg.bands["right_leg"]).size
    default = segment_from_labels(n, faces, labels, subject.segmentation.parents)  # 3 rings
    assert all(len(default.bands[c]) > len(seg.bands[c]) for c in seg.names[1:])
    # the hand-curve path accepts the two hip loops however close they come
    assert _edge_gap(faces, n, seg.loops["left_leg"][0], seg.loops["right_leg"][0]) <= 2

    V = subject.vertices
    stitcher = PartStitcher().fit(V, seg)
    rng = np.random.default_rng(0)
    h = np.linalg.norm(V[faces[:, 0]] - V[faces[:, 1]], axis=1).mean()
    R = Rotation.from_rotvec([0.2, -0.1, 0.3]).as_matrix()
    noise = 0.02 * h
    parts = {name: V[seg.parts[name]] + noise * rng.standard_normal((len(seg.parts[name]), 3))
             for name in seg.names}
    parts["left_leg"] = parts["left_leg"] @ R.T + 0.3  # misplaced: re-attached on its band
    out = stitcher.stitch(parts)[0]
    mesh = trimesh.Trimesh(out, faces, process=False)
    assert mesh.is_watertight and mesh.body_count == 1
    # back to the body within twice the noise (3 coordinates), the leg 0.3 off re-attached
    assert np.sqrt(np.mean(np.sum((out - V) ** 2, axis=1))) < 2 * np.sqrt(3) * noise


def test_labels_of_two_joints_meeting_at_a_vertex_are_refused():
    n_around = 16
    vertices, faces, lab = crotch_tube(n_around)
    low = (faces.min(axis=1) - 1) // n_around
    column = (faces.min(axis=1) - 1) % n_around
    lab[(low < 9) & (column < 3) & (faces.min(axis=1) > 0)] = 2  # tongue up to ring 9
    # one more triangle of the tongue reaches ring 10, the top label's boundary, at a vertex
    tip = n_around + 2 * n_around * 9 + 1  # strip 9, first triangle kind, column 1
    assert sorted(((faces[tip] - 1) // n_around).tolist()) == [9, 9, 10]
    lab[tip] = 2
    shared = int(faces[tip].max())
    with pytest.raises(ValueError, match=f"label boundaries of parts 'top' and 'bottom' meet "
                                         f"at vertex {shared}"):
        segment_from_labels(len(vertices), faces, lab, THREE_PARTS, band_width=1)
