"""Studies: a TOML file describing a whole thesis-style study, its pipeline, outputs and report."""

from .config import Study, load_study, parse_study
from .pipeline import Checkpoints, GroupPrediction, StudyResult, run_pipeline, run_pipelines, stage_seed
from .prepare import PreparedStudy, prepare
from .runner import run_studies
from .summary import SCHEMA_VERSION, study_summary, validate_summary
from .summary_types import ModelSummary, RunSummary, StudySummary

__all__ = [
    "SCHEMA_VERSION",
    "Checkpoints",
    "GroupPrediction",
    "ModelSummary",
    "PreparedStudy",
    "RunSummary",
    "Study",
    "StudyResult",
    "StudySummary",
    "load_study",
    "parse_study",
    "prepare",
    "run_pipeline",
    "run_pipelines",
    "run_studies",
    "stage_seed",
    "study_summary",
    "validate_summary",
]
