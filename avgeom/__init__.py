"""avgeom: audio-visual geometry. Calibrated cameras, microphone arrays, TDOA, GCC-PHAT and the GCF.

Conventions (metres, seconds, 0-based pixels (u, v) = (column, row), depth = camera-frame z, pairs
i < j, tau_ij = (|p - m_i| - |p - m_j|) / c) are those of the project's design notes; see README.
"""

from .camera import Camera
from .framing import Framing
from .gcc import gcc_phat
from .gcf import GCFOperator, gcf, gcf_at, gcf_fractional
from .grids import box_grid, image_grid, room_grid
from .maps import AcousticSetup, GCCStream, MapGrid, Selection, StGCFStream, av163_depths, depth_list, stgcf, vggcf
from .mics import MicArray, all_pairs
from .rig import Rig, load_rig
from .tdoa import SPEED_OF_SOUND, lag_table, max_lag_samples, tdoa

__all__ = [
    "SPEED_OF_SOUND",
    "AcousticSetup",
    "Camera",
    "Framing",
    "GCCStream",
    "GCFOperator",
    "MapGrid",
    "MicArray",
    "Rig",
    "Selection",
    "StGCFStream",
    "all_pairs",
    "av163_depths",
    "box_grid",
    "depth_list",
    "gcc_phat",
    "gcf",
    "gcf_at",
    "gcf_fractional",
    "image_grid",
    "lag_table",
    "load_rig",
    "max_lag_samples",
    "room_grid",
    "stgcf",
    "tdoa",
    "vggcf",
]
