"""Model evidence by transitional MCMC, the second, independent method.

Each run starts its tempering path from a heavy-tailed fit to the posterior
(see :func:`hsiloop.inference.tmcmc`); the error is taken from the spread of
``n_runs`` independent runs, because the per-run formula ignores the
dependence the MCMC moves create and underestimates it several times (both
are reported).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..errors import HsiloopError
from ..inference.target import Target
from ..inference.tmcmc import tmcmc
from .estimate import EvidenceEstimate, check_normalisation, normalised_estimate
from .vegas_integration import GaussianMap

__all__ = ["tmcmc_evidence"]


def tmcmc_evidence(
    target: Target,
    posterior_samples: NDArray,
    rng: int | np.random.Generator,
    *,
    n_runs: int = 5,
    n_samples: int = 2000,
    normalisation: str = "renormalised",
    inflate: float = 2.0,
    dof: float = 4.0,
    n_prior_mass: int = 200_000,
    prior_mass: tuple[float, float] | None = None,
) -> EvidenceEstimate:
    """Log Z as the mean of ``n_runs`` transitional-MCMC runs, with the error of that mean.

    ``prior_mass`` (log mass, error), when given, is the prior's mass computed
    already; see :func:`~hsiloop.evidence.vegas_integration.vegas_evidence`.

    Parameters
    ----------
    target : Target
        The prior and likelihood.
    posterior_samples : ndarray, shape (n, dim)
        Draws that fix the reference distribution the tempering starts from.
    rng : int or numpy.random.Generator
        Randomness of the runs.
    n_runs : int
        Independent runs (at least two: their spread is the error).
    n_samples : int
        Population of each run.
    normalisation : {"renormalised", "thesis"}
        The reading reported.
    inflate, dof : float
        The reference's widening and Student-t tail.
    n_prior_mass : int
        Draws of the prior-mass estimate.
    prior_mass : (float, float), optional
        The prior's log mass and its error, computed already.

    Returns
    -------
    EvidenceEstimate
    """
    if not (isinstance(n_runs, (int, np.integer)) and n_runs >= 2):
        raise HsiloopError(f"tmcmc_evidence: n_runs must be an integer >= 2, received {n_runs!r}")
    check_normalisation(normalisation)
    rng = np.random.default_rng(rng)
    reference = GaussianMap.from_samples(posterior_samples, inflate=inflate, dof=dof)
    evaluations0 = target.n_evaluations
    runs = [tmcmc(target, rng, n_samples=n_samples, reference=reference) for _ in range(n_runs)]
    values = np.array([r.log_evidence for r in runs])
    formula = float(np.mean([r.log_evidence_error for r in runs]))
    spread = float(values.std(ddof=1))
    return normalised_estimate(
        "tmcmc",
        float(values.mean()),
        spread / np.sqrt(n_runs),
        target.prior,
        normalisation,
        rng,
        n_prior_mass,
        target.n_evaluations - evaluations0,
        {
            "n_runs": int(n_runs),
            "run_sd": spread,
            "per_run_formula_error": formula,
            "runs": values.tolist(),
            "n_stages_mean": float(np.mean([len(r.betas) - 1 for r in runs])),
        },
        prior_mass=prior_mass,
    )
