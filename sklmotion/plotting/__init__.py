"""Pictures of mesh sequences (matplotlib, the optional ``plot`` extra, imported lazily)."""

from sklmotion.plotting.correspondence import plot_correspondence
from sklmotion.plotting.meshes import (
    DEFAULT_COLORS,
    default_value_range,
    render_frames,
    save_figure,
    select_frames,
)

__all__ = ["render_frames", "save_figure", "select_frames", "default_value_range",
           "DEFAULT_COLORS", "plot_correspondence"]
