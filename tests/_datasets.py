"""A small two-subject transfer dataset shared by the façade and placement tests, and a
finer segmentation of a synthetic subject."""

import numpy as np

from sklmotion.datasets import make_subject, make_transfer_dataset
from sklmotion.segmentation import segment_from_labels


def small_transfer_dataset():
    """900 and 1400 vertices, walk/jog/jump training pairs, one walk test pair."""
    source = make_subject(900, {"height": 1.65, "girth": 1.15}, name="source", random_state=1)
    target = make_subject(1400, {"height": 1.85, "girth": 0.9}, name="target", random_state=2)
    return make_transfer_dataset(0, subjects=(source, target),
                                 train_kinds=("walk", "jog", "jump"), test_kinds=("walk",))


def finer_legs_segmentation(subject):
    """The subject's five parts with each leg's lower half a part of its own
    (``<leg>_shin``, child of ``<leg>``): seven parts, two chains of two limbs."""
    seg = subject.segmentation
    labels = np.empty(len(subject.vertices), dtype=object)
    for name in seg.names:  # cores: every vertex to the part that owns it first
        labels[seg.parts[name]] = name
    parents = {seg.root: None}
    for c in seg.children(seg.root):
        parents[c] = seg.root
    for leg in [c for c in seg.children(seg.root) if "leg" in c]:
        idx = np.flatnonzero(labels == leg)
        low = idx[subject.vertices[idx, 2] < np.median(subject.vertices[idx, 2])]
        labels[low] = f"{leg}_shin"
        parents[f"{leg}_shin"] = leg
    return segment_from_labels(len(labels), subject.faces, labels.astype(str), parents,
                               band_width=1)
