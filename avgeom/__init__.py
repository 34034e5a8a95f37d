"""avgeom: audio-visual geometry. Calibrated cameras, microphone arrays, TDOA, GCC-PHAT and the GCF.

Conventions (metres, seconds, 0-based pixels (u, v) = (column, row), depth = camera-frame z, pairs
i < j, tau_ij = (|p - m_i| - |p - m_j|) / c) are those of the project's design notes; see README.

Arrays: every public function and operator takes numpy arrays, torch tensors or nested sequences and
returns torch if any array argument (positional or keyword) is a torch tensor, numpy otherwise; it
computes on the tensors' device, in their floating dtype (float32 or float64).
"""

from ._version import __version__
from .acoustics import AcousticSetup
from .camera import Camera
from .formats.errors import CalibrationFormatError
from .framing import Framing, frame_audio
from .gcc import gcc_phat
from .gcf import GCFOperator, gcf, gcf_at, gcf_fractional
from .grids import box_grid, depth_list, image_grid, room_grid, room_mask
from .localize import Peaks, PointGrid, direction_grid, doa, localize, map_peak, refine, top_peaks
from .maps import STGCF, VGGCF, AcousticMaps, MapGrid, Selection, stgcf, vggcf
from .mics import MicArray, all_pairs, checked_pairs
from .rig import BUILT_IN_RIGS, Box, Cameras, Rig, calibration_folder, load_rig, rig_name, sequence_key
from .stream import GCCStream, StGCFStream
from .tdoa import SPEED_OF_SOUND, LagTable, lag_table, max_lag_samples, tdoa

__all__ = [
    "BUILT_IN_RIGS",
    "SPEED_OF_SOUND",
    "STGCF",
    "VGGCF",
    "AcousticMaps",
    "AcousticSetup",
    "Box",
    "CalibrationFormatError",
    "Camera",
    "Cameras",
    "Framing",
    "GCCStream",
    "GCFOperator",
    "LagTable",
    "MapGrid",
    "MicArray",
    "Peaks",
    "PointGrid",
    "Rig",
    "Selection",
    "StGCFStream",
    "__version__",
    "all_pairs",
    "box_grid",
    "calibration_folder",
    "checked_pairs",
    "depth_list",
    "direction_grid",
    "doa",
    "frame_audio",
    "gcc_phat",
    "gcf",
    "gcf_at",
    "gcf_fractional",
    "image_grid",
    "lag_table",
    "load_rig",
    "localize",
    "map_peak",
    "max_lag_samples",
    "refine",
    "rig_name",
    "room_grid",
    "room_mask",
    "sequence_key",
    "stgcf",
    "tdoa",
    "top_peaks",
    "vggcf",
]
