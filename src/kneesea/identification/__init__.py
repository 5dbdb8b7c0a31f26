"""Identification: excitation signals, FRF estimators (H1, H2, coherence), bandwidths, fits.

The excitation specs are defined in :mod:`kneesea.model.signals` (the simulator drives its
references with the same objects) and re-exported here.

Numerical only (numpy/scipy): no CAN, threads or clocks. It works on any recording — a
simulated experiment or a real log (``kneesea identify``). See ``docs/identification.md``.
"""

from kneesea.identification.bandwidth import (
    BandwidthDefinition,
    BandwidthResult,
    BandwidthSettings,
    BandwidthStatus,
    bandwidth,
    frf_bandwidth,
)
from kneesea.identification.frf import (
    Detrend,
    Estimator,
    FRFEstimate,
    FRFSettings,
    Window,
    estimate_frf,
    per_input_derivative,
)
from kneesea.identification.gain import GainResult, frf_gain, low_frequency_gain
from kneesea.identification.procedure import Identification, IdentificationSettings, identify
from kneesea.identification.provenance import EstimateKind, EstimateRecord
from kneesea.identification.recording import (
    NonUniformSamplingError,
    RecordingError,
    RecordTooShortError,
    Sampling,
    check_signal,
    sampling,
    sampling_rate,
    time_seconds,
)
from kneesea.identification.regression import (
    DampingFit,
    HACCovariance,
    LineFit,
    RandomEffects,
    fit_intrinsic_damping,
    fit_line,
    hac_covariance,
    random_effects,
)
from kneesea.model.signals import (  # the excitation specs live below sim and here
    ChirpShape,
    ChirpSpec,
    Excitation,
    ExcitationSpec,
    MultisineSpec,
    RandomSpec,
    schroeder_phases,
)

__all__ = [
    "BandwidthDefinition",
    "BandwidthResult",
    "BandwidthSettings",
    "BandwidthStatus",
    "ChirpShape",
    "ChirpSpec",
    "DampingFit",
    "Detrend",
    "EstimateKind",
    "EstimateRecord",
    "Estimator",
    "Excitation",
    "ExcitationSpec",
    "FRFEstimate",
    "FRFSettings",
    "GainResult",
    "HACCovariance",
    "Identification",
    "IdentificationSettings",
    "LineFit",
    "MultisineSpec",
    "NonUniformSamplingError",
    "RandomEffects",
    "RandomSpec",
    "RecordTooShortError",
    "RecordingError",
    "Sampling",
    "Window",
    "bandwidth",
    "check_signal",
    "estimate_frf",
    "fit_intrinsic_damping",
    "fit_line",
    "frf_bandwidth",
    "frf_gain",
    "hac_covariance",
    "identify",
    "low_frequency_gain",
    "per_input_derivative",
    "random_effects",
    "sampling",
    "sampling_rate",
    "schroeder_phases",
    "time_seconds",
]
