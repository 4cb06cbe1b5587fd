"""
Searching the whole transfer over held-out motions
==================================================

:class:`~sklmotion.transfer.MotionTransfer` follows scikit-learn's model-selection
convention with one *motion pair* per sample: ``X`` is a list of pairs (here the
:class:`~sklmotion.datasets.MotionPair` objects of a synthetic data set; a
``(source, target, keyposes, frame_map)`` tuple works too), ``fit(X)`` trains on the
pairs' keyposes and ``score(X)`` is minus the shape RMSE of the transferred motions
against the target frames their frame maps name. ``GridSearchCV`` can then choose
settings of the whole chain -- encoders, densification, regression, reconstruction --
by how well it transfers motions it was not trained on.

The folds are ``GroupKFold`` over the motion kinds: the data set holds two takes of
the walk, and both stay on the same side of every split, so the held-out motion is
always one the model has not seen in any take. The segmentations are data, not
settings: they pass through the search as fit parameters.

Small subjects (900 and 1400 vertices) and four motion kinds keep this example fast
(about a minute of CPU). Measured (seed 0, 4 / 8 components): regressing the limb
placements, about the joints (28.4 / 27.7 mm) or as 6-number blocks (25.8 / 25.2 mm),
beats re-attaching them on the bands (41.4 / 41.6 mm) on held-out kinds of these small
meshes; the PCA size barely matters.
"""

import time
import warnings

import matplotlib.pyplot as plt
from sklearn.exceptions import ConvergenceWarning
from sklearn.model_selection import GridSearchCV, GroupKFold

from sklmotion.datasets.body import make_subject
from sklmotion.datasets.transfer import make_transfer_dataset
from sklmotion.reconstruct.correction import DegenerateTriangleWarning
from sklmotion.transfer import MotionTransfer

start = time.perf_counter()
# Hyperparameters at a bound and the correction's flipped-triangle fallback are reported
# per block, part and fold; expected with models trained on three motions.
warnings.filterwarnings("ignore", category=ConvergenceWarning)
warnings.filterwarnings("ignore", category=DegenerateTriangleWarning)

source = make_subject(900, {"height": 1.65, "girth": 1.15}, name="source", random_state=1)
target = make_subject(1400, {"height": 1.85, "girth": 0.9}, name="target", random_state=2)
data = make_transfer_dataset(0, subjects=(source, target),
                             train_kinds=("walk", "jog", "jump", "bend_pick_up"),
                             test_kinds=("walk",))
pairs = data.train + data.test
kinds = [p.kind for p in pairs]
print("motion pairs:", ", ".join(f"{p.kind} ({p.source.n_frames} frames)" for p in pairs))

# %%
# The search: the PCA size per body part and how the limbs are placed on the torso
# (re-attached on their overlap bands, regressed as their own 6-number blocks, or
# regressed about their joints as corrections of the source limb's rotation).
grid = {"n_components": [4, 8], "child_placement": [False, True, "joint"]}
search = GridSearchCV(MotionTransfer(random_state=0), grid, cv=GroupKFold(n_splits=4))
search.fit(pairs, groups=kinds, source_segmentation=data.source.segmentation,
           target_segmentation=data.target.segmentation)

results = search.cv_results_
for params, mean, std in zip(results["params"], results["mean_test_score"],
                             results["std_test_score"], strict=True):
    print(f"{params}: held-out shape RMSE {-mean * 1e3:.1f} +- {std * 1e3:.1f} mm")
print("best:", search.best_params_, f"({-search.best_score_ * 1e3:.1f} mm)")

# %%
# The refitted best model (trained on every pair) transfers a new motion like any
# other fitted MotionTransfer.
walk = data.test[0]
out = search.best_estimator_.transfer(walk.source)
print(f"transferred {walk.kind}: {out.n_frames} frames of the {out.n_vertices}-vertex target")

names = {False: "bands", True: "regressed", "joint": "joint"}
labels = [f"k={p['n_components']}\n{names[p['child_placement']]}" for p in results["params"]]
fig, ax = plt.subplots(figsize=(5, 3))
ax.bar(range(len(labels)), -results["mean_test_score"] * 1e3,
       yerr=results["std_test_score"] * 1e3, color="C0")
ax.set_xticks(range(len(labels)), labels, fontsize=8)
ax.set_ylabel("held-out shape RMSE (mm)")
ax.set_title("MotionTransfer, leave-one-motion-kind-out")
fig.tight_layout()
print(f"total {time.perf_counter() - start:.0f} s")
plt.show()
