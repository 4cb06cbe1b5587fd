"""A small two-subject transfer dataset shared by the façade and placement tests."""

from sklmotion.datasets import make_subject, make_transfer_dataset


def small_transfer_dataset():
    """900 and 1400 vertices, walk/jog/jump training pairs, one walk test pair."""
    source = make_subject(900, {"height": 1.65, "girth": 1.15}, name="source", random_state=1)
    target = make_subject(1400, {"height": 1.85, "girth": 0.9}, name="target", random_state=2)
    return make_transfer_dataset(0, subjects=(source, target),
                                 train_kinds=("walk", "jog", "jump"), test_kinds=("walk",))
