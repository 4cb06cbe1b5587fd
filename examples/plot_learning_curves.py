"""
Learning curves of the pose mapping: the paper's evaluation (sec. 7, figures 7, 8, 9)
=====================================================================================

The paper evaluates the pose mapping on fully annotated correspondences: every frame of
every training motion pair is paired with its true counterpart, the frame pairs are split
at random 70% / 30% (fixed seed) into training and cross-validation rows, and the vertex
RMSE of the decoded target meshes is plotted against the fraction of the training rows
used, for training and cross-validation, in both directions:

- figure 7: the affine key-pose mapping (Baran et al. 2009) and GPs with the linear
  (``DotProduct``), squared exponential (``RBF``) and arcsine (the paper's) kernels;
- figure 8: the GPs again, their training subsets *seeded* with the keypose rows (the
  keypose rows first, then random dense rows); and the arcsine GP trained on the labels
  a user without annotations has -- the same rows labelled by ``DTWDensifier`` from the
  keyposes -- and on the clicked keyposes alone;
- figure 9: body parts (5 x 20 coefficients) vs the whole body (100 coefficients), arcsine
  GP. Both encoders keep the parts in the body frame (``part_alignment="none"``) so that
  the decoded meshes, hence the errors, are the same quantity; figures 7-8 use the paper's
  per-part rigid alignment, whose decoded mesh holds each part in its reference placement.

The source -> target rows are the source frames (25 fps), each with its true target frame
(``MotionPair.correspondence``); the target -> source rows are the target frames (50 fps),
each with its true source frame. The encoders (rigid displacement + ``BodyPartPCA``) are
fitted per subject on all frames of the training motions, as ``MotionTransfer`` does; the
scorer (:func:`sklmotion.metrics.vertex_rmse_scorer`) decodes both the prediction and the
true features with the output subject's encoder, so the errors are mesh errors in metres,
without the PCA truncation error. The GPs use the paper's noise variance (``--alpha``,
default 0.1, on normalised targets).

Measured (seed 0, 349 source->target / 803 target->source rows, CV RMSE at the full
training set, millimetres; ``--alpha 0.1`` / ``--alpha 0.01``):

- fig. 7, source->target: affine 2.33 / 2.33, linear 2.45 / 2.30, squared exponential
  2.27 / 1.86, arcsine 2.45 / 1.85. target->source: affine 2.51 / 2.51, linear 2.56 / 2.49,
  squared exponential 2.30 / 2.24, arcsine 2.36 / 2.24. At the paper's 0.1 every GP
  over-smooths (training error = CV error) and the squared exponential kernel is best in
  both directions (source->target just ahead of the affine mapping); at 0.01 the arcsine
  and squared exponential kernels are best and tie, both below the affine and linear
  models. The arcsine kernel does not have the lowest error everywhere, as it has in the
  paper.
- fig. 8: seeding with the keyposes lowers the CV error of small training sets (arcsine,
  alpha 0.1: 4.2 vs 5.4 at 24 rows source->target, 3.9 vs 6.8 at 28 rows
  target->source); DTW labels cost accuracy (arcsine, full set: ground truth 2.45, DTW 3.72,
  the 25 keyposes alone 4.81 source->target; 2.36, 2.92, 4.44 target->source).
- fig. 9 (body-frame meshes, so limb placement errors count: larger numbers): whole body
  11.7 vs parts 14.5 source->target, 13.0 vs 14.1 target->source at 0.1; 7.1 vs 8.1 and
  12.3 vs 12.0 at 0.01. Parts do not beat the whole body here, unlike the paper.

Run ``python examples/plot_learning_curves.py --output learning_curves.png``
(``--quick`` for small subjects, three motions and three fractions: well under a minute).
"""

import argparse
import sys
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.ticker import FuncFormatter
from sklearn.base import clone
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, DotProduct
from sklearn.model_selection import learning_curve

from sklmotion.datasets.body import make_subject
from sklmotion.datasets.transfer import make_transfer_dataset
from sklmotion.evaluation import (
    DIRECTIONS,
    dtw_pairs,
    encode_subject,
    ground_truth_pairs,
    train_cv_split,
)
from sklmotion.metrics import vertex_rmse_scorer
from sklmotion.plotting import save_figure
from sklmotion.regression import AffineMappingRegressor, MotionTransferRegressor

FULL_FRACTIONS = (0.05, 0.1, 0.2, 0.35, 0.5, 0.75, 1.0)
QUICK_FRACTIONS = (0.3, 0.6, 1.0)
GP_MODELS = ("linear", "squared exponential", "arcsine")
COLORS = {"affine": "grey", "linear": "C0", "squared exponential": "C1", "arcsine": "C3"}


def make_models(params: dict, alpha: float) -> dict:
    """The four pose mapping models of the paper's fig. 7, sharing the fitted encoders."""
    return {
        "affine": AffineMappingRegressor(**params),
        "linear": MotionTransferRegressor(DotProduct(1.0), alpha=alpha, **params),
        "squared exponential": MotionTransferRegressor(
            ConstantKernel(1.0, (1e-5, 1e5)) * RBF(1.0), alpha=alpha, **params),
        "arcsine": MotionTransferRegressor(alpha=alpha, **params),
    }


def curve(model, X, Y, train, cv, fractions):
    """(training sizes, training RMSE, CV RMSE) on nested prefixes of ``train``."""
    sizes, train_scores, cv_scores = learning_curve(
        model, X, Y, train_sizes=fractions, cv=[(train, cv)], scoring=vertex_rmse_scorer,
        shuffle=False, error_score="raise")
    return sizes, -train_scores[:, 0], -cv_scores[:, 0]


def build_dataset(quick: bool):
    if quick:
        source = make_subject(900, {"height": 1.65, "girth": 1.15}, name="source",
                              random_state=1)
        target = make_subject(1400, {"height": 1.85, "girth": 0.9}, name="target",
                              random_state=2)
        return make_transfer_dataset(0, subjects=(source, target),
                                     train_kinds=("walk", "jog", "jump"), test_kinds=())
    return make_transfer_dataset(random_state=0, test_kinds=())


def encode(dataset, segmentation: bool, n_components: int, part_alignment: str):
    subjects = []
    for subject, seqs in ((dataset.source, [p.source for p in dataset.train]),
                          (dataset.target, [p.target for p in dataset.train])):
        subjects.append(encode_subject(seqs, subject.segmentation if segmentation else None,
                                       n_components, part_alignment=part_alignment))
    return subjects


def run(quick: bool = False, alpha: float = 0.1, fractions=None, seed: int = 0):
    """All curves; returns (results, table rows). results[figure][direction][name]."""
    fractions = tuple(fractions or (QUICK_FRACTIONS if quick else FULL_FRACTIONS))
    start = time.perf_counter()
    dataset = build_dataset(quick)
    pairs = dataset.train
    paper = encode(dataset, True, 20, "rigid")
    n_parts = len(dataset.source.segmentation.names)
    body_frame_parts = encode(dataset, True, 20, "none")
    whole_body = encode(dataset, False, 20 * n_parts, "none")
    print(f"dataset and encoders: {time.perf_counter() - start:.1f} s "
          f"({n_parts} parts; whole body {20 * n_parts} components)")

    results = {"fig7": {}, "fig8": {}, "fig8_labels": {}, "fig9": {}}
    for direction in DIRECTIONS:
        gt = ground_truth_pairs(pairs, *paper, direction)
        train, cv = train_cv_split(len(gt), 0.3, seed_rows=gt.is_keypose, random_state=seed)
        seeded, cv_seeded = train_cv_split(len(gt), 0.3, seed_rows=gt.is_keypose,
                                           seeds_first=True, random_state=seed)
        assert np.array_equal(cv, cv_seeded)  # one cross-validation set for every curve
        n_keys = int(gt.is_keypose.sum())
        print(f"{direction}: {gt!r}; {len(train)} training / {len(cv)} CV rows")
        models = make_models(gt.regressor_params(), alpha)

        t0 = time.perf_counter()
        results["fig7"][direction] = {
            name: curve(model, gt.X, gt.Y, train, cv, fractions)
            for name, model in models.items()}
        results["fig8"][direction] = {
            name: curve(models[name], gt.X, gt.Y, seeded, cv, fractions) for name in GP_MODELS}
        print(f"  figures 7-8 (ground truth): {time.perf_counter() - t0:.1f} s")

        # Same rows, labels from DTW on the keyposes: stack both label sets, train on the
        # DTW copy of the training rows, score on the ground-truth CV rows.
        t0 = time.perf_counter()
        dtw = dtw_pairs(pairs, *paper, direction)
        assert np.array_equal(dtw.X, gt.X) and np.array_equal(dtw.is_keypose, gt.is_keypose)
        label_error = np.abs(dtw.output_frame - gt.output_frame)
        X2, Y2 = np.vstack([gt.X, dtw.X]), np.vstack([gt.Y, dtw.Y])
        arcsine = models["arcsine"]
        keys_only = clone(arcsine).fit(dtw.X[seeded[:n_keys]], dtw.Y[seeded[:n_keys]])
        results["fig8_labels"][direction] = {
            "ground truth": curve(arcsine, gt.X, gt.Y, seeded, cv, fractions),
            "DTW from keyposes": curve(arcsine, X2, Y2, len(gt) + seeded, cv, fractions),
            "keyposes only": (np.array([n_keys]),
                              np.array([-vertex_rmse_scorer(keys_only, dtw.X[seeded[:n_keys]],
                                                            dtw.Y[seeded[:n_keys]])]),
                              np.array([-vertex_rmse_scorer(keys_only, gt.X[cv], gt.Y[cv])])),
        }
        print(f"  figure 8 (DTW labels, mean |frame error| {label_error.mean():.2f}, "
              f"max {label_error.max()}): {time.perf_counter() - t0:.1f} s")

        t0 = time.perf_counter()
        fig9 = {}
        for label, encoders in (("5 parts x 20", body_frame_parts),
                                (f"whole body x {20 * n_parts}", whole_body)):
            rows = ground_truth_pairs(pairs, *encoders, direction)
            model = MotionTransferRegressor(alpha=alpha, **rows.regressor_params())
            fig9[label] = curve(model, rows.X, rows.Y, train, cv, fractions)
        results["fig9"][direction] = fig9
        print(f"  figure 9: {time.perf_counter() - t0:.1f} s")
    print(f"total {time.perf_counter() - start:.1f} s")
    return results


TITLES = {
    "fig7": "Fig. 7: models (solid CV, dashed training)",
    "fig8": "Fig. 8: seeded with keyposes (solid) vs not (dotted), CV",
    "fig8_labels": "Fig. 8: arcsine GP, labels (solid CV, dashed training)",
    "fig9": "Fig. 9: parts vs whole body, arcsine GP",
}


def plot(results):
    plt.switch_backend("Agg")  # headless: the figure is only written to a file
    fig, axes = plt.subplots(4, 2, figsize=(11, 15), sharex="col")
    for col, direction in enumerate(DIRECTIONS):
        for row, key in enumerate(TITLES):
            ax = axes[row, col]
            for i, (name, (sizes, train, cv)) in enumerate(results[key][direction].items()):
                color = COLORS.get(name, f"C{i}")
                marker = "*" if len(sizes) == 1 else "o"
                ax.plot(sizes, cv * 1e3, "-", marker=marker, ms=5 if marker == "o" else 12,
                        color=color, label=name)
                if key == "fig8":
                    _, _, cv_plain = results["fig7"][direction][name]
                    ax.plot(sizes, cv_plain * 1e3, ":", color=color)
                else:
                    ax.plot(sizes, train * 1e3, "--", marker=marker, ms=3, color=color)
            ax.set_title(f"{direction}: {TITLES[key]}", fontsize=9)
            ax.set_ylabel("vertex RMSE (mm)")
            ax.set_yscale("log")
            plain = FuncFormatter(lambda value, _: f"{value:g}")
            ax.yaxis.set_major_formatter(plain)
            ax.yaxis.set_minor_formatter(plain)
            ax.tick_params(axis="y", which="minor", labelsize=7)
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=7)
        axes[-1, col].set_xlabel("training rows")
    fig.tight_layout()
    return fig


def print_table(results):
    print(f"\n{'figure':<12}{'direction':<16}{'model / setting':<24}{'n_train':>8}"
          f"{'train RMSE':>12}{'CV RMSE':>12}   (metres)")
    for key, per_direction in results.items():
        for direction, curves in per_direction.items():
            for name, (sizes, train, cv) in curves.items():
                for n, a, b in zip(sizes, train, cv, strict=True):
                    print(f"{key:<12}{direction:<16}{name:<24}{n:>8d}{a:>12.3e}{b:>12.3e}")


def main(argv=None):
    parser = argparse.ArgumentParser(
        description="Learning curves of the pose mapping (the paper's evaluation).")
    parser.add_argument("--output", default="learning_curves.png", help="PNG file to write")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing file")
    parser.add_argument("--quick", action="store_true",
                        help="small subjects, three motions, three fractions")
    parser.add_argument("--alpha", type=float, default=0.1,
                        help="GP noise variance on normalised targets (paper: 0.1)")
    parser.add_argument("--fractions", type=float, nargs="+",
                        help="training fractions (default: 7, or 3 with --quick)")
    args = parser.parse_args(argv)
    output = Path(args.output)
    if output.exists() and not args.overwrite:  # checked before the slow part
        raise SystemExit(f"{output} exists; pass --overwrite to replace it")
    results = run(quick=args.quick, alpha=args.alpha, fractions=args.fractions)
    print_table(results)
    save_figure(plot(results), output, overwrite=args.overwrite, dpi=90)
    print(f"wrote {output}")
    return results


if __name__ == "__main__":
    main(sys.argv[1:])
