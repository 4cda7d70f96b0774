"""Evidence of calibrated models by both methods (Vegas and transitional MCMC), with the prior's mass parts."""

from __future__ import annotations

import logging
from collections.abc import Sequence

import numpy as np

from ..errors import HsiloopError
from ..inference.prior import JointPrior
from ..inference.prior_mass import log_prior_mass_parts
from ..inference.target import Target
from ..inference.update import UpdateResult
from .estimate import EVIDENCE_METHODS, EvidenceEstimate, agreement
from .tmcmc_evidence import tmcmc_evidence
from .vegas_integration import vegas_evidence

__all__ = ["model_evidence"]

logger = logging.getLogger(__name__)


def _target(result: UpdateResult, prior: JointPrior | None = None) -> Target:
    if result.likelihood is None:
        raise HsiloopError("model_evidence: the calibration result carries no likelihood")
    return Target(prior or result.prior, result.likelihood)


def _samples(result: UpdateResult, rng: np.random.Generator, n: int = 4000) -> np.ndarray:
    flat = result.samples()
    return flat[rng.choice(flat.shape[0], min(n, flat.shape[0]), replace=False)]


def _vegas(
    target: Target,
    samples: np.ndarray,
    seed: int,
    *,
    neval: int,
    normalisation: str,
    label: str,
    n_repeats: int = 20,
    prior_mass: tuple[float, float] | None = None,
) -> EvidenceEstimate:
    """Vegas, retried with twice the evaluations (and new random numbers) when its chi-square test fails.

    Q < 0.05 also happens to 5 % of sound runs; three failures in a row are an error.
    """
    for attempt in range(2):
        try:
            return vegas_evidence(
                target,
                samples,
                seed + attempt,
                neval=neval * 2**attempt,
                n_repeats=n_repeats,
                normalisation=normalisation,
                prior_mass=prior_mass,
            )
        except HsiloopError as exc:
            if "chi-square" not in str(exc):
                raise
            logger.info("%s: %s; retrying with %d evaluations per iteration", label, exc, neval * 2 ** (attempt + 1))
    return vegas_evidence(
        target,
        samples,
        seed + 2,
        neval=neval * 4,
        n_repeats=n_repeats,
        normalisation=normalisation,
        prior_mass=prior_mass,
    )


def model_evidence(
    result: UpdateResult,
    rng: int | np.random.Generator,
    *,
    normalisation: str = "thesis",
    neval: int = 20_000,
    n_repeats: int = 20,
    tmcmc_runs: int = 5,
    tmcmc_samples: int = 2000,
    methods: Sequence[str] = ("vegas", "tmcmc"),
) -> dict[str, EvidenceEstimate]:
    """Log Z of a calibrated model by Vegas and by transitional MCMC (D2, the calibration data).

    A disagreement larger than three combined errors is logged as a warning
    and flagged in both estimates' details (``"agree": False``). ``methods``
    may name just one of the two; no agreement is then checked.

    Parameters
    ----------
    result : UpdateResult
        A calibration (its prior, likelihood and posterior draws).
    rng : int or numpy.random.Generator
        Randomness of both methods and of the prior-mass estimate.
    normalisation : {"thesis", "renormalised"}
        The reading reported (the other is one subtraction away: ``log_prior_mass``).
    neval, n_repeats : int
        Vegas' evaluations per iteration and its frozen-grid iterations.
    tmcmc_runs, tmcmc_samples : int
        Transitional-MCMC runs and their population.
    methods : sequence of {"vegas", "tmcmc"}
        Which methods.

    Returns
    -------
    dict of str to EvidenceEstimate
        By method; each carries the prior's mass parts in ``details["prior_mass_parts"]``.
    """
    unknown = [m for m in methods if m not in EVIDENCE_METHODS]
    if unknown or not methods:
        raise HsiloopError(f"model_evidence: methods must be some of 'vegas', 'tmcmc', received {list(methods)!r}")
    rng = np.random.default_rng(rng)
    samples = _samples(result, rng)
    target = _target(result)
    vegas_seed, tmcmc_seed = (int(x) for x in rng.integers(2**31, size=2))
    # The prior's mass, once per model: each part alone (where the mass comes
    # from: stability, derived priors, constraints) and all together, shared
    # by both methods (it was estimated three times before).
    try:
        parts: dict[str, tuple[float, float]] | None = log_prior_mass_parts(
            result.prior, np.random.default_rng(int(rng.integers(2**31)))
        )
    except HsiloopError:
        if normalisation == "renormalised":
            raise
        parts = None  # the other reading is then not available
    prior_mass = parts["total"] if parts is not None else (float("nan"), float("nan"))
    out = {}
    if "vegas" in methods:
        out["vegas"] = _vegas(
            target,
            samples,
            vegas_seed,
            neval=neval,
            n_repeats=n_repeats,
            normalisation=normalisation,
            label=result.model.kind,
            prior_mass=prior_mass,
        )
    if "tmcmc" in methods:
        out["tmcmc"] = tmcmc_evidence(
            target,
            samples,
            tmcmc_seed,
            n_runs=tmcmc_runs,
            n_samples=tmcmc_samples,
            normalisation=normalisation,
            prior_mass=prior_mass,
        )
    if parts is not None:
        for estimate in out.values():
            estimate.details["prior_mass_parts"] = parts
    if len(out) < 2:
        return out
    vegas, tm = out["vegas"], out["tmcmc"]
    ok, z = agreement(vegas, tm)
    if not ok:
        logger.warning(
            "%s: Vegas and TMCMC log Z disagree by %.1f combined errors (%.3f vs %.3f)",
            result.model.kind,
            z,
            vegas.log_evidence,
            tm.log_evidence,
        )
    for estimate in (vegas, tm):
        estimate.details.update({"agree": ok, "disagreement_in_errors": z})
    return {"vegas": vegas, "tmcmc": tm}
