"""Synthetic humanoid subjects: a watertight skinned body mesh with its part segmentation."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sklmotion.datasets.skeleton import Skeleton
from sklmotion.segmentation import Segmentation

__all__ = ["Subject"]


@dataclass(eq=False)
class Subject:
    """One synthetic person: rest mesh, skeleton, skinning and segmentation.

    Attributes
    ----------
    name : str
    vertices : ndarray of shape (n_vertices, 3)
        Rest-pose (A-pose) vertices; z up, facing +y.
    faces : ndarray of shape (n_faces, 3)
    skeleton : Skeleton
    skinning_weights : ndarray of shape (n_vertices, n_joints)
        Smooth weights, rows summing to one.
    segmentation : Segmentation
        The 5-part tree (torso root; arms and legs) with overlap bands and their loops.
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    skeleton: Skeleton
    skinning_weights: np.ndarray
    segmentation: Segmentation

    @property
    def n_vertices(self) -> int:
        return int(len(self.vertices))

    def __repr__(self) -> str:
        return (f"Subject(name={self.name!r}, n_vertices={self.n_vertices}, "
                f"n_faces={len(self.faces)}, height={self.skeleton.proportions['height']:.2f})")
