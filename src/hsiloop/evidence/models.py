"""Evidence of calibrated models by both methods (Vegas and transitional MCMC), with the prior's mass parts."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import replace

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

# Doublings of Vegas' evaluations, when its map is off-centre, until two runs agree (see _vegas).
_OFF_CENTRE_DOUBLINGS = 3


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
    """Vegas, retried when its chi-square test fails, and checked against a second run when its map is off-centre.

    Q < 0.05 also happens to 5 % of sound runs: the run is repeated with twice the evaluations (and new
    random numbers); three failures in a row are an error. When the map's centre lies outside the support
    (``centre_in_support``: a posterior in several modes), the grid adapts slowly to the modes and the
    frozen-grid error can understate the miss: a second run with new random numbers must agree within three
    combined errors, else both are made again with twice the evaluations, up to :data:`_OFF_CENTRE_DOUBLINGS`
    times. Measured on the model-selection benchmark's PID on mass seed 110 (TMCMC: 1157.56 +- 0.17): at 2,500
    evaluations two runs gave 1155.46 +- 0.20 and 1152.92 +- 0.18; at 20,000, 1157.39 +- 0.30 and 1157.47 +-
    0.18. Runs that still disagree give the second, its error raised to their difference
    (``replicates_agree`` False in the details).
    """

    def once(seed_: int, neval_: int) -> EvidenceEstimate:
        return vegas_evidence(
            target,
            samples,
            seed_,
            neval=neval_,
            n_repeats=n_repeats,
            normalisation=normalisation,
            prior_mass=prior_mass,
        )

    def run(seed_: int, neval_: int) -> EvidenceEstimate:
        for attempt in range(2):
            try:
                return once(seed_ + attempt, neval_ * 2**attempt)
            except HsiloopError as exc:
                if "chi-square" not in str(exc):
                    raise
                logger.info(
                    "%s: %s; retrying with %d evaluations per iteration", label, exc, neval_ * 2 ** (attempt + 1)
                )
        return once(seed_ + 2, neval_ * 4)

    first = run(seed, neval)
    if first.details.get("centre_in_support", True):
        return first
    for doubling in range(_OFF_CENTRE_DOUBLINGS + 1):
        second = run(seed + 1000 + 10 * doubling, neval * 2**doubling)
        ok, z = agreement(first, second)
        if ok:
            first.details["replicates_agree"] = True
            return first
        logger.warning(
            "%s: two Vegas runs of %d evaluations per iteration disagree by %.1f combined errors (%.3f, %.3f); %s",
            label,
            neval * 2**doubling,
            z,
            first.log_evidence,
            second.log_evidence,
            "doubling" if doubling < _OFF_CENTRE_DOUBLINGS else "the error is raised to their difference",
        )
        if doubling < _OFF_CENTRE_DOUBLINGS:
            first = run(seed + 2000 + 10 * doubling, neval * 2 ** (doubling + 1))
    second.details["replicates_agree"] = False
    return replace(second, error=max(second.error, abs(second.log_evidence - first.log_evidence)))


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
