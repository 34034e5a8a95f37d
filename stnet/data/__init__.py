"""Sequences: real corpora (AV16.3, CAV3D layouts) and synthetic scenes behind one interface."""

from .av163 import read_av163_sequence, write_av163_sequence
from .cav3d import read_cav3d_sequence
from .files import DataFormatError, MissingFilesError
from .media import AudioSource
from .sequence import GroundTruth, Sequence, StoredSequence, default_depths

__all__ = [
    "AudioSource",
    "DataFormatError",
    "GroundTruth",
    "MissingFilesError",
    "Sequence",
    "StoredSequence",
    "default_depths",
    "read_av163_sequence",
    "read_cav3d_sequence",
    "write_av163_sequence",
]
