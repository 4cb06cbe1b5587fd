"""Synthetic 4D captures of two humanoid subjects, generated (no downloads)."""

from sklmotion.datasets.body import Subject
from sklmotion.datasets.skeleton import Skeleton, make_skeleton

__all__ = ["Subject", "Skeleton", "make_skeleton"]
