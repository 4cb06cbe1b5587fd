"""Implicit (signed-distance) body model and its meshing.

A body is a few groups of primitives (round cones along bones, oriented ellipsoids for
the trunk, head, hands and feet). Primitives of a group are joined by a smooth minimum;
the arms and the legs are then blended into the torso, the two legs being joined to each
other by a hard minimum only (they must never fuse below the crotch). The zero level set
is meshed by marching cubes, decimated to the requested vertex count and relaxed onto the
implicit surface.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import igl
import numpy as np
import scipy.sparse as sp

from sklmotion._mesh import mesh_edges

__all__ = ["RoundCone", "Ellipsoid", "BodyModel", "mesh_body", "smooth_min"]

# Value of a group's field where none of its primitives was evaluated: "far outside".
_FAR = 1.0


@dataclass(frozen=True)
class RoundCone:
    """Convex hull of two spheres: centre ``a`` radius ``ra``, centre ``b`` radius ``rb``."""

    a: np.ndarray
    b: np.ndarray
    ra: float
    rb: float
    joint: int

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        r = max(self.ra, self.rb)
        return np.minimum(self.a, self.b) - r, np.maximum(self.a, self.b) + r

    def distance(self, p: np.ndarray) -> np.ndarray:
        # Exact signed distance to a round cone (after I. Quilez, "sdRoundCone").
        ba = self.b - self.a
        l2 = float(ba @ ba)
        rr = self.ra - self.rb
        a2 = l2 - rr * rr
        pa = p - self.a
        y = pa @ ba
        z = y - l2
        x2 = np.sum((pa * l2 - y[..., None] * ba) ** 2, axis=-1)
        y2 = y * y * l2
        z2 = z * z * l2
        k = np.sign(rr) * rr * rr * x2
        d_b = np.sqrt(x2 + z2) / l2 - self.rb
        d_a = np.sqrt(x2 + y2) / l2 - self.ra
        d_side = (np.sqrt(np.maximum(x2 * a2 / l2, 0.0)) + y * rr) / l2 - self.ra
        return np.where(np.sign(z) * a2 * z2 > k, d_b,
                        np.where(np.sign(y) * a2 * y2 < k, d_a, d_side))


@dataclass(frozen=True)
class Ellipsoid:
    """Ellipsoid with centre ``center``, orthonormal axes (rows of ``axes``) and radii."""

    center: np.ndarray
    axes: np.ndarray
    radii: np.ndarray
    joint: int

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        half = np.abs(self.axes.T) @ self.radii
        return self.center - half, self.center + half

    def distance(self, p: np.ndarray) -> np.ndarray:
        # Bound-corrected approximation k0 (k0 - 1) / k1 (I. Quilez), exact on the surface.
        q = (p - self.center) @ self.axes.T
        k0 = np.linalg.norm(q / self.radii, axis=-1)
        k1 = np.linalg.norm(q / self.radii**2, axis=-1)
        inside_far = k1 < 1e-12
        k1 = np.where(inside_far, 1.0, k1)
        return np.where(inside_far, -float(np.min(self.radii)), k0 * (k0 - 1.0) / k1)


def smooth_min(a: np.ndarray, b: np.ndarray, k: float) -> np.ndarray:
    """Polynomial smooth minimum; equals ``min(a, b)`` where ``|a - b| >= k``."""
    if k <= 0:
        return np.minimum(a, b)
    h = np.clip(0.5 + 0.5 * (b - a) / k, 0.0, 1.0)
    return b + h * (a - b) - k * h * (1.0 - h)


@dataclass
class BodyModel:
    """Groups of primitives and how they are blended.

    ``groups`` maps a group name to a list of ``(primitive, k)``: each primitive is
    smooth-min'ed into its group with blend radius ``k``. ``joins`` lists
    ``(group or tuple of groups, k)`` blended into the torso group in that order; a tuple
    is first combined with a hard minimum.
    """

    groups: dict[str, list] = field(default_factory=dict)
    joins: list = field(default_factory=list)
    root: str = "torso"

    @property
    def primitives(self) -> list:
        return [p for prims in self.groups.values() for p, _ in prims]

    def primitive_groups(self) -> list[str]:
        return [g for g, prims in self.groups.items() for _ in prims]

    def max_blend(self) -> float:
        ks = [k for prims in self.groups.values() for _, k in prims]
        ks += [k for _, k in self.joins]
        return float(max(ks))

    def _compose(self, group_fields: dict[str, np.ndarray]) -> np.ndarray:
        body = group_fields[self.root]
        for what, k in self.joins:
            if isinstance(what, tuple):
                other = group_fields[what[0]]
                for name in what[1:]:
                    other = np.minimum(other, group_fields[name])
            else:
                other = group_fields[what]
            body = smooth_min(body, other, k)
        return body

    def group_field(self, name: str, points: np.ndarray) -> np.ndarray:
        """Field of one group alone at points of shape (n, 3).

        As on the grid, a primitive is only evaluated in its padded bounding box.
        """
        pad = 2.0 * self.max_blend()
        acc = np.full(len(points), _FAR)
        for prim, k in self.groups[name]:
            lo, hi = prim.bounds()
            near = np.flatnonzero(np.all((points > lo - pad) & (points < hi + pad), axis=1))
            acc[near] = smooth_min(acc[near], prim.distance(points[near]), k)
        return acc

    def evaluate(self, points: np.ndarray) -> np.ndarray:
        """Signed field (negative inside) at arbitrary points of shape (n, 3)."""
        points = np.asarray(points, dtype=float)
        return self._compose({name: self.group_field(name, points) for name in self.groups})

    def value_and_gradient(self, points: np.ndarray, eps: float = 1e-5
                           ) -> tuple[np.ndarray, np.ndarray]:
        """Field and its forward-difference gradient."""
        value = self.evaluate(points)
        g = np.empty_like(points)
        for i in range(3):
            d = np.zeros(3)
            d[i] = eps
            g[:, i] = (self.evaluate(points + d) - value) / eps
        return value, g

    def evaluate_grid(self, origin: np.ndarray, h: float, shape: tuple[int, int, int]
                      ) -> np.ndarray:
        """Field on the regular grid ``origin + h * (i, j, k)``, array of ``shape``.

        Each primitive is evaluated only in its bounding box padded by twice the largest
        blend radius: outside it, it cannot change the sign of any smooth minimum.
        """
        pad = 2.0 * self.max_blend() + 2.0 * h
        axes = [origin[i] + h * np.arange(shape[i]) for i in range(3)]
        fields = {}
        for name, prims in self.groups.items():
            acc = np.full(shape, _FAR)
            for prim, k in prims:
                lo, hi = prim.bounds()
                i0 = np.clip(np.floor((lo - pad - origin) / h).astype(int), 0, shape)
                i1 = np.clip(np.ceil((hi + pad - origin) / h).astype(int) + 1, 0, shape)
                if np.any(i1 <= i0):
                    continue
                sl = tuple(slice(a, b) for a, b in zip(i0, i1, strict=True))
                grid = np.stack(np.meshgrid(*(ax[s] for ax, s in zip(axes, sl, strict=True)),
                                            indexing="ij"), axis=-1)
                acc[sl] = smooth_min(acc[sl], prim.distance(grid), k)
            fields[name] = acc
        return self._compose(fields)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        lows, highs = zip(*(p.bounds() for p in self.primitives), strict=True)
        return np.min(lows, axis=0), np.max(highs, axis=0)


def marching_cubes_mesh(model: BodyModel, h: float, offset: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Mesh the zero level set on a grid of spacing ``h`` shifted by ``offset * h``."""
    lo, hi = model.bounds()
    margin = 3 * h
    origin = lo - margin - np.asarray(offset) * h
    shape = tuple(int(n) for n in np.ceil((hi + margin - origin) / h).astype(int) + 1)
    values = model.evaluate_grid(origin, h, shape)
    # Exact zeros at grid corners make degenerate triangles.
    values[values == 0.0] = 1e-9
    # igl wants x fastest: S(x + y*nx + z*nx*ny).
    s = np.ascontiguousarray(values.transpose(2, 1, 0)).ravel()
    gx, gy, gz = (origin[i] + h * np.arange(shape[i]) for i in range(3))
    zz, yy, xx = np.meshgrid(gz, gy, gx, indexing="ij")
    gv = np.stack([xx.ravel(), yy.ravel(), zz.ravel()], axis=1)
    v, f, _ = igl.marching_cubes(s, gv, shape[0], shape[1], shape[2], 0.0)
    return v, f


def _clean(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Drop degenerate faces and unreferenced vertices (marching cubes leaves a few)."""
    f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 2] != f[:, 0])]
    used = np.unique(f)
    remap = np.full(len(v), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    return v[used], remap[f]


def topology_summary(v: np.ndarray, f: np.ndarray) -> dict:
    """Euler characteristic, components, edge-manifoldness of a triangle mesh."""
    f = np.asarray(f, dtype=np.int64)
    n_comp, _ = igl.facet_components(f)
    manifold = bool(igl.is_edge_manifold(f)[0])
    return {"euler": int(igl.euler_characteristic(f)), "components": int(n_comp),
            "edge_manifold": manifold, "n_vertices": int(len(np.unique(f)))}


def relax(v: np.ndarray, f: np.ndarray, model: BodyModel, iterations: int = 5,
          step: float = 0.5) -> np.ndarray:
    """Tangential Laplacian relaxation, each step projected back onto the surface."""
    n = len(v)
    e, _ = mesh_edges(f)
    adj = sp.coo_matrix((np.ones(2 * len(e)), (np.r_[e[:, 0], e[:, 1]],
                                               np.r_[e[:, 1], e[:, 0]])), shape=(n, n)).tocsr()
    deg = np.asarray(adj.sum(axis=1)).ravel()
    v = v.copy()
    for _ in range(iterations):
        normals = igl.per_vertex_normals(v, f)
        delta = adj @ v / deg[:, None] - v
        delta -= np.sum(delta * normals, axis=1, keepdims=True) * normals
        v = project(v + step * delta, model, steps=1)
    return project(v, model, steps=2)


def _corner_angles(v: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Angles (radians) at the three corners of triangles ``tri`` (k, 3)."""
    p = v[tri]
    out = np.empty(tri.shape)
    for i in range(3):
        a = p[:, (i + 1) % 3] - p[:, i]
        b = p[:, (i + 2) % 3] - p[:, i]
        cos = np.sum(a * b, axis=1) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1))
        out[:, i] = np.arccos(np.clip(cos, -1.0, 1.0))
    return out


def flip_slivers(v: np.ndarray, f: np.ndarray, min_angle_deg: float = 20.0,
                 passes: int = 4) -> np.ndarray:
    """Flip the longest edge of triangles with an angle below ``min_angle_deg``.

    A flip is kept only if it raises the smaller minimum angle of the two triangles,
    keeps both normals within 60 degrees of the old ones (no fold on the curved
    surface), creates no duplicate edge and leaves every vertex with valence >= 3, so
    the mesh stays a closed 2-manifold with the same vertices.
    """
    f = f.copy()
    limit = np.deg2rad(min_angle_deg)
    for _ in range(passes):
        ang = _corner_angles(v, f)
        bad = np.flatnonzero(ang.min(axis=1) < limit)
        if len(bad) == 0:
            break
        edge_faces: dict[tuple[int, int], int] = {}
        for fi, (a, b, c) in enumerate(f.tolist()):
            edge_faces[(a, b)] = fi
            edge_faces[(b, c)] = fi
            edge_faces[(c, a)] = fi
        valence = np.bincount(mesh_edges(f)[0].ravel(), minlength=len(v))
        touched = np.zeros(len(f), bool)
        flipped = False
        for fi in bad[np.argsort(ang[bad].min(axis=1))]:
            if touched[fi]:
                continue
            k = int(np.argmax(ang[fi]))  # the longest edge is opposite the largest angle
            c = int(f[fi, k])
            a, b = int(f[fi, (k + 1) % 3]), int(f[fi, (k + 2) % 3])
            fj = edge_faces.get((b, a))
            if fj is None or touched[fj] or valence[a] <= 3 or valence[b] <= 3:
                continue
            d = int(next(x for x in f[fj] if x != a and x != b))
            if c == d or (c, d) in edge_faces or (d, c) in edge_faces:
                continue
            new = np.array([[a, d, c], [d, b, c]])
            old = f[[fi, fj]]
            if _corner_angles(v, new).min() <= _corner_angles(v, old).min():
                continue
            n_old = _unit_normals(v, old)
            n_new = _unit_normals(v, new)
            if np.min(n_new @ n_old.T) < 0.5:
                continue
            f[fi], f[fj] = new
            touched[[fi, fj]] = True
            valence[[a, b]] -= 1
            valence[[c, d]] += 1
            for tri_index, (x, y, z) in ((fi, new[0]), (fj, new[1])):
                edge_faces[(x, y)] = tri_index
                edge_faces[(y, z)] = tri_index
                edge_faces[(z, x)] = tri_index
            edge_faces.pop((a, b), None)
            edge_faces.pop((b, a), None)
            flipped = True
        if not flipped:
            break
    return f


def _unit_normals(v: np.ndarray, tri: np.ndarray) -> np.ndarray:
    n = np.cross(v[tri[:, 1]] - v[tri[:, 0]], v[tri[:, 2]] - v[tri[:, 0]])
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)


def project(v: np.ndarray, model: BodyModel, steps: int = 3) -> np.ndarray:
    """Newton steps ``x -= f grad f / |grad f|^2`` onto the zero level set."""
    for _ in range(steps):
        val, g = model.value_and_gradient(v)
        g2 = np.maximum(np.sum(g * g, axis=1), 1e-12)
        v = v - (val / g2)[:, None] * g
    return v


def mesh_body(model: BodyModel, n_vertices: int, h: float, offset: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray]:
    """Closed genus-0 mesh of the model's zero set with exactly ``n_vertices`` vertices.

    Raises
    ------
    ValueError
        If the implicit surface is not one closed genus-0 surface at this resolution
        (limbs touching, or a part too thin for the grid).
    """
    v, f = marching_cubes_mesh(model, h, offset)
    v, f = _clean(v, f)
    topo = topology_summary(v, f)
    if topo != {**topo, "euler": 2, "components": 1, "edge_manifold": True}:
        raise ValueError(
            "the body's implicit surface is not one closed genus-0 surface "
            f"(Euler characteristic {topo['euler']}, {topo['components']} component(s), "
            f"edge-manifold {topo['edge_manifold']}): limbs probably touch each other or "
            "the torso; change the proportions (e.g. larger hip_width, smaller girth)"
        )
    if len(v) < n_vertices:
        raise ValueError(
            f"n_vertices={n_vertices} exceeds the marching-cubes resolution ({len(v)} vertices)"
        )
    target_faces = 2 * n_vertices - 4  # closed genus 0: F = 2V - 4
    ok = False
    u, g = v, f
    if len(f) > target_faces:
        ok, u, g, _, _ = _decimate(v, f, target_faces)
    if not ok or len(u) != n_vertices:
        raise ValueError(
            f"decimation to {n_vertices} vertices failed (got {len(u)}); try another "
            "n_vertices or random_state"
        )
    u = relax(u, g, model)
    g = flip_slivers(u, g)
    u = relax(u, g, model, iterations=2)
    return u, g


def _decimate(v, f, max_faces):
    u, g, j, i = igl.decimate(np.asfortranarray(v), np.asfortranarray(f.astype(np.int32)),
                              int(max_faces), False)
    u, g = _clean(np.asarray(u), np.asarray(g, dtype=np.int64))
    return True, u, g, j, i
