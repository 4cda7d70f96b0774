"""An evidence estimate, and the check that two methods agree."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, get_args

import numpy as np

from ..errors import HsiloopError
from ..inference.prior_mass import log_prior_mass

__all__ = ["EVIDENCE_METHODS", "NORMALISATIONS", "EvidenceEstimate", "agreement", "normalised_estimate"]

#: "renormalised": the prior divided by its mass in the stable / constrained region;
#: "thesis": density zero there, not renormalised.
Normalisation = Literal["renormalised", "thesis"]
NORMALISATIONS: tuple[str, ...] = get_args(Normalisation)
#: The evidence methods: Vegas importance sampling and transitional MCMC.
EvidenceMethod = Literal["vegas", "tmcmc"]
EVIDENCE_METHODS: tuple[str, ...] = get_args(EvidenceMethod)


@dataclass(frozen=True)
class EvidenceEstimate:
    """log Z of one model by one method.

    Parameters
    ----------
    method : str
        "vegas" or "tmcmc".
    log_evidence : float
        Natural log of P(D | M).
    error : float
        Standard error of ``log_evidence``.
    normalisation : str
        "renormalised" (the prior divided by its mass inside the stable and
        constrained region, a proper prior) or "thesis" (density zero where
        unstable, not renormalised).
    log_prior_mass : float
        log of the prior's mass inside that region (0 when unconstrained);
        "renormalised" subtracts it.
    n_evaluations : int
        Likelihood evaluations spent.
    details : dict
        Method-specific figures (Vegas' Q and coefficient of variation, the
        TMCMC runs, ...).
    log_prior_mass_error : float
        Its standard error.
    """

    method: str
    log_evidence: float
    error: float
    normalisation: str
    log_prior_mass: float = 0.0
    log_prior_mass_error: float = 0.0
    n_evaluations: int = 0
    details: dict = field(default_factory=dict)

    @property
    def evidence(self) -> float:
        """P(D | M) itself (may underflow to 0 for very small values; use log_evidence)."""
        return float(np.exp(self.log_evidence))

    def as_dict(self) -> dict:
        """JSON-ready summary."""
        return {
            "value": self.log_evidence,
            "error": self.error,
            "normalisation": self.normalisation,
            "log_prior_mass": self.log_prior_mass,
            "n_evaluations": self.n_evaluations,
            **{k: v for k, v in self.details.items() if isinstance(v, (int, float, str, bool))},
        }


def agreement(a: EvidenceEstimate, b: EvidenceEstimate, n_sigma: float = 3.0) -> tuple[bool, float]:
    """Whether two estimates agree within ``n_sigma`` combined errors, and the difference in those units.

    Parameters
    ----------
    a, b : EvidenceEstimate
        Two estimates of the same log Z.
    n_sigma : float
        Combined standard errors allowed.

    Returns
    -------
    agree : bool
        Whether |a - b| <= n_sigma combined errors.
    z : float
        |a - b| in combined errors.
    """
    combined = float(np.hypot(a.error, b.error))
    diff = abs(a.log_evidence - b.log_evidence)
    z = diff / combined if combined > 0 else (0.0 if diff == 0 else np.inf)
    return bool(z <= n_sigma), float(z)


def check_normalisation(normalisation: str) -> None:
    """Raise HsiloopError unless ``normalisation`` is one of :data:`NORMALISATIONS`."""
    from ..errors import HsiloopError

    if normalisation not in NORMALISATIONS:
        raise HsiloopError(f"evidence: normalisation must be 'renormalised' or 'thesis', received {normalisation!r}")


def normalised_estimate(
    method: str,
    log_z_raw: float,
    error: float,
    prior,
    normalisation: str,
    rng: np.random.Generator,
    n_prior_mass: int,
    n_evaluations: int,
    details: dict,
    *,
    prior_mass: tuple[float, float] | None = None,
) -> EvidenceEstimate:
    """An estimate of ∫ L * (unnormalised prior), turned into the chosen normalisation.

    The prior's mass in its stable and constrained region
    (:func:`~hsiloop.inference.prior_mass.log_prior_mass`) is computed in either case, so that the
    other reading is one subtraction away: "renormalised" subtracts it and
    adds its error in quadrature; "thesis" leaves the value as it is.
    ``prior_mass`` (log mass, error) is a mass computed already (NaN: not
    available); it is then not estimated again.

    Parameters
    ----------
    method : str
        "vegas" or "tmcmc".
    log_z_raw : float
        log of the integral of the likelihood times the unnormalised prior.
    error : float
        Its standard error.
    prior : JointPrior
        The prior integrated over.
    normalisation : {"renormalised", "thesis"}
        The reading reported.
    rng : numpy.random.Generator
        Randomness of the prior-mass estimate.
    n_prior_mass : int
        Draws of the prior-mass estimate.
    n_evaluations : int
        Likelihood evaluations the method spent.
    details : dict
        Method-specific figures.
    prior_mass : (float, float), optional
        The prior's log mass and its error, computed already.

    Returns
    -------
    EvidenceEstimate

    Raises
    ------
    HsiloopError
        An unknown normalisation, or a renormalised reading whose prior mass cannot be estimated.
    """
    check_normalisation(normalisation)
    try:
        if prior_mass is None:
            log_mass, log_mass_error = log_prior_mass(prior, rng, n=n_prior_mass)
        else:
            log_mass, log_mass_error = prior_mass
            if normalisation == "renormalised" and not np.isfinite(log_mass):
                raise HsiloopError("evidence: the renormalised reading needs the prior's mass, which is not available")
    except HsiloopError:
        if normalisation == "renormalised":
            raise
        log_mass, log_mass_error = float("nan"), float("nan")  # the other reading is then not available
    log_z = log_z_raw - log_mass if normalisation == "renormalised" else log_z_raw
    total_error = float(np.hypot(error, log_mass_error)) if normalisation == "renormalised" else float(error)
    return EvidenceEstimate(
        method,
        float(log_z),
        total_error,
        normalisation,
        float(log_mass),
        float(log_mass_error),
        int(n_evaluations),
        details,
    )
