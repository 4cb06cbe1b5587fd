"""
How sure is a transfer? Expected deviations against the actual errors
=====================================================================

A Gaussian process knows how far each new pose is from what it was trained on: its
posterior standard deviation. :meth:`MotionTransfer.transfer
<sklmotion.MotionTransfer.transfer>` reports it in units to read, calibrated on the
training motions (each held out in turn, predicted from the others, the errors compared
with the deviation there):

- ``metadata["shape_std"]``: per part and frame, the expected RMS deviation of the part's
  vertices in its own frame;
- ``metadata["limb_angle_std"]``: per limb and frame, that of its rotation relative to
  the torso, in degrees;
- :func:`sklmotion.evaluation.vertex_deviation`: both spread over every vertex.

Here a model transfers a motion it never saw (a duck walk); its expected deviations are
set beside the actual errors (:func:`sklmotion.evaluation.error_budget` does the
comparison), and the two per-vertex maps are drawn side by side.

Run ``python examples/plot_uncertainty.py --output uncertainty.png`` (about 15 s).

Measured (seed 0): the maps agree on *where* (per-vertex correlation 0.92: the crouching
legs, the feet and the hands), but with three training motions the duck is far from all
of them and the expected deviations are about half the actual errors on the arms and the
limb rotations (torso and legs: 0.8-0.9 of them; RMS over the body 9.5 against 24.6 mm).
With the demo's five training motions the novel motions' actual errors are 0.97 times
the expected shape deviations and 1.26 times the expected angles (medians), and 0.93-1.62
on realistic captured pairs.
"""

# %%
# Data and model
# --------------
# Two small synthetic subjects of :mod:`sklmotion.datasets`, three training motions and
# one novel motion.

import argparse
import sys

import numpy as np

from sklmotion.datasets.body import make_subject
from sklmotion.datasets.transfer import make_transfer_dataset
from sklmotion.evaluation import error_budget, vertex_deviation
from sklmotion.plotting import render_frames
from sklmotion.procrustes import apply_rigid, rigid_align
from sklmotion.sequence import MeshSequence
from sklmotion.transfer import MotionTransfer


def build():
    source = make_subject(900, {"height": 1.65, "girth": 1.15}, name="source", random_state=1)
    target = make_subject(1400, {"height": 1.85, "girth": 0.9}, name="target", random_state=2)
    data = make_transfer_dataset(0, subjects=(source, target),
                                 train_kinds=("walk", "jog", "jump"), test_kinds=("duck",))
    model = MotionTransfer(n_components=10, random_state=0).fit(
        [p.source for p in data.train], [p.target for p in data.train],
        [p.keyposes for p in data.train],
        source_segmentation=data.source.segmentation,
        target_segmentation=data.target.segmentation)
    return data, model


# %%
# Expected against actual
# -----------------------
# ``std_calibration_`` holds the factor by which each block's errors on held-out training
# motions exceeded its posterior deviation; the reported deviations include it. The
# budget's ``deviations`` set the actual errors of the predicted shapes and limb rotations
# beside them.


def compare(data, model):
    pair = data.test[0]
    out = model.transfer(pair.source)
    budget = error_budget(model, pair.source, pair.target, pair.correspondence)
    print("calibration factors:", {k: round(v, 2) for k, v in model.std_calibration_.items()})
    for part, (actual, reported) in budget.deviations["shape"].items():
        print(f"  {part:<10} shape: actual {1000 * actual:5.1f} mm, expected "
              f"{1000 * reported:5.1f} mm")
    for limb, (actual, reported) in budget.deviations["angle"].items():
        print(f"  {limb:<10} rotation: actual {actual:4.1f} deg, expected {reported:4.1f} deg")
    return pair, out


# %%
# Where the transfer is likely wrong
# ----------------------------------
# The expected deviation of every vertex, against its actual error once the output's torso
# is aligned onto the truth's (the deviations are relative to the torso: where the body
# stands in the world is not part of them).


def maps(model, pair, out):
    expected = vertex_deviation(model, out)
    truth = pair.target.vertices[pair.correspondence]
    torso = model.target_parts_.segmentation_.parts["torso"]
    R, t = rigid_align(out.vertices[:, torso], truth[:, torso])
    actual = np.linalg.norm(apply_rigid(out.vertices, R, t) - truth, axis=2)
    corr = np.corrcoef(np.sqrt((actual ** 2).mean(0)), np.sqrt((expected ** 2).mean(0)))[0, 1]
    print(f"RMS expected {1000 * np.sqrt((expected ** 2).mean()):.1f} mm, actual "
          f"{1000 * np.sqrt((actual ** 2).mean()):.1f} mm; per-vertex correlation {corr:.2f}")
    return expected, actual


def plot(out, expected, actual, path=None):
    top = float(np.percentile(np.concatenate([expected.ravel(), actual.ravel()]), 99))
    copy = MeshSequence(out.vertices, out.faces, fps=out.fps)
    return render_frames([copy, copy], frames=5, values=[expected, actual],
                         value_range=(0.0, top), path=path, overwrite=True,
                         titles=[f"expected, 0-{top:.2g} m", "actual error"])


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[1])
    parser.add_argument("--output", help="write the figure to this .png")
    args = parser.parse_args(argv)
    data, model = build()
    pair, out = compare(data, model)
    expected, actual = maps(model, pair, out)
    plot(out, expected, actual, args.output)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:] if "sphinx_gallery" not in sys.modules else []))
