"""Synthetic humanoid subjects: a watertight skinned body mesh with its part segmentation."""

from __future__ import annotations

from dataclasses import dataclass

import igl
import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.sparse.linalg import spsolve

from sklmotion._mesh import boundary_half_edges, face_adjacency, mesh_edges, order_loop
from sklmotion.datasets._implicit import BodyModel, Ellipsoid, RoundCone, mesh_body
from sklmotion.datasets.skeleton import DEFAULT_PROPORTIONS, Skeleton, make_skeleton
from sklmotion.segmentation import Segmentation, segment_from_curves

__all__ = ["Subject", "make_subject", "make_subject_pair", "PART_PARENTS",
           "SOURCE_PROPORTIONS", "TARGET_PROPORTIONS"]


@dataclass(eq=False)
class Subject:
    """One synthetic person: rest mesh, skeleton, skinning and segmentation.

    Attributes
    ----------
    name : str
    vertices : ndarray of shape (n_vertices, 3)
        Rest-pose (A-pose) vertices; z up, facing +y.
    faces : ndarray of shape (n_faces, 3)
    skeleton : Skeleton
    skinning_weights : ndarray of shape (n_vertices, n_joints)
        Smooth weights, rows summing to one.
    segmentation : Segmentation
        The 5-part tree (torso root; arms and legs) with overlap bands and their loops.
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    skeleton: Skeleton
    skinning_weights: np.ndarray
    segmentation: Segmentation

    @property
    def n_vertices(self) -> int:
        return int(len(self.vertices))

    def __repr__(self) -> str:
        return (f"Subject(name={self.name!r}, n_vertices={self.n_vertices}, "
                f"n_faces={len(self.faces)}, height={self.skeleton.proportions['height']:.2f})")


# ----------------------------------------------------------------------------------------
# Generator
# ----------------------------------------------------------------------------------------

#: Part tree of every generated subject (root first).
PART_PARENTS: dict[str, str | None] = {
    "torso": None,
    "left_arm": "torso",
    "right_arm": "torso",
    "left_leg": "torso",
    "right_leg": "torso",
}

# Limb part -> (implicit group, joint the limb hangs from, next joint down the limb).
_LIMBS = {
    "left_arm": ("l_arm", "l_shoulder", "l_elbow"),
    "right_arm": ("r_arm", "r_shoulder", "r_elbow"),
    "left_leg": ("l_leg", "l_hip", "l_knee"),
    "right_leg": ("r_leg", "r_hip", "r_knee"),
}

MIN_VERTICES = 800
_RADIUS_NOISE = 0.03  # relative standard deviation of the per-primitive radius jitter
_SKIN_SPREAD = 8e-4  # heat-diffusion time (m^2) smoothing the skinning weights
_SKIN_TEMPERATURE = 0.02  # m, softness of the initial nearest-primitive weights
_BAND_WIDTH = 0.065  # m, distance between the two loops of a joint, along the bone


def _body_model(skeleton: Skeleton, rng: np.random.Generator | None) -> BodyModel:
    """Primitives of the implicit body, sized from the skeleton's proportions."""
    p = skeleton.proportions
    pos = {n: skeleton.rest_positions[i] for i, n in enumerate(skeleton.names)}
    g = p["girth"]
    # Vertical sizes follow the skeleton's own segment lengths (make_skeleton rescales
    # the chain so that the head top lands at the requested height).
    trunk = pos["neck"][2] - pos["l_hip"][2]
    head_len = float(np.linalg.norm(pos["head_top"] - pos["head"]))

    def jitter() -> float:
        if rng is None:
            return 1.0
        return float(np.exp(_RADIUS_NOISE * np.clip(rng.standard_normal(), -2.0, 2.0)))

    def ell(center, radii, joint, axes=None) -> Ellipsoid:
        axes = np.eye(3) if axes is None else np.asarray(axes, float)
        return Ellipsoid(np.asarray(center, float), axes,
                         np.asarray(radii, float) * jitter(), skeleton.index(joint))

    def cone(a, b, ra, rb, joint) -> RoundCone:
        s = jitter()
        return RoundCone(np.asarray(a, float), np.asarray(b, float), ra * s, rb * s,
                         skeleton.index(joint))

    hw = p["hip_width"] / 2
    up = np.array([0.0, 0.0, 1.0])
    torso = [
        (ell(pos["pelvis"] + [0, -0.01, 0.0], [hw + 0.07 * g, 0.10 * g, 0.225 * trunk], "pelvis"),
         0.0),
        (ell(pos["spine"], [0.135 * g, 0.095 * g, 0.245 * trunk], "spine"), 0.08),
        (ell(pos["chest"] + [0, 0.005, 0.01], [0.16 * g, 0.105 * g, 0.263 * trunk], "chest"),
         0.08),
        (cone(pos["l_clavicle"], pos["l_shoulder"], 0.055 * g, 0.05 * g, "l_clavicle"), 0.05),
        (cone(pos["r_clavicle"], pos["r_shoulder"], 0.055 * g, 0.05 * g, "r_clavicle"), 0.05),
        (cone(pos["neck"] - 0.03 * up, pos["head"] + 0.02 * up, 0.055 * g, 0.05 * g, "neck"),
         0.04),
        (ell(pos["head"] + [0, 0.015, 0.5 * head_len],
             [0.33 * head_len, 0.41 * head_len, 0.5 * head_len], "head"), 0.03),
    ]
    groups = {"torso": torso}
    for side in "lr":
        sh, el, wr, ha = (pos[f"{side}_{n}"] for n in ("shoulder", "elbow", "wrist", "hand"))
        hand_len = float(np.linalg.norm(ha - wr))
        along = (ha - wr) / hand_len
        across = np.array([0.0, 1.0, 0.0])  # palms face the thighs: the hand is wide in y
        groups[f"{side}_arm"] = [
            (cone(sh, el, 0.05 * g, 0.04 * g, f"{side}_shoulder"), 0.0),
            (cone(el, wr, 0.039 * g, 0.028 * g, f"{side}_elbow"), 0.03),
            (ell(wr + 0.5 * hand_len * along, [0.6 * hand_len, 0.042 * g, 0.02 * g],
                 f"{side}_wrist", axes=np.stack([along, across, np.cross(along, across)])),
             0.025),
        ]
        hip, knee, ank = (pos[f"{side}_{n}"] for n in ("hip", "knee", "ankle"))
        foot = p["foot"]
        groups[f"{side}_leg"] = [
            (cone(hip, knee, 0.072 * g, 0.05 * g, f"{side}_hip"), 0.0),
            (cone(knee, ank, 0.047 * g, 0.032 * g, f"{side}_knee"), 0.04),
            # Calf muscle, a third of the way down the shank, slightly behind the bone.
            (ell(knee + 0.32 * (ank - knee) + [0, -0.012 * g, 0],
                 [0.05 * g, 0.052 * g, 0.27 * np.linalg.norm(ank - knee)],
                 f"{side}_knee"), 0.04),
            (ell([ank[0], ank[1] + 0.25 * foot, 0.04], [0.045 * g, 0.6 * foot, 0.04],
                 f"{side}_ankle"), 0.03),
        ]
    joins = [("l_arm", 0.04), ("r_arm", 0.04), (("l_leg", "r_leg"), 0.05)]
    return BodyModel(groups, joins)


def _grid_spacing(n_vertices: int, height: float) -> float:
    # Marching cubes at 1 cm gives ~21600 vertices on a 1.75 m body; aim for at least 4x
    # the requested count, and never coarser than 1.1 cm (hands and the gap between the
    # thighs must stay resolved).
    h = 0.01 * np.sqrt(21600.0 / (4.0 * n_vertices))
    return float(min(h, 0.011) * height / 1.75)


# Skinning chains: (parent joint, [(joint, node it starts at, centre offset, half-width)],
# end node). Joint ``i`` takes over from joint ``i-1`` along a linear ramp of the given
# half-width (metres for a 1.75 m body) centred ``offset`` past its node; linear ramps keep
# linear blend skinning from folding more than needed in a bend (see skinning_weights).
_CHAINS = {
    "torso": ("pelvis", [("spine", "spine", 0.0, 0.08), ("chest", "chest", 0.0, 0.08),
                         ("neck", "neck", 0.03, 0.035), ("head", "head", 0.0, 0.035)],
              "head_top"),
}
for _s in "lr":
    _CHAINS[f"{_s}_arm"] = ("chest", [
        (f"{_s}_clavicle", f"{_s}_clavicle", 0.05, 0.04),
        (f"{_s}_shoulder", f"{_s}_shoulder", 0.03, 0.12),
        (f"{_s}_elbow", f"{_s}_elbow", 0.0, 0.10),
        (f"{_s}_wrist", f"{_s}_wrist", 0.0, 0.04)], f"{_s}_hand")
    _CHAINS[f"{_s}_leg"] = ("pelvis", [
        (f"{_s}_hip", f"{_s}_hip", 0.10, 0.16),
        (f"{_s}_knee", f"{_s}_knee", 0.0, 0.12),
        (f"{_s}_ankle", f"{_s}_ankle", 0.0, 0.05)], f"{_s}_toe")


def _chain_of_joint(skeleton: Skeleton) -> dict[int, str]:
    """Joint index -> the chain whose primitives it drives (its region of the body)."""
    out = {skeleton.index("pelvis"): "torso"}
    for chain, (_, links, _) in _CHAINS.items():
        for joint, *_ in links:
            out[skeleton.index(joint)] = chain
    return out


def _polyline_parameter(points: np.ndarray, nodes: np.ndarray, softness: float
                        ) -> np.ndarray:
    """Arc length of each point's nearest point on a polyline, ends extended to infinity.

    At a bend the nearest segment switches abruptly on the concave side; a softmin over
    the segments' distances (width ``softness``) keeps the parameter continuous there.
    """
    seg = np.diff(nodes, axis=0)
    length = np.linalg.norm(seg, axis=1)
    start = np.r_[0.0, np.cumsum(length)[:-1]]
    dist = np.empty((len(points), len(seg)))
    param = np.empty((len(points), len(seg)))
    for i in range(len(seg)):
        t = (points - nodes[i]) @ seg[i] / length[i] ** 2
        t = np.clip(t, -np.inf if i == 0 else 0.0, np.inf if i == len(seg) - 1 else 1.0)
        dist[:, i] = np.linalg.norm(points - (nodes[i] + t[:, None] * seg[i]), axis=1)
        param[:, i] = start[i] + t * length[i]
    soft = np.exp(-(dist - dist.min(axis=1, keepdims=True)) / softness)
    return np.sum(soft * param, axis=1) / soft.sum(axis=1)


def _chain_weights(points: np.ndarray, skeleton: Skeleton, chain: str) -> np.ndarray:
    """Weights (n_points, n_joints) of one chain: linear ramps along its polyline."""
    parent, links, end = _CHAINS[chain]
    scale = skeleton.proportions["height"] / 1.75
    pos = skeleton.rest_positions
    nodes = np.array([pos[skeleton.index(node)] for _, node, *_ in links]
                     + [pos[skeleton.index(end)]])
    if chain == "torso":
        nodes = np.vstack([pos[skeleton.index(parent)], nodes])
    u = _polyline_parameter(points, nodes, _SKIN_TEMPERATURE * scale)
    arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(nodes, axis=0), axis=1))]
    first = 1 if chain == "torso" else 0
    w = np.zeros((len(points), skeleton.n_joints))
    previous = np.ones(len(points))  # S_{i-1}: share of joints from i-1 on
    joints = [parent] + [joint for joint, *_ in links]
    for i, (_, _, offset, half) in enumerate(links):
        centre = arc[first + i] + offset * scale
        step = np.clip((u - centre) / (2 * half * scale) + 0.5, 0.0, 1.0)
        step = np.minimum(step, previous)
        w[:, skeleton.index(joints[i])] += previous - step
        previous = step
    w[:, skeleton.index(joints[-1])] += previous
    return w


def skinning_weights(vertices: np.ndarray, faces: np.ndarray, model: BodyModel,
                     skeleton: Skeleton) -> np.ndarray:
    """Smooth LBS weights: ramps along each body chain, blended by soft chain membership.

    Every vertex belongs softly to the chains (torso; each arm from the clavicle; each leg
    from the hip) whose primitives are nearest (``exp(-(d - d_min) / T)`` over the signed
    distances ``d``). Along a chain, the weight passes from one joint to the next by a
    linear ramp centred on the joint: wide at knees and elbows (about 2.5 limb radii each
    side, which is what keeps linear blend skinning from folding the inside of a strong
    bend), narrow at wrists, ankles and the neck, so hands, feet and the head stay rigid.
    One implicit heat step ``(M - t L) W = M W0`` (cotangent Laplacian, Voronoi mass)
    removes the kinks; rows are renormalised to sum to one.
    """
    chain_of = _chain_of_joint(skeleton)
    chains = list(_CHAINS)
    d = np.stack([p.distance(vertices) for p in model.primitives], axis=1)
    prim_chain = np.array([chains.index(chain_of[p.joint]) for p in model.primitives])
    dist = np.full((len(vertices), len(chains)), np.inf)
    for c in range(len(chains)):
        dist[:, c] = d[:, prim_chain == c].min(axis=1)
    member = np.exp(-(dist - dist.min(axis=1, keepdims=True)) / _SKIN_TEMPERATURE)
    member /= member.sum(axis=1, keepdims=True)
    w0 = np.zeros((len(vertices), skeleton.n_joints))
    for c, chain in enumerate(chains):
        w0 += member[:, c, None] * _chain_weights(vertices, skeleton, chain)
    lap = igl.cotmatrix(vertices, faces)
    mass = igl.massmatrix(vertices, faces, igl.MASSMATRIX_TYPE_VORONOI)
    w = spsolve((mass - _SKIN_SPREAD * lap).tocsc(), mass @ w0)
    w = np.clip(np.asarray(w), 0.0, None)
    w[w < 1e-6] = 0.0
    return w / w.sum(axis=1, keepdims=True)


def _component_of(mask: np.ndarray, seed: int, adj: sp.csr_matrix) -> np.ndarray:
    """Faces of ``mask`` edge-connected to face ``seed`` (which must be in ``mask``)."""
    idx = np.flatnonzero(mask)
    sub = adj[idx][:, idx]
    _, lab = connected_components(sub, directed=False)
    out = np.zeros(len(mask), bool)
    out[idx[lab == lab[np.searchsorted(idx, seed)]]] = True
    return out


def _disc(faces: np.ndarray, adj: sp.csr_matrix, mask: np.ndarray, distal: int,
          proximal: int) -> np.ndarray:
    """Grow ``mask``'s component around face ``distal`` into a disc: hole-free, no pinch.

    The face set is closed under "fill the holes" (everything not connected to face
    ``proximal`` through the outside joins it) and under "absorb the fan of a vertex the
    boundary passes twice"; on a genus-0 surface the result is a closed disc.
    """
    inside = _component_of(mask, distal, adj)
    vertex_faces = sp.csr_matrix(
        (np.ones(faces.size), (faces.ravel(), np.repeat(np.arange(len(faces)), 3))))
    for _ in range(len(faces)):
        if inside[proximal]:
            raise RuntimeError("a limb region reached the torso")
        inside = ~_component_of(~inside, proximal, adj)
        half = boundary_half_edges(faces, inside)
        counts = np.bincount(half[:, 0], minlength=vertex_faces.shape[0])
        pinched = np.flatnonzero(counts > 1)
        if len(pinched) == 0:
            return inside
        inside[vertex_faces[pinched].indices] = True
    raise RuntimeError("could not grow a limb region into a disc")


def _order_loop(half: np.ndarray) -> np.ndarray:
    try:
        return order_loop(half, "the boundary of a limb region", directed=True)
    except ValueError as exc:
        raise RuntimeError(str(exc)) from None


def limb_loops(vertices: np.ndarray, faces: np.ndarray, model: BodyModel,
               skeleton: Skeleton) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Parent-side and child-side vertex loops around each limb near its joint.

    A limb's region is the set of vertices nearest to one of its primitives; the loops
    are the boundaries of the discs of limb faces beyond two planes orthogonal to the
    first bone (at distance ``d`` and ``d + band width`` from the joint: about 0.11 m
    down the upper arm and 0.14 m down the thigh, below the armpit and the crotch, band
    width 0.065 m, both scaled with height). Each disc is made hole- and pinch-free
    (:func:`_disc`), so its boundary is one simple loop; if the two loops share a vertex
    both planes move down the limb and apart, and if an edge joins them (the band would
    be one triangle strip wide there, with no room for a seam strictly inside it) the
    child-side plane moves further down.

    Both loops of a limb run with the limb side on their left, seen from outside the
    body (the order of the boundary half-edges of the limb-side disc).
    """
    prims = model.primitives
    groups = np.array(model.primitive_groups())
    d = np.stack([p.distance(vertices) for p in prims], axis=1)
    nearest_group = groups[np.argmin(d, axis=1)]
    adj = face_adjacency(faces)
    edges, _ = mesh_edges(faces)
    edge_len = float(np.mean(np.linalg.norm(
        vertices[faces[:, 0]] - vertices[faces[:, 1]], axis=1)))
    rest = skeleton.rest_positions
    scale = skeleton.proportions["height"] / 1.75
    chest = rest[skeleton.index("chest")]
    proximal = int(np.argmin(np.linalg.norm(vertices[faces].mean(axis=1) - chest, axis=1)))
    loops = {}
    for part, (group, joint, child) in _LIMBS.items():
        a, b = rest[skeleton.index(joint)], rest[skeleton.index(child)]
        axis = (b - a) / np.linalg.norm(b - a)
        s = (vertices - a) @ axis
        in_limb = nearest_group == group
        face_ok = np.all(in_limb[faces], axis=1)
        face_s = s[faces].min(axis=1)
        distal = int(np.argmax(np.where(face_ok, s[faces].mean(axis=1), -np.inf)))
        start = (0.14 if part.endswith("leg") else 0.11) * scale
        width = _BAND_WIDTH * scale
        shift = widen = 0
        for _ in range(16):
            d1 = start + 0.5 * edge_len * shift
            d2 = d1 + width + 0.5 * edge_len * (shift + widen)
            child_disc = _disc(faces, adj, face_ok & (face_s > d2), distal, proximal)
            parent_disc = _disc(faces, adj, (face_ok & (face_s > d1)) | child_disc,
                                distal, proximal)
            outer = _order_loop(boundary_half_edges(faces, parent_disc))
            inner = _order_loop(boundary_half_edges(faces, child_disc))
            if np.intersect1d(outer, inner).size:
                shift += 1
            elif _loops_joined(edges, outer, inner):
                widen += 1  # the parent-side loop stays; the child-side one moves down
            else:
                loops[part] = (outer, inner)
                break
        else:
            raise ValueError(
                f"could not place two disjoint loops around {part!r}: the limb probably "
                "touches another part; change the proportions")
    return loops


def _loops_joined(edges: np.ndarray, outer: np.ndarray, inner: np.ndarray) -> bool:
    """Whether a mesh edge runs from one loop straight to the other."""
    on_outer, on_inner = np.isin(edges, outer), np.isin(edges, inner)
    return bool(np.any((on_outer[:, 0] & on_inner[:, 1]) | (on_inner[:, 0] & on_outer[:, 1])))


def _check_limbs_apart(vertices: np.ndarray, model: BodyModel, tol: float) -> None:
    """Raise if two limbs touch away from the torso.

    Near the crotch both legs come close inside the torso's blend; elsewhere a surface
    point within ``tol`` of two limbs means they touch (and the hip loops could not go
    round one leg each).
    """
    limb_groups = [g for g in model.groups if g != model.root]
    near = np.stack([model.group_field(g, vertices) < tol for g in limb_groups], axis=1)
    away = model.group_field(model.root, vertices) > model.max_blend()
    both = (near.sum(axis=1) > 1) & away
    if both.any():
        pairs = sorted({tuple(np.asarray(limb_groups)[row].tolist()) for row in near[both]})
        raise ValueError(
            f"limbs touch each other ({pairs} at {int(both.sum())} vertices); change the "
            "proportions (e.g. larger hip_width or shoulder_width, smaller girth)")


def _check_proportions(proportions: dict | None) -> dict:
    if proportions is None:
        return {}
    if not isinstance(proportions, dict):
        raise TypeError(f"proportions must be a dict or None; got {type(proportions).__name__}")
    unknown = sorted(set(proportions) - set(DEFAULT_PROPORTIONS))
    if unknown:
        raise ValueError(
            f"unknown proportion(s) {unknown}; known: {sorted(DEFAULT_PROPORTIONS)}")
    checked = {}
    for key, value in proportions.items():
        try:
            number = float(value)
        except (TypeError, ValueError):
            raise TypeError(f"proportion {key!r} must be a number; got {value!r}") from None
        if not np.isfinite(number) or (key != "arm_angle" and number <= 0):
            raise ValueError(f"proportion {key!r} must be a positive finite number; got {value}")
        checked[key] = number
    return checked


def _generator(random_state) -> np.random.Generator | None:
    """``None`` (no jitter), or a Generator from an int, a Generator or a RandomState."""
    if random_state is None:
        return None
    if isinstance(random_state, np.random.RandomState):
        return np.random.default_rng(random_state.randint(0, 2**31 - 1))
    try:
        return np.random.default_rng(random_state)
    except (TypeError, ValueError):
        raise TypeError(
            "random_state must be None, an int, a numpy Generator or RandomState; "
            f"got {random_state!r}") from None


def make_subject(
    n_vertices: int = 2700,
    proportions: dict | None = None,
    name: str = "subject",
    random_state: int | np.random.Generator | None = None,
) -> Subject:
    """Generate a synthetic person: watertight genus-0 body mesh, skeleton, skinning, parts.

    The body is the zero set of a smooth union of round cones (limbs, neck, shoulders) and
    ellipsoids (trunk, head, hands, feet) placed on the skeleton's A-pose
    (:func:`~sklmotion.datasets.skeleton.make_skeleton`), meshed by marching cubes,
    decimated to exactly ``n_vertices`` vertices and relaxed onto the implicit surface.

    Parameters
    ----------
    n_vertices : int, default=2700
        Number of mesh vertices (at least 800).
    proportions : dict, optional
        Overrides of :data:`~sklmotion.datasets.skeleton.DEFAULT_PROPORTIONS` (height,
        limb lengths, ``girth`` scaling all radii, ...).
    name : str, default="subject"
    random_state : int, numpy Generator or RandomState, or None
        Seeds a small radius jitter of every primitive and the marching-cubes grid offset,
        so that shapes and connectivity differ between seeds. ``None`` gives the
        noise-free body on an unshifted grid. Same seed, identical arrays.

    Returns
    -------
    Subject
        With its 5-part segmentation (torso root; ``left_arm``, ``right_arm``,
        ``left_leg``, ``right_leg``), built by
        :func:`~sklmotion.segmentation.segment_from_curves` from two loops per limb.

    Raises
    ------
    ValueError
        For a too small ``n_vertices``, an unknown proportion, or proportions that make
        the limbs touch (the surface would not be genus 0).

    Examples
    --------
    >>> from sklmotion.datasets.body import make_subject
    >>> s = make_subject(n_vertices=1500, random_state=0)
    >>> s.n_vertices, s.segmentation.names
    (1500, ['torso', 'left_arm', 'right_arm', 'left_leg', 'right_leg'])
    >>> bool(np.allclose(s.skinning_weights.sum(axis=1), 1.0))
    True
    """
    if isinstance(n_vertices, bool) or not isinstance(n_vertices, (int, np.integer)):
        raise TypeError(f"n_vertices must be an int; got {type(n_vertices).__name__}")
    if n_vertices < MIN_VERTICES:
        raise ValueError(f"n_vertices must be at least {MIN_VERTICES}; got {n_vertices}")
    skeleton = make_skeleton(_check_proportions(proportions))
    rng = _generator(random_state)
    model = _body_model(skeleton, rng)
    offset = np.zeros(3) if rng is None else rng.uniform(0.0, 1.0, 3)
    h = _grid_spacing(int(n_vertices), skeleton.proportions["height"])
    vertices, faces = mesh_body(model, int(n_vertices), h, offset)
    _check_limbs_apart(vertices, model, h)
    weights = skinning_weights(vertices, faces, model, skeleton)
    curves = limb_loops(vertices, faces, model, skeleton)
    segmentation = segment_from_curves(len(vertices), faces, PART_PARENTS, curves)
    return Subject(name, vertices, faces, skeleton, weights, segmentation)


#: Proportions of the default pair (source: shorter, stockier; target: taller, slimmer).
SOURCE_PROPORTIONS: dict[str, float] = {
    "height": 1.70, "leg_length": 0.82, "torso_length": 0.53, "girth": 1.08,
    "hip_width": 0.19, "shoulder_width": 0.39, "upper_arm": 0.28, "forearm": 0.25,
}
TARGET_PROPORTIONS: dict[str, float] = {
    "height": 1.86, "leg_length": 0.95, "torso_length": 0.52, "girth": 0.92,
    "hip_width": 0.18, "shoulder_width": 0.40, "upper_arm": 0.31, "forearm": 0.28,
    "head_size": 0.22, "foot": 0.18,
}


def make_subject_pair(random_state: int | None = 0) -> tuple[Subject, Subject]:
    """The default source and target subjects: two different people.

    Source: 2700 vertices, shorter and stockier (:data:`SOURCE_PROPORTIONS`); target:
    5000 vertices, taller, slimmer, longer legs (:data:`TARGET_PROPORTIONS`). Builds in
    about 2 s of CPU time; nothing is cached.

    Parameters
    ----------
    random_state : int or None, default=0
        Seeds both subjects (each gets its own derived seed).

    Returns
    -------
    source, target : Subject
        Named ``"source"`` and ``"target"``.

    Examples
    --------
    >>> from sklmotion.datasets.body import make_subject_pair
    >>> src, tgt = make_subject_pair(random_state=0)  # doctest: +SKIP
    >>> src.n_vertices, tgt.n_vertices  # doctest: +SKIP
    (2700, 5000)
    """
    rng = np.random.default_rng(random_state)
    seeds = rng.integers(0, 2**31 - 1, size=2)
    source = make_subject(2700, SOURCE_PROPORTIONS, name="source", random_state=int(seeds[0]))
    target = make_subject(5000, TARGET_PROPORTIONS, name="target", random_state=int(seeds[1]))
    return source, target
