"""
Choosing the pose-mapping kernel with GridSearchCV
==================================================

The paper maps source body-part coefficients to target coefficients with one Gaussian
process per part and compares four models (its fig. 7): the affine key-pose mapping of
Baran et al. (2009), and GPs with a linear, a squared exponential and the arcsine
("neural network") kernel. Here ``GridSearchCV`` makes that choice on the synthetic
benchmark, scoring every candidate by the vertex RMSE of the decoded target meshes
(:func:`sklmotion.metrics.vertex_rmse_scorer`).

The folds leave one *motion* out (``GroupKFold`` over walk, jog, jump, long jump, bend and
pick up): every fold predicts a motion the model has not seen, which is what transfer is
for and where the kernels differ. The fitted encoders are wrapped in
:class:`~sklearn.frozen.FrozenEstimator` so that ``clone`` keeps them fitted.

Measured (seed 0, 349 pairs): with the paper's noise variance 0.1 the search picks the
arcsine kernel (vertex RMSE 4.05 mm, linear 4.26, squared exponential 4.33, affine 4.46).
Letting it also choose the noise variance, the arcsine and squared exponential kernels at
0.01 tie (3.76 mm both, the search keeps the arcsine; linear at 0.01: 4.59): on this
synthetic data the arcsine kernel is best at the paper's setting and shares the lowest
error at 0.01.
"""

import time
import warnings

import matplotlib.pyplot as plt
import numpy as np
from sklearn.exceptions import ConvergenceWarning
from sklearn.frozen import FrozenEstimator
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, DotProduct
from sklearn.model_selection import GridSearchCV, GroupKFold, cross_val_score

from sklmotion.datasets.transfer import make_transfer_dataset
from sklmotion.evaluation import encode_subject, ground_truth_pairs
from sklmotion.kernels import ArcSine
from sklmotion.metrics import vertex_rmse_scorer
from sklmotion.regression import AffineMappingRegressor, MotionTransferRegressor

start = time.perf_counter()
# The linear kernel's bias sigma_0 runs to its lower bound on centred blocks (no bias is
# needed), and a few folds push a signal variance to a bound: the regressor warns about
# each, per block and fold. Expected here, so silenced for a readable output.
warnings.filterwarnings("ignore", category=ConvergenceWarning)

dataset = make_transfer_dataset(random_state=0, test_kinds=())
source = encode_subject([p.source for p in dataset.train], dataset.source.segmentation)
target = encode_subject([p.target for p in dataset.train], dataset.target.segmentation)

# Ground-truth dense pairs: every source frame with its annotated target frame.
pairs = ground_truth_pairs(dataset.train, source, target)
X, Y, motion = pairs.X, pairs.Y, pairs.groups
source_pca, target_pca = pairs.input_encoder, pairs.output_encoder
print(f"{len(X)} pairs, {X.shape[1]} source / {Y.shape[1]} target features, blocks "
      f"{list(target_pca.blocks_)} ({time.perf_counter() - start:.0f} s to build)")

kernels = {
    "linear": DotProduct(1.0),
    "squared exponential": ConstantKernel(1.0, (1e-5, 1e5)) * RBF(1.0),
    "arcsine": ConstantKernel(1.0, (1e-5, 1e5)) * ArcSine(1.0),
}
model = MotionTransferRegressor(alpha=0.1, source_blocks=FrozenEstimator(source_pca),
                                target_encoder=FrozenEstimator(target_pca))
cv = GroupKFold(n_splits=len(dataset.train))

# %%
# The paper's setting: the kernel is the only choice, noise variance fixed at 0.1 (on
# normalised targets; the regressor's default learns it instead).
search = GridSearchCV(model, {"kernel": list(kernels.values())},
                      scoring=vertex_rmse_scorer, cv=cv).fit(X, Y, groups=motion)
print("kernel only, alpha=0.1 -> best:", search.best_params_["kernel"],
      f"(CV vertex RMSE {-search.best_score_:.5f})")

# %%
# Letting the search also choose the noise variance.
search_alpha = GridSearchCV(model, {"kernel": list(kernels.values()), "alpha": [0.1, 0.01]},
                            scoring=vertex_rmse_scorer, cv=cv).fit(X, Y, groups=motion)
print("kernel and alpha -> best:", search_alpha.best_params_,
      f"(CV vertex RMSE {-search_alpha.best_score_:.5f})")

affine = AffineMappingRegressor(source_blocks=FrozenEstimator(source_pca),
                                target_encoder=FrozenEstimator(target_pca))
affine_rmse = -cross_val_score(affine, X, Y, groups=motion, cv=cv,
                               scoring=vertex_rmse_scorer).mean()

results = search_alpha.cv_results_
labels, values = ["affine"], [affine_rmse]
for alpha in (0.1, 0.01):
    for name, kernel in kernels.items():
        i = next(i for i, p in enumerate(results["params"])
                 if p["alpha"] == alpha and p["kernel"] is kernel)
        labels.append(f"{name}\nalpha={alpha}")
        values.append(-results["mean_test_score"][i])
for label, value in zip(labels, values, strict=True):
    print(f"{label.replace(chr(10), ', '):>34}: leave-one-motion-out vertex RMSE {value:.5f}")

fig, ax = plt.subplots(figsize=(8, 3.5))
ax.bar(range(len(values)), np.array(values) * 1e3,
       color=["grey"] + ["C0", "C1", "C2"] * 2)
ax.set_xticks(range(len(values)), labels, fontsize=7)
ax.set_ylabel("vertex RMSE (mm)")
ax.set_title("Pose mapping models, leave-one-motion-out cross-validation")
fig.tight_layout()
print(f"total {time.perf_counter() - start:.0f} s")
plt.show()
