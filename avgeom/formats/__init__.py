"""Readers and writers of dataset calibration files (AV16.3, CAV3D)."""

from .errors import CalibrationFormatError

__all__ = ["CalibrationFormatError"]
