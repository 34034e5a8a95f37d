"""Baselines with the same inputs and outputs as the STNet tracker (a list of `stnet.tracks.Track`).

- `track_csrt` (`csrt`): OpenCV's CSRT correlation-filter tracker (opencv-contrib), initialised on the
  same face box as STNet; the estimate is the box centre.
- `track_stgcf` (`ao`): audio only, the full-image stGCF peak (the paper's AO).
- `track_gcf3d` (`gcf`): audio only, the peak of the plain GCF on a 3D lattice over the room, projected
  into the camera (the paper's "GCF" row of its sound-source-localisation table).
- `track_visual` (`vo`): the STNet visual branch alone with a fixed template (the paper's VO).
- `track_pf` (`pf`): an audio-visual particle filter in 3D world coordinates, the classical peer
  (colour histogram and GCF likelihoods weighted by their reliability; docs/peers.md).
"""

from .ao import track_stgcf
from .csrt import track_csrt
from .gcf import track_gcf3d
from .pf import track_pf
from .vo import track_visual

__all__ = ["track_csrt", "track_gcf3d", "track_pf", "track_stgcf", "track_visual"]
