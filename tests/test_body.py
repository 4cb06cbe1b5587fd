"""Synthetic humanoid subjects: mesh topology, segmentation, skinning, determinism."""

import igl
import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from sklmotion.datasets.body import PART_PARENTS, make_subject, make_subject_pair
from sklmotion.datasets.skeleton import forward_kinematics, linear_blend_skinning
from sklmotion.reconstruct.stitching import cut_open_band
from sklmotion.segmentation import mesh_edges

LIMBS = [name for name, parent in PART_PARENTS.items() if parent is not None]


@pytest.fixture(scope="module")
def pair():
    return make_subject_pair(random_state=0)


@pytest.fixture(scope="module")
def small():
    return make_subject(n_vertices=1500, random_state=7)


@pytest.fixture(params=["source", "target", "small"])
def subject(request, pair, small):
    return {"source": pair[0], "target": pair[1], "small": small}[request.param]


def _edge_face_counts(faces):
    edges, face_edge = mesh_edges(faces)
    return edges, np.bincount(face_edge.ravel(), minlength=len(edges))


def _boundary_edges(faces):
    """Undirected boundary edges (in exactly one face) of a face set, as a set of pairs."""
    edges, counts = _edge_face_counts(faces)
    return {tuple(e) for e in edges[counts == 1].tolist()}


def _loop_edges(loop):
    return {tuple(sorted(p)) for p in zip(loop.tolist(), np.roll(loop, -1).tolist(),
                                          strict=True)}


# -- mesh ----------------------------------------------------------------------------

def test_mesh_is_closed_oriented_genus0_single_component(subject):
    v, f = subject.vertices, subject.faces
    assert v.dtype == np.float64 and f.dtype == np.int64
    _, counts = _edge_face_counts(f)
    assert np.all(counts == 2), "every edge must lie in exactly two faces"
    assert igl.is_edge_manifold(f)[0]
    assert np.all(igl.is_vertex_manifold(f))
    assert igl.euler_characteristic(f) == 2
    assert igl.facet_components(f)[0] == 1
    assert len(np.unique(f)) == len(v), "no unreferenced vertices"
    mesh = trimesh.Trimesh(v, f, process=False)
    assert mesh.is_watertight and mesh.is_winding_consistent
    assert mesh.volume > 0, "faces must be oriented outward"
    # Outward: the normal at the top of the head points up.
    top = np.argmax(v[:, 2])
    assert mesh.vertex_normals[top, 2] > 0.8


def test_vertex_count_matches_request(pair, small):
    assert pair[0].n_vertices == 2700 and pair[1].n_vertices == 5000
    assert small.n_vertices == 1500
    for s in (*pair, small):
        assert len(s.faces) == 2 * s.n_vertices - 4


def test_triangles_are_well_shaped(subject):
    angles = np.degrees(igl.internal_angles(subject.vertices, subject.faces))
    assert angles.min() > 15.0
    assert np.percentile(angles.min(axis=1), 5) > 30.0


def test_default_subjects_differ(pair):
    source, target = pair
    assert (source.name, target.name) == ("source", "target")
    h_s = np.ptp(source.vertices[:, 2])
    h_t = np.ptp(target.vertices[:, 2])
    assert h_t - h_s > 0.1, "the target is taller"
    # Rest meshes reach the skeleton's height (head top) and stand on the floor.
    for s in pair:
        assert abs(s.vertices[:, 2].max() - s.skeleton.proportions["height"]) < 0.02
        assert abs(s.vertices[:, 2].min()) < 0.02
    vol_s = trimesh.Trimesh(source.vertices, source.faces, process=False).volume
    vol_t = trimesh.Trimesh(target.vertices, target.faces, process=False).volume
    assert vol_s / h_s**3 > 1.1 * vol_t / h_t**3, "the source is stockier"
    leg_s = source.skeleton.proportions["leg_length"] / source.skeleton.proportions["height"]
    leg_t = target.skeleton.proportions["leg_length"] / target.skeleton.proportions["height"]
    assert leg_t > leg_s


def test_body_is_left_right_and_faces_forward(pair):
    for s in pair:
        sk = s.skeleton
        hands = s.skinning_weights[:, [sk.index("l_wrist"), sk.index("r_wrist")]]
        left = s.vertices[hands[:, 0] > 0.9]
        right = s.vertices[hands[:, 1] > 0.9]
        assert left[:, 0].max() < -0.3 and right[:, 0].min() > 0.3
        foot = s.skinning_weights[:, sk.index("l_ankle")] > 0.9
        assert s.vertices[foot, 1].max() > 0.1, "toes point to +y"


# -- segmentation -------------------------------------------------------------------------

def test_parts_cover_every_vertex_and_face(subject):
    seg = subject.segmentation
    assert seg.names == list(PART_PARENTS)
    assert seg.parents == PART_PARENTS
    covered = np.zeros(subject.n_vertices, bool)
    for idx in seg.parts.values():
        covered[idx] = True
    assert covered.all()
    n_owners = np.zeros(len(subject.faces), int)
    for fi in seg.part_faces.values():
        n_owners[fi] += 1
    assert n_owners.min() == 1
    # Faces of two parts are exactly the band faces.
    band = np.zeros(len(subject.faces), bool)
    for fi in seg.band_faces.values():
        band[fi] = True
    np.testing.assert_array_equal(n_owners == 2, band)


@pytest.mark.parametrize("limb", LIMBS)
def test_band_is_cylinder_bounded_by_the_loops(subject, limb):
    seg = subject.segmentation
    band = subject.faces[seg.band_faces[limb]]
    verts, local = np.unique(band, return_inverse=True)
    local = local.reshape(band.shape)
    assert igl.euler_characteristic(local) == 0
    assert igl.is_edge_manifold(local)[0]
    boundary = [verts[b] for b in igl.boundary_loop_all(local)]
    assert len(boundary) == 2
    outer, inner = seg.loops[limb]
    # As vertex sets.
    assert {frozenset(b.tolist()) for b in boundary} == {frozenset(outer.tolist()),
                                                 frozenset(inner.tolist())}
    # As edge cycles: consecutive loop vertices are exactly the band's boundary edges.
    assert _boundary_edges(band) == _loop_edges(outer) | _loop_edges(inner)
    for loop in (outer, inner):
        assert len(np.unique(loop)) == len(loop) >= 6
    # Parent side touches the torso core, child side the limb core.
    torso_only = np.setdiff1d(seg.parts["torso"], seg.bands[limb])
    limb_only = np.setdiff1d(seg.parts[limb], seg.bands[limb])
    nbr = _neighbours(subject.faces, subject.n_vertices)
    assert np.isin(nbr[outer].indices, torso_only).any()
    assert not np.isin(nbr[outer].indices, limb_only).any()
    assert np.isin(nbr[inner].indices, limb_only).any()
    assert not np.isin(nbr[inner].indices, torso_only).any()


def _neighbours(faces, n):
    import scipy.sparse as sp

    edges, _ = mesh_edges(faces)
    a = sp.coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
    return (a + a.T).tocsr()


@pytest.mark.parametrize("limb", LIMBS)
def test_loops_run_with_the_limb_side_on_their_left(subject, limb):
    seg = subject.segmentation
    f = subject.faces
    limb_faces = f[seg.part_faces[limb]]
    directed = {tuple(h) for h in np.concatenate(
        [limb_faces[:, [0, 1]], limb_faces[:, [1, 2]], limb_faces[:, [2, 0]]]).tolist()}
    for loop in seg.loops[limb]:
        steps = zip(loop.tolist(), np.roll(loop, -1).tolist(), strict=True)
        assert all(step in directed for step in steps)


def test_loops_are_disjoint_and_separate_the_limbs(subject):
    seg = subject.segmentation
    loops = [np.asarray(loop) for c in LIMBS for loop in seg.loops[c]]
    all_v = np.concatenate(loops)
    assert len(np.unique(all_v)) == len(all_v)
    # Limb parts share no vertex with each other (the hip loops go round one leg each).
    for i, a in enumerate(LIMBS):
        for b in LIMBS[i + 1:]:
            assert np.intersect1d(seg.parts[a], seg.parts[b]).size == 0
    # Each limb part lies on its side of the body.
    for limb, sign in (("left_arm", -1), ("right_arm", 1), ("left_leg", -1),
                       ("right_leg", 1)):
        assert np.all(sign * subject.vertices[seg.parts[limb], 0] > 0)


def test_band_width(subject):
    seg = subject.segmentation
    for limb in LIMBS:
        outer, inner = seg.loops[limb]
        gap = np.linalg.norm(subject.vertices[outer].mean(0) - subject.vertices[inner].mean(0))
        assert 0.04 < gap < 0.15, (limb, gap)


def _check_room_for_a_seam(subject):
    # the stitcher's seams must fit strictly inside each band: no band is one triangle
    # strip wide anywhere (an edge running from one loop straight to the other)
    for limb in LIMBS:
        cut_open_band(subject.segmentation, limb, subject.vertices, strictly_inside=True)


def test_a_seam_fits_strictly_inside_every_band(subject):
    _check_room_for_a_seam(subject)


def test_a_seam_fits_inside_the_bands_of_a_coarse_mesh():
    # 900 vertices: the fixed band width is about one edge long here
    _check_room_for_a_seam(make_subject(900, {"height": 1.65, "girth": 1.15},
                                        random_state=1))


# -- skinning -------------------------------------------------------------------------------

def test_skinning_weights_are_a_partition_of_unity(subject):
    w = subject.skinning_weights
    assert w.shape == (subject.n_vertices, subject.skeleton.n_joints)
    assert np.all(w >= 0)
    np.testing.assert_allclose(w.sum(axis=1), 1.0, atol=1e-12)
    # End joints (no bone starts there) carry no weight.
    sk = subject.skeleton
    for end in ("head_top", "l_hand", "r_hand", "l_toe", "r_toe"):
        assert w[:, sk.index(end)].max() == 0


def _pose(sk, **angles):
    R = np.tile(np.eye(3), (sk.n_joints, 1, 1))
    for name, rotvec in angles.items():
        R[sk.index(name)] = Rotation.from_rotvec(np.radians(rotvec)).as_matrix()
    return R


def _edge_ratios(subject, R):
    sk = subject.skeleton
    A, t = forward_kinematics(sk, R, np.zeros((len(R), 3)))
    posed = linear_blend_skinning(subject.vertices, subject.skinning_weights, A, t)
    edges, _ = mesh_edges(subject.faces)
    rest = np.linalg.norm(np.diff(subject.vertices[edges], axis=1)[:, 0], axis=1)
    return np.linalg.norm(np.diff(posed[:, edges], axis=2)[:, :, 0], axis=2) / rest


def test_skinning_keeps_edge_lengths_in_everyday_poses(subject):
    """Walk / jog / swing poses: knees up to 100 deg, elbows 90, hips +60/-30, arms +-60."""
    sk = subject.skeleton
    R = np.stack([
        _pose(sk, l_hip=[30, 0, 0], r_hip=[-30, 0, 0], l_knee=[-60, 0, 0],
              l_shoulder=[-30, 0, 0], r_shoulder=[30, 0, 0], l_elbow=[30, 0, 0]),
        _pose(sk, l_hip=[60, 0, 0], r_hip=[-20, 0, 0], l_knee=[-100, 0, 0],
              r_knee=[-40, 0, 0], l_elbow=[90, 0, 0], r_elbow=[90, 0, 0],
              l_shoulder=[40, 0, 0], r_shoulder=[-40, 0, 0], spine=[10, 0, 10]),
        _pose(sk, l_hip=[60, 0, 0], r_hip=[-30, 0, 0], chest=[0, 0, 25], neck=[20, 0, 0]),
        _pose(sk, l_hip=[0, 30, 0], r_hip=[0, -30, 0], l_shoulder=[0, 60, 0],
              r_shoulder=[0, -60, 0], l_clavicle=[0, 10, 0]),
    ])
    ratio = _edge_ratios(subject, R)
    print(f"everyday poses: edge length ratio {ratio.min():.2f}..{ratio.max():.2f}")
    assert ratio.min() > 0.35 and ratio.max() < 2.0, (ratio.min(), ratio.max())


def test_skinning_does_not_collapse_in_a_deep_squat(subject):
    """Hips flexed 100 deg, knees 120 deg: the inside of the bends folds, within a bound.

    Linear blend skinning cannot keep the inside of a 120 degree bend above about a
    quarter of its rest length even on an ideal cylinder with a wide linear blend.
    """
    sk = subject.skeleton
    R = _pose(sk, l_hip=[100, 0, 0], r_hip=[100, 0, 0], l_knee=[-120, 0, 0],
              r_knee=[-120, 0, 0], spine=[20, 0, 0], chest=[10, 0, 0],
              l_elbow=[110, 0, 0], r_elbow=[110, 0, 0])[None]
    ratio = _edge_ratios(subject, R)
    print(f"deep squat: edge length ratio {ratio.min():.2f}..{ratio.max():.2f}")
    assert ratio.min() > 0.05 and ratio.max() < 2.5, (ratio.min(), ratio.max())


def test_skinning_weights_are_smooth(subject):
    """No weight changes faster than 20 per metre (a hard assignment would be ~40-50)."""
    edges, _ = mesh_edges(subject.faces)
    w = subject.skinning_weights
    length = np.linalg.norm(np.diff(subject.vertices[edges], axis=1)[:, 0], axis=1)
    slope = np.abs(w[edges[:, 0]] - w[edges[:, 1]]).max(axis=1) / length
    assert slope.max() < 20.0, slope.max()


# -- determinism and arguments ----------------------------------------------------------------

def test_same_seed_gives_identical_arrays(small):
    again = make_subject(n_vertices=1500, random_state=7)
    np.testing.assert_array_equal(again.vertices, small.vertices)
    np.testing.assert_array_equal(again.faces, small.faces)
    np.testing.assert_array_equal(again.skinning_weights, small.skinning_weights)
    for limb in LIMBS:
        for a, b in zip(again.segmentation.loops[limb], small.segmentation.loops[limb],
                        strict=True):
            np.testing.assert_array_equal(a, b)


def test_other_seed_changes_shape_and_connectivity(small):
    other = make_subject(n_vertices=1500, random_state=8)
    assert other.n_vertices == small.n_vertices
    assert not np.array_equal(other.faces, small.faces)
    assert not np.allclose(other.vertices, small.vertices)


def test_random_state_accepts_randomstate_and_generator():
    a = make_subject(n_vertices=900, random_state=np.random.RandomState(3))
    b = make_subject(n_vertices=900, random_state=np.random.RandomState(3))
    np.testing.assert_array_equal(a.vertices, b.vertices)
    c = make_subject(n_vertices=900, random_state=np.random.default_rng(5))
    d = make_subject(n_vertices=900, random_state=5)
    np.testing.assert_array_equal(c.vertices, d.vertices)


def test_proportions_are_applied():
    tall = make_subject(n_vertices=1000, proportions={"height": 1.95, "girth": 0.9,
                                                      "leg_length": 1.0, "head_size": 0.26})
    assert abs(tall.vertices[:, 2].max() - 1.95) < 0.02
    assert abs(tall.vertices[:, 2].min()) < 0.02
    assert tall.skeleton.proportions["girth"] == 0.9


@pytest.mark.parametrize("kwargs, error, match", [
    ({"n_vertices": 100}, ValueError, "n_vertices must be at least"),
    ({"n_vertices": 2700.0}, TypeError, "n_vertices must be an int"),
    ({"proportions": {"heigth": 1.8}}, ValueError, "unknown proportion"),
    ({"proportions": {"girth": -1.0}}, ValueError, "'girth' must be a positive"),
    ({"proportions": {"girth": "thick"}}, TypeError, "'girth' must be a number"),
    ({"proportions": [("girth", 1.0)]}, TypeError, "proportions must be a dict"),
    ({"random_state": "seed"}, TypeError, "random_state must be"),
    ({"proportions": {"hip_width": 0.02}}, ValueError, "limbs touch"),
    ({"proportions": {"arm_angle": 88.0}}, ValueError, "genus-0|limbs touch"),
])
def test_bad_arguments_raise_clear_errors(kwargs, error, match):
    with pytest.raises(error, match=match):
        make_subject(**{"n_vertices": 1000, **kwargs})
