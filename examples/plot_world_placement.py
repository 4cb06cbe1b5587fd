"""
Where the transferred body stands: grounded placement against the paper's
=========================================================================

A transferred motion has a shape per frame and a place in the world. The paper regresses
each frame's rigid displacement and integrates the displacements, so every regression
error accumulates: the body drifts, floats or sinks. The default of
:class:`~sklmotion.transfer.MotionTransfer`, ``placement="grounded"``
(:class:`~sklmotion.placement.GroundedPlacement`), takes the tilt and the height above
the floor from the source frame itself, integrates the source's own heading changes and
travel (scaled to the target), and keeps the target's feet planted while the source's
feet touch the ground.

This example transfers a novel motion both ways and compares, against the true target
motion:

- the *placed* RMSE (vertices in the world) next to the *shape* RMSE (each frame rigidly
  aligned to its truth first): their gap is the placement's error;
- feet skating (:func:`~sklmotion.metrics.foot_skating`, horizontal speed of the feet in
  the source's contact frames) and floor error (:func:`~sklmotion.metrics.floor_error`);
- the path of the body seen from above, and the height of its lowest vertex.

Run ``python examples/plot_world_placement.py --output world_placement.png`` (about ten
seconds).

Measured (seed 0, duck, 2026-12-22): grounded 21.3 mm shape RMSE, 59 mm placed (98 mm
with the travel ratio's earlier, stronger pull towards the height ratio), feet skating
0.004 m/s (0.034 before ``foot_lock``), floor error 0 mm; integrated (paper) 21.7 mm
shape, 352 mm placed, 0.79 m/s, 196 mm.
"""

# %%
# Data and models
# ---------------
# Two small synthetic subjects of :mod:`sklmotion.datasets`, three training motions and a
# novel one (a duck walk). Both models are the same but for ``placement``.

import argparse
import sys

import matplotlib.pyplot as plt
import numpy as np

from sklmotion.datasets.body import make_subject
from sklmotion.datasets.transfer import make_transfer_dataset
from sklmotion.metrics import floor_error, foot_skating, shape_rmse, vertex_rmse
from sklmotion.plotting import save_figure
from sklmotion.transfer import MotionTransfer


def build():
    source = make_subject(900, {"height": 1.65, "girth": 1.15}, name="source", random_state=1)
    target = make_subject(1400, {"height": 1.85, "girth": 0.9}, name="target", random_state=2)
    return make_transfer_dataset(0, subjects=(source, target),
                                 train_kinds=("walk", "jog", "jump"), test_kinds=("duck",))


def fit(data, placement):
    return MotionTransfer(n_components=10, placement=placement, random_state=0).fit(
        [p.source for p in data.train], [p.target for p in data.train],
        [p.keyposes for p in data.train], source_segmentation=data.source.segmentation,
        target_segmentation=data.target.segmentation)


# %%
# Scores
# ------
# The grounded model's fitted placement knows the target's feet, up axis and floor; the
# same ones measure both outputs. Contacts are the source's (``metadata["contacts"]``).


def scores(pair, out, placement, contacts):
    truth = pair.target.vertices[pair.correspondence]
    kw = dict(up_axis=placement.target_up_, floor=placement.target_floor_)
    return {"shape": shape_rmse(truth, out.vertices),
            "placed": vertex_rmse(truth, out.vertices),
            "skating": foot_skating(out.vertices, placement.target_feet_, out.fps,
                                    contacts=contacts, **kw),
            "floor": floor_error(out.vertices, contacts.any(axis=1), **kw)}


def plot(pair, outputs: dict, placement, contacts):
    up = placement.target_up_
    horizontal = np.flatnonzero(np.abs(up) < 0.5)  # the two axes across the up axis
    truth = pair.target.vertices[pair.correspondence]
    curves = {"source": pair.source.vertices, "target truth": truth,
              **{name: o.vertices for name, o in outputs.items()}}
    fig, (top, side) = plt.subplots(1, 2, figsize=(12, 4.5))
    for k, (name, V) in enumerate(curves.items()):
        path = V.mean(axis=1)[:, horizontal]
        style = dict(color=f"C{k}", label=name, lw=1.0 if name == "source" else 1.8,
                     ls="--" if name == "target truth" else "-")
        top.plot(path[:, 0], path[:, 1], **style)
        if name != "source":
            side.plot((V @ up).min(axis=1) - placement.target_floor_, **style)
    top.set_aspect("equal")
    top.set_title("body centroid seen from above (m)")
    top.legend(fontsize=8)
    touching = np.flatnonzero(contacts.any(axis=1))
    side.scatter(touching, np.zeros(len(touching)), s=4, c="k", label="source foot contact")
    side.set_xlabel("frame")
    side.set_title("height of the lowest vertex above the floor (m)")
    side.legend(fontsize=8)
    fig.tight_layout()
    return fig


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--output", default="world_placement.png")
    ap.add_argument("--overwrite", action="store_true")
    args = ap.parse_args(argv)
    data = build()
    pair = data.test[0]
    grounded = fit(data, "grounded")
    paper = fit(data, "integrated")
    out = grounded.transfer(pair.source)
    contacts = out.metadata["contacts"]
    gp = grounded.placement_
    outputs = {"grounded (default)": out, "integrated (paper)": paper.transfer(pair.source)}
    print(f"novel motion {pair.kind!r}: root point {gp.root_point_!r}, travel ratio "
          f"{float(gp.travel_ratio(0.5)):.2f} at 0.5 body heights/s, orientation offset "
          f"{np.degrees(np.arccos((np.trace(gp.orientation_offset_) - 1) / 2)):.1f} deg")
    print(f"{'placement':<22}{'shape mm':>10}{'placed mm':>11}{'skating m/s':>13}"
          f"{'floor mm':>10}")
    for name, o in outputs.items():
        s = scores(pair, o, gp, contacts)
        print(f"{name:<22}{1000 * s['shape']:>10.1f}{1000 * s['placed']:>11.1f}"
              f"{s['skating']:>13.3f}{1000 * s['floor']:>10.1f}")
    fig = plot(pair, outputs, gp, contacts)
    save_figure(fig, args.output, overwrite=args.overwrite)
    print(f"wrote {args.output}")
    return 0


# %%
# Reading it: the shape error is the same for both (the same shapes are placed), the
# placed error is not. The integrated placement drifts off the true path and lifts off or
# sinks into the floor; the grounded one follows the path with planted feet.

if __name__ == "__main__":
    main(sys.argv[1:])
