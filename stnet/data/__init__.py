"""Sequences: real corpora (AV16.3, CAV3D layouts) and synthetic scenes behind one interface."""

from .sequence import AudioSource, GroundTruth, Sequence

__all__ = ["AudioSource", "GroundTruth", "Sequence"]
