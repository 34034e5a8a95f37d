"""avgeom: audio-visual geometry. Calibrated cameras, microphone arrays, TDOA, GCC-PHAT and the GCF.

Conventions (metres, seconds, 0-based pixels (u, v) = (column, row), depth = camera-frame z, pairs
i < j, tau_ij = (|p - m_i| - |p - m_j|) / c) are those of the project's design notes; see README.
"""

from .camera import Camera
from .grids import box_grid, image_grid
from .mics import MicArray, all_pairs
from .rig import Rig, load_rig

__all__ = ["Camera", "MicArray", "Rig", "all_pairs", "box_grid", "image_grid", "load_rig"]
