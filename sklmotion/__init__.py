"""sklmotion: scikit-learn-compatible transfer of captured surface motion between subjects."""

from sklmotion.sequence import MeshSequence, flatten_vertices, stack_sequences, unflatten_vertices

__version__ = "0.1.0"

__all__ = ["MeshSequence", "flatten_vertices", "unflatten_vertices", "stack_sequences",
           "__version__"]
