"""sklmotion: scikit-learn-compatible transfer of captured surface motion between subjects.

The stages of the method, one module each: :mod:`~sklmotion.rigid` (rigid displacement),
:mod:`~sklmotion.parts` (body-part PCA), :mod:`~sklmotion.densify` (DTW densification),
:mod:`~sklmotion.kernels` and :mod:`~sklmotion.regression` (Gaussian process pose
mapping), :mod:`~sklmotion.reconstruct` (correction, stitching, placement);
:class:`MotionTransfer` chains them for mesh sequences.
"""

from sklmotion.densify import DTWDensifier, association_cost, constrained_dtw
from sklmotion.io import SequenceFormatError, load_sequence, save_sequence
from sklmotion.kernels import ArcSine
from sklmotion.metrics import shape_rmse, vertex_rmse, vertex_rmse_scorer
from sklmotion.parts import BodyPartPCA
from sklmotion.persistence import load_model, save_model
from sklmotion.reconstruct import MeshReconstructor
from sklmotion.regression import (
    AffineMappingRegressor,
    MotionTransferRegressor,
    conjugate_gradient,
)
from sklmotion.rigid import RigidDisplacementEncoder
from sklmotion.segmentation import Segmentation, segment_from_curves, segment_from_labels
from sklmotion.sequence import MeshSequence, flatten_vertices, stack_sequences, unflatten_vertices
from sklmotion.transfer import MotionTransfer

__version__ = "0.1.0"

__all__ = [
    "MeshSequence", "flatten_vertices", "unflatten_vertices", "stack_sequences",
    "load_sequence", "save_sequence", "SequenceFormatError", "save_model", "load_model",
    "Segmentation", "segment_from_curves", "segment_from_labels",
    "RigidDisplacementEncoder", "BodyPartPCA",
    "DTWDensifier", "association_cost", "constrained_dtw",
    "ArcSine", "MotionTransferRegressor", "AffineMappingRegressor", "conjugate_gradient",
    "vertex_rmse", "shape_rmse", "vertex_rmse_scorer",
    "MeshReconstructor", "MotionTransfer",
    "__version__",
]
