"""mesh_fingerprint: invariants checked against trimesh, invariance to face order."""

import numpy as np
import trimesh
from _tube import tube_mesh

from sklmotion.fingerprint import mesh_fingerprint


def test_invariants_match_trimesh_on_closed_and_open_tubes():
    vertices, faces = tube_mesh(10, 7)
    n_around = 7
    open_faces = faces[n_around:-n_around]  # both pole caps removed: two holes
    for F, loops in ((faces, 0), (open_faces, 2)):
        used = np.unique(F)
        mesh = trimesh.Trimesh(vertices, F, process=False)
        fp = mesh_fingerprint(F, len(vertices))
        assert fp.n_faces == len(F) and fp.n_edges == len(mesh.edges_unique)
        assert fp.n_boundary_loops == loops
        # trimesh's Euler number counts referenced vertices only
        assert fp.euler_characteristic - (len(vertices) - len(used)) == mesh.euler_number
        assert fp.n_components == 1 + (len(vertices) - len(used))


def test_digest_ignores_face_order_rotation_and_flip_but_not_vertex_numbering():
    _, faces = tube_mesh(6, 5)
    n = faces.max() + 1
    fp = mesh_fingerprint(faces, n)
    rng = np.random.default_rng(0)
    shuffled = faces[rng.permutation(len(faces))]
    rotated = np.roll(shuffled, rng.integers(3), axis=1)
    assert mesh_fingerprint(rotated, n) == fp
    assert mesh_fingerprint(rotated[:, ::-1], n) == fp
    perm = rng.permutation(n)
    other = mesh_fingerprint(perm[faces], n)
    assert other.digest != fp.digest
    assert (other.n_edges, other.euler_characteristic) == (fp.n_edges, fp.euler_characteristic)
    assert fp.differences(other)[0].startswith("same counts")
    assert mesh_fingerprint(faces, n + 1).differences(fp, "a", "b")[0] == (
        f"vertex count {n + 1} in a, {n} in b")
