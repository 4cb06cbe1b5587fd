"""Shape reconstruction: part correction, stitching and rigid placement (paper sec. 6).

- :mod:`~sklmotion.reconstruct.poisson`: deformation gradients and a factorise-once
  Poisson solver; :mod:`~sklmotion.reconstruct.polar`: batched polar decomposition.
- :mod:`~sklmotion.reconstruct.correction`: example-based part correction (paper 6.1).
- :mod:`~sklmotion.reconstruct.stitching`: seam search and Poisson merge (paper 6.2).
- :class:`MeshReconstructor`: all stages plus placement, per frame.
"""

from sklmotion.reconstruct.correction import PartCorrector
from sklmotion.reconstruct.poisson import PoissonSolver, deformation_gradients
from sklmotion.reconstruct.polar import polar_decomposition
from sklmotion.reconstruct.reconstructor import MeshReconstructor
from sklmotion.reconstruct.stitching import PartStitcher

__all__ = ["MeshReconstructor", "PartCorrector", "PartStitcher", "PoissonSolver",
           "deformation_gradients", "polar_decomposition"]
