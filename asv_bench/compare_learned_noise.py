"""Learned vs fixed GP noise on clean pairs, against a ridge and GPy's GP, same run.

Clean data: the ground-truth frame pairs of the synthetic benchmark
(``sklmotion.evaluation.ground_truth_pairs`` on ``make_transfer_dataset(0)``), i.e. no
correspondence error at all. Phase split: per training motion, the frames nearest to
``--per-motion`` evenly spaced phases train (a few dozen pairs in all), every other frame
of the motions is held out. Score: vertex RMSE of the decoded target meshes (aligned
frame, ``vertex_rmse_scorer``), both directions.

Models: ``MotionTransferRegressor`` with the noise fixed (0.1, 0.01) or learned
(``alpha="learn"`` at several lower bounds); a whole-body ridge on the same normalised
features with its penalty chosen by leave-one-out (``RidgeCV``); GPy's MLP GP per block
with its noise learned, on the same blocks and normalisation (bias fixed at 1e-10).

Run: ``OMP_NUM_THREADS=1 python asv_bench/compare_learned_noise.py``.
"""

from __future__ import annotations

import argparse
import warnings

import numpy as np
from sklearn.exceptions import ConvergenceWarning
from sklearn.frozen import FrozenEstimator
from sklearn.linear_model import RidgeCV

from sklmotion.datasets.transfer import make_transfer_dataset
from sklmotion.evaluation import DIRECTIONS, encode_subject, ground_truth_pairs
from sklmotion.metrics import vertex_rmse, vertex_rmse_scorer
from sklmotion.regression import MotionTransferRegressor

CONFIGS = {
    "GP alpha=0.1": {"alpha": 0.1},
    "GP alpha=0.01": {"alpha": 0.01},
    "GP learn, floor 1e-5": {"noise_bounds": (1e-5, 10.0)},
    "GP learn, floor 1e-3 (default)": {},
    "GP learn, floor 1e-2": {"noise_bounds": (1e-2, 10.0)},
}


def phase_split(groups: np.ndarray, per_motion: int):
    """Training rows nearest to evenly spaced phases of each motion; the rest held out."""
    train = []
    for g in np.unique(groups):
        rows = np.flatnonzero(groups == g)
        phase = np.linspace(0, 1, len(rows), endpoint=False)
        wanted = (np.arange(per_motion) + 0.5) / per_motion
        train += rows[np.abs(phase[:, None] - wanted[None]).argmin(axis=0)].tolist()
    train = np.unique(train)
    return train, np.setdiff1d(np.arange(len(groups)), train)


def ridge_predict(X_tr, Y_tr, X_te):
    xm, ym = X_tr.mean(axis=0), Y_tr.mean(axis=0)
    xs, ys = np.sqrt(np.mean((X_tr - xm) ** 2)), np.sqrt(np.mean((Y_tr - ym) ** 2))
    ridge = RidgeCV(alphas=np.logspace(-8, 2, 21)).fit((X_tr - xm) / xs, (Y_tr - ym) / ys)
    return ridge.predict((X_te - xm) / xs) * ys + ym


def gpy_predict(model: MotionTransferRegressor, X_tr, Y_tr, X_te):
    import GPy

    out = np.empty((len(X_te), model.n_targets_))
    for b in range(len(model.block_names_)):
        Xb = model._input_block(X_tr, b)
        Yb = (Y_tr[:, model.target_slices_[b]] - model.y_mean_[b]) / model.y_scale_[b]
        kern = GPy.kern.MLP(Xb.shape[1], variance=np.pi / 2, weight_variance=0.5,
                            bias_variance=1e-10)
        kern.bias_variance.fix()
        gp = GPy.models.GPRegression(Xb, Yb, kernel=kern, noise_var=0.1)
        gp.optimize("lbfgsb")
        mean, _ = gp.predict(model._input_block(X_te, b))
        out[:, model.target_slices_[b]] = mean * model.y_scale_[b] + model.y_mean_[b]
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--per-motion", type=int, default=8)
    args = parser.parse_args(argv)
    warnings.filterwarnings("ignore", category=ConvergenceWarning)
    data = make_transfer_dataset(0, test_kinds=())
    source = encode_subject([p.source for p in data.train], data.source.segmentation)
    target = encode_subject([p.target for p in data.train], data.target.segmentation)
    for direction in DIRECTIONS:
        pairs = ground_truth_pairs(data.train, source, target, direction=direction)
        X, Y = pairs.X, pairs.Y
        tr, te = phase_split(pairs.groups, args.per_motion)
        params = {"source_blocks": FrozenEstimator(pairs.input_encoder),
                  "target_encoder": FrozenEstimator(pairs.output_encoder), "random_state": 0}
        rmse, noise = {}, {}
        for name, config in CONFIGS.items():
            model = MotionTransferRegressor(**params, **config).fit(X[tr], Y[tr])
            rmse[name] = -vertex_rmse_scorer(model, X[te], Y[te])
            noise[name] = model.noise_variance_
        default = MotionTransferRegressor(**params).fit(X[tr], Y[tr])
        truth = default.decode_vertices(Y[te])
        rmse["ridge (RidgeCV)"] = vertex_rmse(
            truth, default.decode_vertices(ridge_predict(X[tr], Y[tr], X[te])))
        rmse["GPy MLP GP, learned noise"] = vertex_rmse(
            truth, default.decode_vertices(gpy_predict(default, X[tr], Y[tr], X[te])))
        print(f"{direction}: {len(tr)} training / {len(te)} held-out clean pairs")
        print(f"  {'model':<32} {'RMSE mm':>8} {'/ ridge':>8} {'/ GPy':>7}  noise per block")
        for name, value in rmse.items():
            blocks = np.round(noise[name], 4).tolist() if name in noise else ""
            print(f"  {name:<32} {value * 1e3:>8.3f} {value / rmse['ridge (RidgeCV)']:>8.3f} "
                  f"{value / rmse['GPy MLP GP, learned noise']:>7.3f}  {blocks}")


if __name__ == "__main__":
    main()
