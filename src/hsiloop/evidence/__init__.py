"""Model evidence and model selection (thesis chapters 2.3 and 4.2)."""

from .estimate import EvidenceEstimate, agreement
from .models import model_evidence
from .selection import KASS_RAFTERY, BayesFactorTable, bayes_factor_table, kass_raftery
from .sensitivity import CONTROLLER_PARAMETERS, SCOPES, Scope, WidthChange, prior_sensitivity, width_changes
from .tmcmc_evidence import tmcmc_evidence
from .vegas_integration import GaussianMap, convergence_study, vegas_evidence

__all__ = [
    "CONTROLLER_PARAMETERS",
    "KASS_RAFTERY",
    "SCOPES",
    "BayesFactorTable",
    "EvidenceEstimate",
    "GaussianMap",
    "Scope",
    "WidthChange",
    "agreement",
    "bayes_factor_table",
    "convergence_study",
    "kass_raftery",
    "model_evidence",
    "prior_sensitivity",
    "tmcmc_evidence",
    "vegas_evidence",
    "width_changes",
]
