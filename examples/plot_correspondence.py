"""
Dense temporal correspondence from five keyposes
================================================

The paper's Figure 3 on the synthetic benchmark: the source subject walks at 25 fps, the
target subject walks in its own style at 50 fps. From the five keyposes a user clicked
(slightly off), per body part a Bayesian linear map predicts the target pose of every source
frame; the association cost matrix is the negative log probability of every target frame
under those predictions, summed over the parts. The least-cost path through it that passes
through the keyposes with at most three consecutive horizontal or vertical steps gives the
dense correspondence, compared here with the ground truth (the target frame at the same
motion phase) and with linear interpolation between the keyposes.

Run ``python examples/plot_correspondence.py --output correspondence.png``.
"""

import argparse
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from sklmotion.datasets.transfer import make_transfer_dataset
from sklmotion.densify import DTWDensifier
from sklmotion.parts import BodyPartPCA
from sklmotion.plotting import plot_correspondence, save_figure
from sklmotion.rigid import RigidDisplacementEncoder

parser = argparse.ArgumentParser(description="Plot the densified correspondence of a walk.")
parser.add_argument("--output", default="plot_correspondence.png", help="PNG file to write")
parser.add_argument("--overwrite", action="store_true", help="replace an existing file")
args, _ = parser.parse_known_args()
output = Path(args.output)
if output.exists() and not args.overwrite:  # checked before the slow part
    raise SystemExit(f"{output} exists; pass --overwrite to replace it")

# %%
# The synthetic walk pair, encoded like the pipeline does: rigid displacement + aligned
# vertices, then 20 PCA coefficients per body part.
ds = make_transfer_dataset(random_state=0, train_kinds=("walk",), test_kinds=())
pair = ds.train[0]
print(pair)


def encode(sequence, subject):
    Z = RigidDisplacementEncoder().fit_transform(sequence.to_X())
    pca = BodyPartPCA(subject.segmentation, n_components=20).fit(Z)
    return pca.transform(Z), pca.blocks_


source_features, source_blocks = encode(pair.source, ds.source)
target_features, target_blocks = encode(pair.target, ds.target)

# %%
# Densify: association cost, constrained DTW, one target frame per source frame.
densifier = DTWDensifier(source_blocks=source_blocks, target_blocks=target_blocks)
dense = densifier.fit_densify([(source_features, target_features, pair.keyposes)])
rows, targets = dense.mapping(0)
truth = pair.correspondence
K = pair.keyposes
interpolated = np.interp(rows, K[:, 0], K[:, 1])
err, err_lin = np.abs(targets - truth[rows]), np.abs(interpolated - truth[rows])
print(f"frame error (target frames at {pair.target.fps:g} fps): densified median "
      f"{np.median(err):.1f}, p90 {np.percentile(err, 90):.1f}; keypose interpolation median "
      f"{np.median(err_lin):.1f}, p90 {np.percentile(err_lin, 90):.1f}")

# %%
# The cost matrix (log scale) with the path, the keyposes and the ground truth.
fig, ax = plt.subplots(figsize=(7, 4.2), layout="constrained")
plot_correspondence(densifier.cost_matrices_[0], densifier.paths_[0], keyposes=K,
                    truth=truth, ax=ax,
                    title=f"walk: {pair.source.fps:g} fps source vs {pair.target.fps:g} fps "
                          f"target, median error {np.median(err):.0f} frame(s)")

save_figure(fig, output, overwrite=args.overwrite, dpi=120)
print(f"wrote {output}")
