"""Preprocessing of raw recordings into clean, synchronised 25 Hz trials.

Modules, one step each: ``outliers`` (Hampel peak removal), ``gaps`` (dropouts and blinks),
``smoothing`` (moving average), ``splines`` (smoothing splines, derivatives), ``clocks`` (device
clock offset and drift), ``segmentation`` (onset, grasp, phase), ``hand_calibration`` (glove
counts -> 9 hand DoF), ``states`` (the CDS eye/arm/hand states) and ``trial`` (one trial end to
end). Times are seconds on the master clock unless a name says otherwise.
"""

from .config import PreprocessConfig
from .trial import TrialResult, preprocess_trial, rejected_row, sample_columns

__all__ = [
    "PreprocessConfig",
    "TrialResult",
    "preprocess_trial",
    "rejected_row",
    "sample_columns",
]
