"""Bayesian updating of one model, as Figures 2.6–2.7: fit on D1, calibrate on D2, check on D3."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..errors import HsiloopError
from ..measurements.frf import Observation
from ..models import TransferModel
from .diagnostics import Convergence, ParameterSummary, summarize
from .distributions import InverseGamma, MultivariateNormal
from .fit import PreliminaryFit, gauss_newton_covariance, occupant_start, preliminary_fit
from .likelihood import ErrorForm, FRFLikelihood
from .metropolis import MCMCResult, metropolis
from .predictive import PredictiveCheck, posterior_predictive
from .prior import JointPrior
from .results import to_inference_data
from .tables import PriorSpec
from .target import Target
from .tmcmc import TMCMCResult, tmcmc

__all__ = ["UpdateSettings", "UpdateResult", "calibrate"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class UpdateSettings:
    """Sampler settings of one calibration.

    The thesis drew 1,000,000 samples with 500,000 burn-in; ``n_chains=100,
    n_iterations=10_000, burn_in=5_000`` is that scale. ``reference="fit"``
    starts transitional MCMC from a Gaussian around the preliminary fit
    (Gauss–Newton covariance, standard deviations inflated by
    ``reference_inflation``) instead of the prior; ``"prior"`` is the
    textbook start, hopeless for Table 4.3's +-1e4 controller priors.
    """

    n_tmcmc: int = 2000
    n_chains: int = 32
    n_iterations: int = 8000
    burn_in: int = 4000
    thin: int = 1
    sigma_alpha: float = 10.0
    n_start_candidates: int = 200
    n_predictive: int = 4000
    reference: str = "fit"
    reference_inflation: float = 3.0
    progress: bool = False


@dataclass(frozen=True)
class UpdateResult:
    """Everything one calibration produced."""

    model: TransferModel
    names: tuple[str, ...]
    fit: PreliminaryFit
    prior: JointPrior
    tmcmc: TMCMCResult
    mcmc: MCMCResult
    summaries: list[ParameterSummary]
    convergence: Convergence
    correlation: NDArray[np.float64]
    predictive: PredictiveCheck
    prior_draws: NDArray[np.float64]
    idata_attrs: dict
    likelihood: FRFLikelihood | None = None

    @property
    def idata(self):
        """The ArviZ InferenceData (posterior, sample stats, log-likelihood, prior, observed data).

        Built on first use and not pickled: its pointwise log-likelihood is most
        of a result's size (50 MB for 128,000 draws at 50 points), and a
        study's checkpoints and worker processes carry results by pickle.
        """
        cached = self.__dict__.get("_idata")
        if cached is None:
            cached = to_inference_data(self.mcmc, self.likelihood, self.prior_draws, attrs=self.idata_attrs)
            object.__setattr__(self, "_idata", cached)
        return cached

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state.pop("_idata", None)
        return state

    def summary(self, name: str) -> ParameterSummary:
        """The summary of one parameter."""
        for s in self.summaries:
            if s.name == name:
                return s
        raise HsiloopError(f"UpdateResult: no parameter '{name}'; parameters are {', '.join(self.names)}")

    def samples(self) -> NDArray[np.float64]:
        """All kept posterior draws, (n, dim)."""
        return self.mcmc.flat()


def _support(spec: PriorSpec, name: str) -> tuple[float, float]:
    for key, dist in spec.blocks.items():
        keys = (key,) if isinstance(key, str) else key
        if name in keys:
            lo, hi = dist.support
            i = keys.index(name)
            return float(lo[i]), float(hi[i])
    raise HsiloopError(f"calibrate: no prior for {name}")


def _prior_scales(spec: PriorSpec, names: Sequence[str]) -> NDArray:
    scales = {}
    for key, dist in spec.blocks.items():
        keys = (key,) if isinstance(key, str) else key
        for k, s in zip(keys, np.atleast_1d(dist.std)):
            scales[k] = float(s) if np.isfinite(s) and s > 0 else 1.0
    return np.array([scales[n] for n in names])


def calibrate(
    model: TransferModel,
    prior: PriorSpec,
    d1: Sequence[Observation] | Observation,
    d2: Sequence[Observation] | Observation,
    d3: Sequence[Observation] | Observation,
    seed: int,
    *,
    settings: UpdateSettings | None = None,
    start: NDArray | None = None,
    error: ErrorForm = "magnitude",
    stability: bool = True,
) -> UpdateResult:
    """Update one model: preliminary fit on D1, posterior on D2, predictive check on D3.

    Parameters
    ----------
    model : TransferModel
        The structure (empty) or the closed loop (occupied).
    prior : PriorSpec
        Priors of the model's parameters (sigma's Inverse-Gamma is added:
        alpha from the settings, beta from the fit on D1).
    d1, d2, d3 : Observation or sequence of Observation
    seed : int
    start : ndarray, optional
        Where the preliminary fit starts. Default: the best of the prior means
        and ``n_start_candidates`` prior draws.
    error : {"magnitude", "log_magnitude", "complex"}
    stability : bool
        Prior density zero where the model is unstable (Appendix A).
    """
    settings = settings or UpdateSettings()
    rng = np.random.default_rng(seed)
    names = tuple(model.parameter_names)
    missing = [n for n in names if not any(n == k or (not isinstance(k, str) and n in k) for k in prior.blocks)]
    if missing:
        raise HsiloopError(f"calibrate: no prior for {', '.join(missing)}")
    # With the stability constraint in the prior the likelihood need not test it again.
    l1 = FRFLikelihood(model, d1, error, require_stable=True)
    l2 = FRFLikelihood(model, d2, error, require_stable=not stability)
    l3 = FRFLikelihood(model, d3, error, require_stable=True)
    scale = _prior_scales(prior, names)
    base = JointPrior(names, prior.blocks, prior.derived, prior.constraints, model if stability else None)
    if start is None:
        means = prior.means(names)
        # Draws of the block priors alone: the stability constraint of a +-1e4
        # controller box can leave too little mass for rejection sampling.
        candidates = np.vstack([means, base.sample_blocks(rng, settings.n_start_candidates)])
        occupants = getattr(model, "occupants", None)
        if occupants:
            # Structure at its prior means; occupants matched to the measured apparent mass.
            n_struct = model.structure.n_params
            first = d1[0] if isinstance(d1, (list, tuple)) else d1
            # Magnitudes spread log-uniformly over 1e-3..1e4 with both signs, inside the
            # block supports: a +-1e4 box drawn uniformly never proposes ti ~ 0.04 s.
            n_occ = len(names) - n_struct
            magnitude = 10.0 ** rng.uniform(-3, 4, size=(4 * settings.n_start_candidates, n_occ))
            spread = np.vstack([candidates[:, n_struct:], magnitude * rng.choice([-1.0, 1.0], size=magnitude.shape),
                                magnitude])
            lo = np.array([_support(prior, n)[0] for n in names[n_struct:]])
            hi = np.array([_support(prior, n)[1] for n in names[n_struct:]])
            spread = spread[np.all((spread >= lo) & (spread <= hi), axis=1)]
            occ = occupant_start(model, first, means[:n_struct], spread)
            candidates = np.vstack([np.concatenate([means[:n_struct], occ]), candidates])
        ok = np.isfinite(base.log_density(candidates)) & l1.valid(candidates)
        if not np.any(ok):
            raise HsiloopError("calibrate: neither the prior means nor any prior draw is a valid start; give start=")
        r = l1.residuals(candidates[ok])
        objective = 0.5 * l1.n_points * np.log(np.mean(r * r, axis=1)) - base.log_density(candidates[ok])
        ranked = candidates[ok][np.argsort(objective)]
        fits = [preliminary_fit(l1, c, scale, log_prior=base.log_density) for c in ranked[:2]]
        fit = min(fits, key=lambda f: 0.5 * l1.n_points * np.log(f.mse) - base.log_density(f.theta[None, :])[0])
    else:
        start = np.asarray(start, dtype=float).reshape(-1)
        base.check_point(start)
        fit = preliminary_fit(l1, start, scale, log_prior=base.log_density)
    beta = fit.sigma_beta(settings.sigma_alpha)
    logger.info("preliminary fit on D1: rmse %.4g, sigma prior InverseGamma(%g, %.4g)", fit.rmse, settings.sigma_alpha, beta)
    joint = JointPrior(
        (*names, "sigma"), {**prior.blocks, "sigma": InverseGamma(settings.sigma_alpha, beta)}, prior.derived,
        prior.constraints, model if stability else None,
    )
    target = Target(joint, l2)
    if settings.reference == "fit":
        # Start the tempering from a broad Gaussian around the fit (see tmcmc). A fit
        # on the edge of a thin stable region (a PD controller's) may need it narrower.
        base_cov = gauss_newton_covariance(l2, fit.theta, fit.rmse, scale)
        for shrink in 10.0 ** -np.arange(0, 11, 0.5):
            cov = base_cov * (settings.reference_inflation * shrink) ** 2
            reference = JointPrior((*names, "sigma"), {tuple(names): MultivariateNormal(fit.theta, cov),
                                                        "sigma": InverseGamma(settings.sigma_alpha, beta)})
            try:
                pilot = tmcmc(target, rng, n_samples=settings.n_tmcmc, reference=reference, progress=settings.progress)
                break
            except HsiloopError:
                logger.info("tmcmc: no valid draw from the reference at %g x its width; narrowing", shrink)
        else:
            raise HsiloopError("calibrate: no valid draw near the preliminary fit; the model may be unstable there")
    else:
        pilot = tmcmc(target, rng, n_samples=settings.n_tmcmc, progress=settings.progress)
    picks = rng.choice(pilot.samples.shape[0], settings.n_chains, replace=pilot.samples.shape[0] < settings.n_chains)
    dim = len(joint.names)
    cov = np.cov(pilot.samples, rowvar=False).reshape(dim, dim) * 2.38**2 / dim
    chains = metropolis(
        target, pilot.samples[picks], rng, n_iterations=settings.n_iterations, burn_in=settings.burn_in,
        thin=settings.thin, proposal_covariance=cov, progress=settings.progress,
    )
    summaries, convergence, corr = summarize(chains.samples, chains.names)
    if not convergence.converged:
        logger.warning("NOT CONVERGED (%s): %s", model.kind, "; ".join(convergence.reasons))
    check = posterior_predictive(l3, chains.flat(), rng, n_draws=settings.n_predictive)
    try:
        prior_draws, prior_note = joint.sample(rng, 2000, max_rounds=50), "joint prior"
    except HsiloopError:
        prior_draws = joint.sample_blocks(rng, 2000)
        prior_note = "block priors only: the constraints leave too little mass for rejection sampling"
    attrs = {"seed": int(seed), "tmcmc_log_evidence": pilot.log_evidence, "converged": int(convergence.converged),
             "sigma_prior": f"InverseGamma(alpha={settings.sigma_alpha:g}, beta={beta:.6g})",
             "stability_constraint": int(stability), "prior_group": prior_note}
    return UpdateResult(model, joint.names, fit, joint, pilot, chains, summaries, convergence, corr, check, prior_draws,
                        attrs, l2)


def structure_prior_from(result: UpdateResult, *, correlated: bool = True) -> PriorSpec:
    """The structure's posterior as the next step's prior (eq. 2.11, Table 4.2), moment-matched."""
    from .prior import posterior_to_prior

    names = [n for n in result.names if n != "sigma"]
    samples = result.samples()
    blocks = posterior_to_prior({n: samples[:, i] for i, n in enumerate(result.names)}, names, correlated=correlated)
    kind = "correlated Normal" if correlated and isinstance(next(iter(blocks.values())), MultivariateNormal) else "Normal"
    return PriorSpec(blocks, description=f"structure posterior as prior ({kind}, moment-matched)")


__all__.append("structure_prior_from")
