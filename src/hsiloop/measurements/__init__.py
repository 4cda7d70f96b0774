"""Impact-hammer records, checks, FRF estimation and the virtual laboratory (thesis chapter 3)."""

from .checks import HitReport, inspect_hit
from .delimited import read_delimited, write_frf_csv, write_record_csv
from .frf import FRF, Observation, estimate_frf
from .record import Record, resample
from .virtual_lab import MEASURED_LIKE, ImpactTest, measured_like, simulate_hits, simulate_impact, thesis_conditions

__all__ = [
    "FRF",
    "MEASURED_LIKE",
    "HitReport",
    "ImpactTest",
    "Observation",
    "Record",
    "estimate_frf",
    "inspect_hit",
    "measured_like",
    "read_delimited",
    "resample",
    "simulate_hits",
    "simulate_impact",
    "thesis_conditions",
    "write_frf_csv",
    "write_record_csv",
]
