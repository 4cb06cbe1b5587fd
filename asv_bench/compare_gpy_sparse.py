"""Sparse GP mode of MotionTransferRegressor vs its exact GP and GPy's sparse GP, same run.

Two parts (choose with ``--part``):

``features``: the paper's block layout of ``benchmarks/bench_regression.py`` (a 6 -> 6
rigid block and 5 parts with 20 -> 20 PCA-like coefficients, random smooth maps of a
low-dimensional latent pose), ``n`` training pairs plus 2000 held-out pairs of the same
maps (the maps are drawn after the ``n`` latent poses, so they differ between sizes:
compare rows within one ``n``). For every ``n``: fit CPU time, with ``--memory`` peak
traced memory (numpy allocations, ``tracemalloc``, which slows the fits, so time and
memory come from separate runs), and held-out feature RMSE of
``MotionTransferRegressor(method="sparse")``; of ``method="exact"`` up to
``--exact-max``; and of GPy: one ``GPy.models.SparseGPRegression`` per block on the
same normalised block, with the same model (``GPy.kern.MLP`` without bias =
``ConstantKernel * ArcSine``, noise variance fixed at 0.1 as ours, the same number of
k-means inducing points, fixed), optimised by L-BFGS-B, up to ``--gpy-max``. Both
sides' times include the k-means initialisation.

``synthetic``: the synthetic transfer set (``sklmotion.datasets.make_transfer_dataset``):
ground-truth source -> target frame pairs of many takes of the training motions
(encoders fitted on the first dataset's five motions, as ``MotionTransfer`` would), ``n``
training pairs drawn from them and the pairs of two further datasets held out; vertex
RMSE (metres, decoded by the target encoder) of the exact and the sparse GP.

Run: ``OMP_NUM_THREADS=1 python asv_bench/compare_gpy_sparse.py 2000 5000 10000 30000``
(``--part synthetic 2000 5000`` for the second table).
"""

from __future__ import annotations

import argparse
import time
import tracemalloc

import numpy as np
from benchmarks.bench_regression import make_features
from sklearn.cluster import KMeans

from sklmotion.metrics import vertex_rmse
from sklmotion.regression import MotionTransferRegressor

N_TEST = 2000
ALPHA = 0.1  # fixed noise variance (normalised units) of every model, ours and GPy's


def timed_fit(model, X, Y, trace=False):
    """(fitted model, CPU seconds, peak traced MB or nan).

    CPU time of this process (``time.process_time``; one BLAS thread): on a shared
    machine wall-clock time mostly measures the other processes.
    """
    if trace:
        tracemalloc.start()
    start = time.process_time()
    model.fit(X, Y)
    elapsed = time.process_time() - start
    peak = tracemalloc.get_traced_memory()[1] / 2**20 if trace else float("nan")
    if trace:
        tracemalloc.stop()
    return model, elapsed, peak


def rmse(A, B) -> float:
    return float(np.sqrt(np.mean((A - B) ** 2)))


def fit_gpy(reference: MotionTransferRegressor, X, Y, X_test, n_inducing):
    """One GPy SparseGPRegression per block on our normalised blocks; time and prediction."""
    import GPy

    total, parts = 0.0, []
    for b in range(len(reference.block_names_)):
        src, tgt = reference.source_slices_[b], reference.target_slices_[b]
        xm, xs = reference.x_mean_[b], reference.x_scale_[b]
        ym, ys = reference.y_mean_[b], reference.y_scale_[b]
        Xb, Yb = (X[:, src] - xm) / xs, (Y[:, tgt] - ym) / ys
        start = time.process_time()
        Z = KMeans(n_clusters=n_inducing, n_init=1, random_state=0).fit(Xb).cluster_centers_
        kern = GPy.kern.MLP(Xb.shape[1], variance=np.pi / 2, weight_variance=0.5,
                            bias_variance=1e-10)
        kern.bias_variance.fix()
        gp = GPy.models.SparseGPRegression(Xb, Yb, kernel=kern, Z=Z)
        gp.Gaussian_noise.variance = reference.alpha
        gp.Gaussian_noise.variance.fix()
        gp.inducing_inputs.fix()
        gp.optimize("lbfgsb")
        total += time.process_time() - start
        parts.append(gp.predict((X_test[:, src] - xm) / xs)[0] * ys + ym)
    return total, np.hstack(parts)


def features_part(sizes, n_inducing, exact_max, gpy_max, memory):
    print(f"features: 6 blocks, {n_inducing} inducing points per block, RMSE on "
          f"{N_TEST} held-out pairs (feature units)")
    print("times: CPU seconds of the fit (one BLAS thread)")
    print(f"{'n':>6} | {'sparse s':>8} {'RMSE':>7} {'MB':>6} | {'exact s':>8} {'RMSE':>7} "
          f"{'MB':>6} | {'GPy s':>8} {'RMSE':>7} | {'GPy/ours':>8} {'exact/ours':>10}")
    for n in sizes:
        X, Y, blocks = make_features(n + N_TEST)
        X, X_test, Y, Y_test = X[:n], X[n:], Y[:n], Y[n:]
        params = {"source_blocks": blocks, "target_blocks": blocks, "alpha": ALPHA,
                  "random_state": 0}
        sparse, t_s, mb_s = timed_fit(
            MotionTransferRegressor(method="sparse", n_inducing=n_inducing, **params), X, Y,
            trace=memory)
        e_s = rmse(sparse.predict(X_test), Y_test)
        t_e = e_e = mb_e = float("nan")
        if n <= exact_max:
            exact, t_e, mb_e = timed_fit(MotionTransferRegressor(method="exact", **params), X, Y,
                                         trace=memory)
            e_e = rmse(exact.predict(X_test), Y_test)
        t_g = e_g = float("nan")
        if n <= gpy_max:
            t_g, pred = fit_gpy(sparse, X, Y, X_test, n_inducing)
            e_g = rmse(pred, Y_test)
        print(f"{n:>6} | {t_s:>8.1f} {e_s:>7.4f} {mb_s:>6.0f} | {t_e:>8.1f} {e_e:>7.4f} "
              f"{mb_e:>6.0f} | {t_g:>8.1f} {e_g:>7.4f} | {t_g / t_s:>8.2f} {t_e / t_s:>10.2f}",
              flush=True)


def synthetic_pairs(n_datasets: int):
    """Ground-truth source -> target pairs of n_datasets takes of the training motions."""
    from sklmotion.datasets import make_transfer_dataset
    from sklmotion.evaluation import EncodedSubject, encode_subject, ground_truth_pairs
    from sklmotion.sequence import stack_sequences

    first = make_transfer_dataset(0, test_kinds=())
    subjects = (first.source, first.target)
    source = encode_subject([p.source for p in first.train], first.source.segmentation)
    target = encode_subject([p.target for p in first.train], first.target.segmentation)
    rows = [ground_truth_pairs(first.train, source, target)]
    for seed in range(1, n_datasets):
        data = make_transfer_dataset(seed, subjects=subjects, test_kinds=())
        encoded = []
        for enc, seqs in ((source, [p.source for p in data.train]),
                          (target, [p.target for p in data.train])):
            X, lengths = stack_sequences(seqs)
            F = enc.parts.transform(enc.rigid.transform(X, sequence_lengths=lengths))
            encoded.append(EncodedSubject(enc.rigid, enc.parts,
                                          np.split(F, np.cumsum(lengths)[:-1])))
        rows.append(ground_truth_pairs(data.train, *encoded))
    return rows


def synthetic_part(sizes, n_inducing):
    per_dataset = 349
    n_train_sets = int(np.ceil(max(sizes) / per_dataset))
    rows = synthetic_pairs(n_train_sets + 2)
    X_all = np.vstack([r.X for r in rows[:-2]])
    Y_all = np.vstack([r.Y for r in rows[:-2]])
    X_test = np.vstack([r.X for r in rows[-2:]])
    Y_test = np.vstack([r.Y for r in rows[-2:]])
    params = {**rows[0].regressor_params(), "alpha": ALPHA}
    truth = None
    print(f"synthetic transfer set: {len(X_all)} pooled training pairs from {n_train_sets} "
          f"datasets, {len(X_test)} held-out pairs")
    print("times: CPU seconds of the fit (one BLAS thread)")
    print(f"{'n':>6} | {'exact s':>8} {'vertex RMSE mm':>14} | {'m':>4} {'sparse s':>8} "
          f"{'vertex RMSE mm':>14} | {'sparse/exact RMSE':>17} {'speed-up':>8}")
    rng = np.random.RandomState(0)
    for n in sizes:
        take = np.sort(rng.choice(len(X_all), size=min(n, len(X_all)), replace=False))
        X, Y = X_all[take], Y_all[take]
        exact = MotionTransferRegressor(method="exact", random_state=0, **params)
        exact, t_e, _ = timed_fit(exact, X, Y, trace=False)
        if truth is None:
            truth = exact.decode_vertices(Y_test)
        e_e = 1000 * vertex_rmse(truth, exact.predict_vertices(X_test))
        for m in n_inducing:
            sparse = MotionTransferRegressor(method="sparse", n_inducing=m, random_state=0,
                                             **params)
            sparse, t_s, _ = timed_fit(sparse, X, Y, trace=False)
            e_s = 1000 * vertex_rmse(truth, sparse.predict_vertices(X_test))
            print(f"{n:>6} | {t_e:>8.1f} {e_e:>14.3f} | {m:>4} {t_s:>8.1f} {e_s:>14.3f} | "
                  f"{e_s / e_e:>17.3f} {t_e / t_s:>8.1f}", flush=True)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sizes", type=int, nargs="*", default=[2000, 5000, 10000, 30000])
    parser.add_argument("--part", choices=["features", "synthetic"], default="features")
    parser.add_argument("--n-inducing", type=int, nargs="+", default=[300],
                        help="inducing points per block (several for the synthetic part)")
    parser.add_argument("--exact-max", type=int, default=5000)
    parser.add_argument("--gpy-max", type=int, default=30000)
    parser.add_argument("--memory", action="store_true",
                        help="trace numpy allocations (peak MB; slows the fits down)")
    args = parser.parse_args(argv)
    if args.part == "features":
        features_part(args.sizes, args.n_inducing[0], args.exact_max, args.gpy_max,
                      args.memory)
    else:
        synthetic_part(args.sizes, args.n_inducing)


if __name__ == "__main__":
    main()
