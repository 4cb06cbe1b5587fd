"""
Error budget of a transfer: which stage to fix
==============================================

A transfer's error has several sources: the global rigid displacement, the shape of each
body part, where each limb sits relative to the torso, and what the representation (PCA,
correction, stitching) cannot express at all. :func:`sklmotion.evaluation.error_budget`
separates them for one motion whose true target motion is known: it recomputes the
transfer with each predicted block replaced by its true value and reports

- ``floor``: every block true, decoded and reconstructed: the best the model can do;
- ``raw`` and ``corrected``: the prediction before and after correction and stitching;
- ``world placement``: every block true, placed in the world by the model's own
  placement: the placement's own error (in the world only);
- ``rigid``: the true global displacement (changes the error in the world only);
- ``part <name>`` / ``parts``: that part's (every part's) true shape coefficients;
- ``placement <limb>`` / ``placements``: the limb (every limb) moved to where the true
  limb sits relative to the torso, its predicted shape kept.

The *share* of a row is the part of the corrected output's mean squared shape error that
goes away with it. In the world (the ``placed`` column of the printed table) every variant
is placed anew by the model's grounded placement, which depends on the shape: a leg
predicted too long lifts the whole body, so fixing that leg can fix the placement too.
The same table is printed by ``sklmotion inspect MODEL SOURCE TRUTH``.

Run ``python examples/plot_error_budget.py --output error_budget.png`` (about half a
minute).

Measured (seed 0, duck): band re-attachment 31.1 mm corrected, floor 6.7 mm, limb
placement share 88%; joint-centred placement 21.8 mm, floor 3.3 mm, share 82%.
"""

# %%
# Data and model
# --------------
# Two small synthetic subjects of :mod:`sklmotion.datasets`, three training motions and
# one novel motion (a duck walk the model never saw).

import argparse
import sys

import matplotlib.pyplot as plt

from sklmotion.datasets.body import make_subject
from sklmotion.datasets.transfer import make_transfer_dataset
from sklmotion.evaluation import error_budget
from sklmotion.plotting import save_figure
from sklmotion.transfer import MotionTransfer


def build(child_placement):
    source = make_subject(900, {"height": 1.65, "girth": 1.15}, name="source", random_state=1)
    target = make_subject(1400, {"height": 1.85, "girth": 0.9}, name="target", random_state=2)
    data = make_transfer_dataset(0, subjects=(source, target),
                                 train_kinds=("walk", "jog", "jump"), test_kinds=("duck",))
    model = MotionTransfer(n_components=10, child_placement=child_placement,
                           random_state=0).fit(
        [p.source for p in data.train], [p.target for p in data.train],
        [p.keyposes for p in data.train],
        source_segmentation=data.source.segmentation,
        target_segmentation=data.target.segmentation)
    return data, model


# %%
# The budget of one novel motion
# ------------------------------
# ``frame_map`` gives the true target frame of every source frame (here the dataset's
# ground-truth correspondence).


def budget_of(data, model):
    pair = data.test[0]
    return error_budget(model, pair.source, pair.target, pair.correspondence)


def plot(budgets: dict):
    fig, axes = plt.subplots(1, len(budgets), figsize=(6 * len(budgets), 4.5), squeeze=False)
    for ax, (title, budget) in zip(axes[0], budgets.items(), strict=True):
        names = [r["name"] for r in budget.rows
                 if r["name"] not in ("rigid", "world placement")]  # the world only
        values = [1000 * budget[n]["shape"] for n in names]
        colors = ["grey" if n in ("floor", "raw", "corrected") else
                  "C3" if n.startswith("placement") else "C0" for n in names]
        ax.barh(names[::-1], values[::-1], color=colors[::-1])
        ax.axvline(1000 * budget["corrected"]["shape"], color="k", lw=0.8, ls="--")
        ax.set_xlabel("shape RMSE (mm)")
        ax.set_title(f"{title}: limb placement share {100 * budget.placement_share:.0f}%")
    fig.tight_layout()
    return fig


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--output", default="error_budget.png")
    ap.add_argument("--overwrite", action="store_true")
    args = ap.parse_args(argv)
    budgets = {}
    for title, option in (("band re-attachment (paper)", False),
                          ("joint-centred placement", "joint")):
        data, model = build(option)
        budgets[title] = budget_of(data, model)
        print(f"\n{title} (child_placement={option!r}), novel motion "
              f"{data.test[0].kind!r}, millimetres:")
        print(budgets[title].to_table(1000, "mm"))
    fig = plot(budgets)
    save_figure(fig, args.output, overwrite=args.overwrite)
    print(f"wrote {args.output}")
    return 0


# %%
# Reading the table: a large ``placement`` share says the limbs are put in the wrong
# place relative to the torso (fix the placement); a large ``part`` share, that a part's
# shape is mispredicted (fix the regression); a ``corrected`` error close to the
# ``floor`` says the model is as good as its representation.

if __name__ == "__main__":
    main(sys.argv[1:])
