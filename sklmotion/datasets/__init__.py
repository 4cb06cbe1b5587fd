"""Synthetic 4D captures of two humanoid subjects, generated (no downloads).

- :func:`make_subject` / :func:`make_subject_pair`: watertight skinned body meshes with
  their 5-part segmentation (torso, arms, legs; overlap bands and their loops).
- :func:`make_motion`: skeletal motions (walk, jog, jump, ... and novel kinds) posed by
  linear blend skinning, in a per-subject style.
- :func:`make_transfer_dataset`: the default two-subject benchmark with keyposes and
  ground-truth correspondences.
"""

from sklmotion.datasets.body import Subject, make_subject, make_subject_pair
from sklmotion.datasets.motions import (
    MOTION_KINDS,
    NOVEL_KINDS,
    TRAINING_KINDS,
    make_motion,
    make_style,
)
from sklmotion.datasets.skeleton import Skeleton, make_skeleton
from sklmotion.datasets.transfer import MotionPair, TransferDataset, make_transfer_dataset

__all__ = [
    "Subject", "make_subject", "make_subject_pair",
    "Skeleton", "make_skeleton",
    "make_motion", "make_style", "MOTION_KINDS", "TRAINING_KINDS", "NOVEL_KINDS",
    "MotionPair", "TransferDataset", "make_transfer_dataset",
]
