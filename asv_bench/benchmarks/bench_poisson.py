"""asv benchmarks: the Poisson system of ``PoissonSolver``, SuperLU vs ``igl.min_quad_with_fixed``.

The same symmetric positive definite system (the cotangent Laplacian of an icosphere with
three Dirichlet vertices, taken from a fitted ``PoissonSolver``) factorised and solved by
the two back ends: ``scipy.sparse.linalg.splu`` (``MMD_AT_PLUS_A`` ordering, symmetric
mode, the solver's back end until December 2026) and libigl's
``min_quad_with_fixed_precompute`` / ``_solve`` (a sparse Cholesky factor). Sizes: 642,
2562 and 10242 vertices (the body parts of the synthetic subjects have 450 to 2900, a
whole 10k-vertex capture about 10000). ``time_factor`` is the one-off factorisation,
``time_solve`` one back substitution of ``n_columns`` right-hand sides (24 = a batch of 8
frames of the part correction); ``track_max_difference`` the largest difference between
the two solutions, relative to their size.
"""

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

BACKENDS = ["splu", "min_quad_with_fixed"]


def make_system(subdivisions: int):
    import trimesh

    from sklmotion.reconstruct.poisson import PoissonSolver

    mesh = trimesh.creation.icosphere(subdivisions)
    solver = PoissonSolver(np.asarray(mesh.vertices), np.asarray(mesh.faces),
                           fixed=[0, 5, 17])
    return solver.laplacian.tocsc(), solver.free, solver.fixed


def factor(backend, M, free, fixed):
    if backend == "splu":  # the factor and the free-fixed block (as PoissonSolver keeps it)
        return (splu(M[free][:, free].tocsc(), permc_spec="MMD_AT_PLUS_A",
                     diag_pivot_thresh=0.0, options={"SymmetricMode": True}),
                M[free][:, fixed].tocsr())
    import igl

    data = igl.min_quad_with_fixed_data()
    igl.min_quad_with_fixed_precompute(M, fixed, sp.csc_matrix((0, M.shape[0])), True, data)
    return data


def solve(backend, fac, M, free, fixed, b, known):
    if backend == "splu":
        X = np.empty_like(b)
        X[fixed] = known
        lu, M_fk = fac
        X[free] = lu.solve(b[free] - M_fk @ known)
        return X
    import igl

    return igl.min_quad_with_fixed_solve(fac, -b, known, np.zeros((0, b.shape[1])))


class PoissonBackendSuite:
    params = ([3, 4, 5], BACKENDS, [3, 24])
    param_names = ["subdivisions", "backend", "n_columns"]
    timeout = 600

    def setup(self, subdivisions, backend, n_columns):
        self.M, self.free, self.fixed = make_system(subdivisions)
        rng = np.random.default_rng(0)
        self.b = rng.normal(size=(self.M.shape[0], n_columns))
        self.known = rng.normal(size=(len(self.fixed), n_columns))
        self.fac = factor(backend, self.M, self.free, self.fixed)

    def time_factor(self, subdivisions, backend, n_columns):
        factor(backend, self.M, self.free, self.fixed)

    def time_solve(self, subdivisions, backend, n_columns):
        solve(backend, self.fac, self.M, self.free, self.fixed, self.b, self.known)

    def track_max_difference(self, subdivisions, backend, n_columns):
        other = BACKENDS[1 - BACKENDS.index(backend)]
        a = solve(backend, self.fac, self.M, self.free, self.fixed, self.b, self.known)
        b = solve(other, factor(other, self.M, self.free, self.fixed), self.M, self.free,
                  self.fixed, self.b, self.known)
        return float(np.abs(a - b).max() / np.abs(b).max())


if __name__ == "__main__":  # python asv_bench/benchmarks/bench_poisson.py: a quick table
    import timeit

    print("vertices  columns  factor splu / igl (ms)   solve splu / igl (ms)   rel. diff")
    for sub in PoissonBackendSuite.params[0]:
        for k in PoissonBackendSuite.params[2]:
            row = {}
            for be in BACKENDS:
                s = PoissonBackendSuite()
                s.setup(sub, be, k)
                tf = min(timeit.repeat(lambda s=s, a=(sub, be, k): s.time_factor(*a),
                                       number=1, repeat=3))
                ts = min(timeit.repeat(lambda s=s, a=(sub, be, k): s.time_solve(*a),
                                       number=1, repeat=5))
                row[be] = (tf, ts, s)
            diff = row["splu"][2].track_max_difference(sub, "splu", k)
            (fs, ss, _), (fi, si, _) = row["splu"], row["min_quad_with_fixed"]
            print(f"{row['splu'][2].M.shape[0]:8d}  {k:7d}  {1e3 * fs:9.1f} / {1e3 * fi:7.1f}"
                  f"        {1e3 * ss:8.2f} / {1e3 * si:7.2f}      {diff:.1e}")
