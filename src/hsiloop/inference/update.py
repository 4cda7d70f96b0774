"""Bayesian updating of one model, as Figures 2.6–2.7: fit on D1, calibrate on D2, check on D3."""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Annotated, Any, Literal, get_args

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from ..errors import HsiloopError
from ..measurements.frf import Observation
from ..models import ClosedLoop, TransferModel
from ..settings import check_settings
from .body_starts import body_starts
from .diagnostics import Convergence, ParameterSummary, summarize
from .distributions import Distribution, InverseGamma, MultivariateNormal, TruncatedNormal
from .fit import PreliminaryFit, gain_direction, gauss_newton_covariance, occupant_start, preliminary_fit
from .likelihood import ErrorForm, FRFLikelihood
from .metropolis import MCMCResult, metropolis
from .predictive import PredictiveCheck, posterior_predictive
from .prior import JointPrior
from .results import to_inference_data
from .scores import PredictiveScore, heldout_score, loo_score
from .tables import PriorSpec
from .target import Reparameterised, Target
from .tmcmc import TMCMCResult, tmcmc

__all__ = [
    "BETWEEN_HITS",
    "MAX_DECAY_DRIFT",
    "MAX_FIT_MISFIT",
    "UpdateResult",
    "UpdateSettings",
    "calibrate",
    "fit_failure",
    "fit_misfit",
    "restore_update_result",
]

#: Models of the variability between impact tests (see :class:`UpdateSettings`).
BetweenHits = Literal["gain", "gain_and_drift", "none"]
BETWEEN_HITS: tuple[str, ...] = get_args(BetweenHits)

# Constraints of the settings, declared with their fields (see hsiloop.settings).
_Count = Annotated[int, Field(ge=1)]
_Positive = Annotated[float, Field(gt=0)]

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

    ``max_iterations`` caps the iterations per chain when a run that has
    not converged is extended (see :func:`calibrate`); None is 8 times
    ``n_iterations``; an extended run keeps at most ``max_kept`` draws per
    chain (thinned by two each time it would exceed it).

    ``between_hits`` is the model of the variability between impact tests.
    ``"gain"`` (default): every hit has a gain of its own, Normal(1, tau)
    with tau (``gain_scatter``) unknown, half-normal with scale
    ``gain_scatter_scale`` a priori; the gains are integrated out (see
    :class:`FRFLikelihood`), and since scatter can only be learnt from
    several hits, D1's hits join D2's in the calibration (D1 alone still
    gives the preliminary fit and sigma's prior; that fit matches the shape
    of D1's FRF with each hit's gain its own, so that one hit's gain error
    is not taken for noise, see ``free_gain`` of :class:`FRFLikelihood`).
    ``"none"``: the thesis'
    reading, the posterior on D2 alone with every hit the same structure
    (over-confident when hits scatter; for reproducing the thesis).
    ``"gain_and_drift"``: as ``"gain"``, and every hit's frequencies scaled
    by its own 1 + delta, delta ~ Normal(0, kappa) (``frequency_drift``,
    kappa half-normal with scale ``frequency_drift_scale``), and its decay
    rates (every pole's and zero's real part) scaled by its own
    1 + epsilon, epsilon ~ Normal(0, nu) (``decay_drift``, nu half-normal
    with scale ``decay_drift_scale``: the damping's scatter between hits,
    a fraction, as the frequency drift is); see :class:`FRFLikelihood`
    (``decay_form="scale"``) for how the drifts enter.

    Parameters
    ----------
    n_tmcmc : int
        Population of the tempered pilot run.
    n_chains : int
        Metropolis chains.
    n_iterations, burn_in, thin : int
        Length, discarded start and thinning of each chain's first run.
    sigma_alpha : float
        Shape of sigma's Inverse-Gamma prior (the thesis' 10).
    n_start_candidates : int
        Prior draws ranked for the preliminary fit's start.
    n_predictive : int
        Posterior draws of the predictive check.
    reference : {"fit", "prior"}
        Where the pilot's tempering starts (above).
    reference_inflation : float
        Widening of the Gauss–Newton reference around the fit.
    progress : bool
        Show progress bars (stderr).
    between_hits : {"gain", "gain_and_drift", "none"}
        The model of the variability between hits (above).
    gain_scatter_scale, frequency_drift_scale : float
        Scales of the half-normal priors of tau and kappa (fractions).
    decay_drift_scale : float
        Scale of the half-normal prior of nu (a fraction of each decay rate).
        It replaces a scale in rad/s (0.05) of a shift common to every root,
        which cannot serve both a lightly damped empty floor (decay rate
        0.04 rad/s) and a floor with a standing body (2.9 rad/s for the
        occupied mode, 12 rad/s for the body's own poles).
    noise_floor : float
        Independent error added to the records' error correlation (:class:`FRFLikelihood`): 1e-4 to
        1e-3 for records cut while still ringing.
    max_iterations : int, optional
        Cap on the iterations per chain (above).
    max_kept : int
        Most draws kept per chain (above).
    extension_proposal : {"pooled", "fixed"}
        The random-walk proposal of each extension: the within-chain covariance of every draw kept so far
        (averaged over the chains, so chains in separate modes do not widen it), scaled as the first run's
        acceptance-tuned proposal is to that run's own within-chain covariance ("pooled"), or the
        first run's proposal throughout ("fixed", the default: every stored result was made so; see
        benchmarks/README, "Extensions from every kept draw"). Burn-in adapts from windows of
        100 iterations, far shorter than a slowly mixing posterior's autocorrelation; each extension is still a
        fixed kernel, adapted only between extensions.
    """

    n_tmcmc: _Count = 2000
    n_chains: Annotated[int, Field(ge=2)] = 32  # R-hat needs two chains
    n_iterations: _Count = 8000
    burn_in: Annotated[int, Field(ge=0)] = 4000
    thin: _Count = 1
    sigma_alpha: Annotated[float, Field(gt=1)] = 10.0  # sigma's prior mean must exist
    n_start_candidates: _Count = 200
    n_predictive: _Count = 4000
    reference: Literal["fit", "prior"] = "fit"
    reference_inflation: _Positive = 3.0
    progress: bool = False
    between_hits: BetweenHits = "gain"
    gain_scatter_scale: Annotated[float, Field(gt=0, le=0.5)] = 0.1
    frequency_drift_scale: Annotated[float, Field(gt=0, le=0.05)] = 0.005
    decay_drift_scale: Annotated[float, Field(gt=0, le=0.5)] = 0.1
    noise_floor: Annotated[float, Field(ge=0, le=0.1)] = 1e-10
    max_iterations: Annotated[int | None, Field(ge=1)] = None
    max_kept: Annotated[int, Field(ge=200)] = 2000  # the diagnostics need 200 draws per chain
    extension_proposal: Literal["pooled", "fixed"] = "fixed"

    @property
    def iteration_cap(self) -> int:
        """Iterations per chain at most, extensions included."""
        return self.max_iterations if self.max_iterations is not None else 8 * self.n_iterations

    def __post_init__(self) -> None:
        check_settings(self)  # types, bounds and relation_error

    @classmethod
    def relation_error(cls, values: Mapping[str, Any]) -> tuple[str, str] | None:
        """The first relation between settings that ``values`` break (the others at their defaults), or None.

        Parameters
        ----------
        values : mapping
            Some settings by name (each already valid on its own).

        Returns
        -------
        (str, str) or None
            The setting to change and what is wrong with it.
        """
        n_iterations = values.get("n_iterations", cls.n_iterations)
        burn_in = values.get("burn_in", cls.burn_in)
        max_iterations = values.get("max_iterations", cls.max_iterations)
        if max_iterations is not None and max_iterations < n_iterations:
            return "max_iterations", f"must be at least n_iterations ({n_iterations}), received {max_iterations}"
        if burn_in >= n_iterations:
            return "burn_in", f"must be below n_iterations ({n_iterations}), received {burn_in}"
        return None


@dataclass(frozen=True)
class UpdateResult:
    """Everything one calibration produced.

    ``names`` are the sampled parameters (the model's, then sigma). With a
    between-hit model, ``hit_scales`` holds a draw of its scales per kept
    draw, (n_chains, n_kept, n_effects) (the gain scatter tau, then, when
    modelled, the frequency drift kappa and the decay-rate drift nu:
    ``likelihood.effects``), from their conditional posterior (the sampler
    integrates them out); ``summaries`` and ``correlation`` then include
    them, last. ``heldout`` and ``loo`` are the posterior's log scores
    (:mod:`hsiloop.inference.scores`): of the held-out hits (D3), and
    PSIS-LOO on the calibration hits; None where a score could not be
    computed (logged).

    Parameters
    ----------
    model : TransferModel
        The model calibrated.
    names : tuple of str
        The sampled parameters: the model's, then sigma.
    fit : PreliminaryFit
        The preliminary fit on D1.
    prior : JointPrior
        The joint prior the posterior was sampled under (sigma's included).
    tmcmc : TMCMCResult
        The tempered pilot run.
    mcmc : MCMCResult
        The Metropolis chains (in theta), as kept.
    summaries : list of ParameterSummary
        One per sampled parameter (and between-hit scale).
    convergence : Convergence
        The chains' verdict.
    correlation : ndarray
        The posterior correlation matrix.
    predictive : PredictiveCheck
        The check on D3.
    prior_draws : ndarray, shape (n, dim)
        Draws of the prior, for the figures.
    idata_attrs : dict
        Attributes stored with the posterior's InferenceData (seed, sigma's prior, ...).
    likelihood : FRFLikelihood, optional
        The calibration's likelihood.
    hit_scales : ndarray, optional
        The between-hit scales' draws (above).
    heldout, loo : PredictiveScore, optional
        The log scores (above).
    """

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
    hit_scales: NDArray[np.float64] | None = None
    heldout: PredictiveScore | None = None
    loo: PredictiveScore | None = None

    @property
    def idata(self):
        """The ArviZ InferenceData (posterior, sample stats, log-likelihood, prior, observed data) of every kept draw.

        Built on first use and not pickled or checkpointed: its pointwise
        log-likelihood is most of a result's size (50 MB for 128,000 draws at
        50 points), and a study's worker processes carry results by pickle.
        """
        cached = self.__dict__.get("_idata")
        if cached is None:
            cached = self.inference_data()
            object.__setattr__(self, "_idata", cached)
        return cached

    def inference_data(self, max_draws: int | None = None):
        """The ArviZ InferenceData, the kept draws evenly thinned to at most ``max_draws`` in all (None: every one).

        The thinning is the file's only (the posterior attribute
        ``output_stride`` says by how much); the summaries, diagnostics and
        scores of this result come from every kept draw.
        """
        mcmc, scales, stride = self.mcmc, self.hit_scales, 1
        total = mcmc.samples.shape[0] * mcmc.samples.shape[1]
        if max_draws is not None and total > max_draws:
            stride = -(-total // max_draws)
            mcmc = replace(
                mcmc,
                samples=mcmc.samples[:, ::stride],
                log_likelihood=mcmc.log_likelihood[:, ::stride],
                log_prior=mcmc.log_prior[:, ::stride],
                thin=mcmc.thin * stride,
            )
            scales = None if scales is None else scales[:, ::stride]
        return to_inference_data(
            mcmc,
            self.likelihood,
            self.prior_draws,
            attrs={**self.idata_attrs, "output_stride": stride},
            hit_scales=scales,
        )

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

    @property
    def model_names(self) -> tuple[str, ...]:
        """The model's parameters: :attr:`names` without sigma."""
        return tuple(self.model.parameter_names)

    def model_samples(self) -> NDArray[np.float64]:
        """Posterior draws of the model's parameters only, (n, n_model_params)."""
        return self.samples()[:, : self.model.n_params]

    def model_means(self) -> NDArray[np.float64]:
        """Posterior means of the model's parameters."""
        return np.array([self.summary(n).mean for n in self.model_names])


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


#: A preliminary fit whose RMS error exceeds this fraction of the measured FRF's RMS, with its peak
#: away from the measured one (or twice this fraction wherever its peak), is a failed fit.
MAX_FIT_MISFIT = 0.5


def fit_misfit(likelihood: FRFLikelihood, fit: PreliminaryFit) -> float:
    """The fit's RMS error relative to the measured values' RMS (in log units for log-magnitude errors).

    With each hit's gain free (``likelihood.free_gain``) the error is that of
    D1's shape at the nearest level within ``MAX_FREE_GAIN`` of D1's.

    Parameters
    ----------
    likelihood : FRFLikelihood
        The fit's likelihood (D1).
    fit : PreliminaryFit
        The preliminary fit.

    Returns
    -------
    float
    """
    if likelihood.error == "log_magnitude":
        return float(fit.rmse)
    return float(fit.rmse / np.sqrt(np.mean(likelihood.observed**2)))


def fit_failure(likelihood: FRFLikelihood, fit: PreliminaryFit) -> str | None:
    """Why a preliminary fit cannot be passed to the sampler, or None.

    A fit fails when its RMS error exceeds twice :data:`MAX_FIT_MISFIT` of the
    measured FRF's RMS (it explains nothing), or exceeds it while the model's
    largest response lies more than a quarter of the selected lines from the
    measured one (it fits another mode). A model that has the peak in the
    right place but the wrong height (a mass-only occupant) is not a failed
    fit: it is a poor model, for the evidence to rank.

    Parameters
    ----------
    likelihood : FRFLikelihood
        The fit's likelihood (D1).
    fit : PreliminaryFit
        The preliminary fit.

    Returns
    -------
    str or None
        The reason, in words.
    """
    misfit = fit_misfit(likelihood, fit)
    observed = np.abs(np.concatenate([o.values for o in likelihood.observations]))
    model = np.abs(likelihood.model.evaluate(likelihood.observation_s, fit.theta[None, :], check=False)[0])
    gap = abs(int(np.argmax(model)) - int(np.argmax(observed)))
    far = gap > max(2, observed.size // 4)
    if misfit > 2 * MAX_FIT_MISFIT or (misfit > MAX_FIT_MISFIT and far):
        where = f"; its peak is {gap} lines from the measured one" if far else ""
        return (
            f"the preliminary fit on D1 failed: its RMS error is {100 * misfit:.0f} % of the measured FRF's{where}; "
            "the model cannot follow the record from these starts, so it is not passed to the sampler"
        )
    return None


def _prior_transform(spec: PriorSpec, names: Sequence[str]) -> NDArray:
    """The matrix A of theta = start + A z for the preliminary fit.

    A Cholesky factor for correlated (multivariate normal) blocks, the prior
    standard deviations elsewhere.
    """
    index = {n: i for i, n in enumerate(names)}
    a = np.diag(_prior_scales(spec, names))
    for key, dist in spec.blocks.items():
        if isinstance(dist, MultivariateNormal) and not isinstance(key, str):
            rows = [index[k] for k in key]
            cov = dist.covariance
            try:
                chol = np.linalg.cholesky(0.5 * (cov + cov.T))
            except np.linalg.LinAlgError:
                continue
            a[np.ix_(rows, rows)] = chol
    return a


def calibrate(
    model: TransferModel,
    prior: PriorSpec,
    d1: Sequence[Observation] | Observation,
    d2: Sequence[Observation] | Observation,
    d3: Sequence[Observation] | Observation,
    rng: int | np.random.Generator,
    *,
    settings: UpdateSettings | None = None,
    start: NDArray | None = None,
    error: ErrorForm = "magnitude",
    stability: bool = True,
    label: str | None = None,
) -> UpdateResult:
    """Update one model: preliminary fit on D1, posterior on D1 + D2 (D2 alone without the between-hit model), check on D3.

    Parameters
    ----------
    model : TransferModel
        The structure (empty) or the closed loop (occupied).
    prior : PriorSpec
        Priors of the model's parameters (sigma's Inverse-Gamma is added:
        alpha from the settings, beta from the fit on D1).
    d1, d2, d3 : Observation or sequence of Observation
        The preliminary fit's hits, the calibration's and the held-out check's.
    rng : int or numpy.random.Generator
        The randomness of the fit's starts, the chains and the checks (an integer seed is recorded with the
        posterior).
    start : ndarray, optional
        Where the preliminary fit starts. Default: the best of the prior means
        and ``n_start_candidates`` prior draws, and for a two-DOF body also
        starts drawn and searched in its stages' frequencies and damping
        ratios (:mod:`hsiloop.inference.body_starts`).
    error : {"magnitude", "log_magnitude", "complex"}
    stability : bool
        Prior density zero where the model is unstable (Appendix A).
    label : str, optional
        The model's name in log messages (default: its kind).
    settings : UpdateSettings, optional
        The sampler's settings (default: :class:`UpdateSettings`).

    Returns
    -------
    UpdateResult
        The fit, the pilot and the chains, their diagnostics, the check on D3 and the predictive scores.

    Raises
    ------
    HsiloopError
        No prior for a parameter, no valid start, a preliminary fit that misses D1, or no valid draw near the fit.

    Notes
    -----
    The chains run ``settings.n_iterations``, then, until every parameter
    has R-hat <= 1.01, bulk and tail ESS >= 400 and |Geweke z| within its
    bound, are extended (by half their kept length each round, the proposal
    fixed) up to ``settings.max_iterations`` per chain; a result still not
    converged at the cap says so (``convergence.converged`` False).
    """
    settings = settings or UpdateSettings()
    label = label or model.kind
    seed = int(rng) if isinstance(rng, int | np.integer) else None
    rng = np.random.default_rng(rng)
    names = tuple(model.parameter_names)
    missing = [n for n in names if not any(n == k or (not isinstance(k, str) and n in k) for k in prior.blocks)]
    if missing:
        raise HsiloopError(f"calibrate: no prior for {', '.join(missing)}")
    # 1. The three likelihoods: fit (D1), calibration (D1 + D2, or D2 alone), check (D3).
    l1, l2, l3 = _likelihoods(model, d1, d2, d3, settings, error, stability)
    # 2. The preliminary fit on D1, which sets sigma's prior and where the sampling starts.
    base = JointPrior(names, prior.blocks, prior.derived, prior.constraints, model if stability else None)
    fit = _preliminary(model, prior, base, l1, settings, rng, label, start)
    beta = fit.sigma_beta(settings.sigma_alpha)
    logger.info(
        "preliminary fit on D1: rmse %.4g, sigma prior InverseGamma(%g, %.4g)", fit.rmse, settings.sigma_alpha, beta
    )
    # 3. A tempered pilot (TMCMC) from near the fit, then Metropolis chains until converged or at the cap.
    joint = _posterior_prior(model, prior, fit, settings, stability)
    target = Target(joint, l2)
    pilot = _pilot(target, joint, fit, l1, l2, prior, settings, rng)
    sampler, chains = _chains(model, target, joint, pilot, settings, rng)
    # The gain-scatter draws' own stream: extensions do not shift it.
    scatter_rng = np.random.default_rng([seed, 1]) if seed is not None else rng.spawn(1)[0]
    chains, (summaries, convergence, corr), hit_scales = _until_converged(
        sampler, chains, rng, settings, label, l2 if l2.gain_scatter is not None else None, scatter_rng
    )
    chains = _in_theta(sampler, chains)
    if not convergence.converged:
        logger.warning(
            "%s: NOT CONVERGED after %d iterations per chain (the cap, sampler.max_iterations): %s",
            label,
            chains.n_iterations,
            "; ".join(convergence.reasons),
        )
    # 4. The check on D3 and the predictive scores, then the prior's own draws for the figures.
    check = posterior_predictive(
        l3,
        chains.flat(),
        rng,
        n_draws=settings.n_predictive,
        hit_scales=None if hit_scales is None else hit_scales.reshape(-1, hit_scales.shape[2]),
    )
    heldout, loo = _scores(l2, l3, chains, hit_scales, label)
    try:
        prior_draws, prior_note = joint.sample(rng, 2000, max_rounds=50), "joint prior"
    except HsiloopError:
        prior_draws = joint.sample_blocks(rng, 2000)
        prior_note = "block priors only: the constraints leave too little mass for rejection sampling"
    attrs = {
        **({"seed": seed} if seed is not None else {}),
        "tmcmc_log_evidence": pilot.log_evidence,
        "converged": int(convergence.converged),
        "sigma_prior": f"InverseGamma(alpha={settings.sigma_alpha:g}, beta={beta:.6g})",
        "stability_constraint": int(stability),
        "prior_group": prior_note,
        "between_hits": settings.between_hits,
        "calibration_hits": len(l2.observations),
    }
    return UpdateResult(
        model,
        tuple(joint.names),
        fit,
        joint,
        pilot,
        chains,
        summaries,
        convergence,
        corr,
        check,
        prior_draws,
        attrs,
        l2,
        hit_scales,
        heldout,
        loo,
    )


#: Starts refined by the preliminary fit: the best few of the candidates, and more if those miss D1.
FIT_STARTS, FIT_RETRY_STARTS = 3, 10
#: Occupant starts spread log-uniformly over 10**-3..10**4 in magnitude, both signs: a +-1e4 box
#: drawn uniformly never proposes ti ~ 0.04 s.
START_DECADES = (-3.0, 4.0)


def _observations(d: Sequence[Observation] | Observation) -> list[Observation]:
    return list(d) if isinstance(d, (list, tuple)) else [d]  # type: ignore[list-item]


def _start_candidates(
    model: TransferModel, prior: PriorSpec, base: JointPrior, l1: FRFLikelihood, settings: UpdateSettings, rng
) -> NDArray:
    """The prior means, prior draws and, for a closed loop, occupants matched to D1's apparent mass."""
    names = tuple(model.parameter_names)
    means = prior.means(names)
    # Draws of the block priors alone: the stability constraint of a +-1e4
    # controller box can leave too little mass for rejection sampling.
    candidates = np.vstack([means, base.sample_blocks(rng, settings.n_start_candidates)])
    if isinstance(model, ClosedLoop) and model.occupants:
        # Structure at its prior means; occupants matched to the measured apparent mass.
        n_struct = model.structure.n_params
        n_occ = len(names) - n_struct
        magnitude = 10.0 ** rng.uniform(*START_DECADES, size=(4 * settings.n_start_candidates, n_occ))
        spread = np.vstack(
            [candidates[:, n_struct:], magnitude * rng.choice([-1.0, 1.0], size=magnitude.shape), magnitude]
        )
        lo = np.array([_support(prior, n)[0] for n in names[n_struct:]])
        hi = np.array([_support(prior, n)[1] for n in names[n_struct:]])
        spread = spread[np.all((spread >= lo) & (spread <= hi), axis=1)]
        occ = occupant_start(
            model,
            l1.observations[0],
            means[:n_struct],
            spread,
            admissible=lambda theta: np.isfinite(base.log_density(theta)),
        )
        candidates = np.vstack([np.concatenate([means[:n_struct], occ]), candidates])
    return candidates


def _preliminary(
    model: TransferModel,
    prior: PriorSpec,
    base: JointPrior,
    l1: FRFLikelihood,
    settings: UpdateSettings,
    rng: np.random.Generator,
    label: str,
    start: NDArray | None,
) -> PreliminaryFit:
    """The preliminary fit on D1: from ``start``, or from the best-ranked candidates (more if those miss D1)."""
    names = tuple(model.parameter_names)
    transform = _prior_transform(prior, names)
    if start is not None:
        point = np.asarray(start, dtype=float).reshape(-1)
        base.check_point(point)
        fit = preliminary_fit(l1, point, transform, log_prior=base.log_density)
    else:
        candidates = _start_candidates(model, prior, base, l1, settings, rng)
        objective = _objective(l1, base, candidates)
        ok = np.isfinite(objective)
        if not np.any(ok):
            raise HsiloopError("calibrate: neither the prior means nor any prior draw is a valid start; give start=")
        ranked = candidates[ok][np.argsort(objective[ok])]

        def objective_of(f: PreliminaryFit) -> float:
            return float(_objective(l1, base, f.theta[None, :])[0])

        fits = [preliminary_fit(l1, c, transform, log_prior=base.log_density) for c in ranked[:FIT_STARTS]]
        # A two-DOF body's block draws almost never free its upper stage: starts of its own (none otherwise).
        extra = body_starts(model, base, prior.means(names), lambda theta: _objective(l1, base, theta), rng)
        fits += [preliminary_fit(l1, c, transform, log_prior=base.log_density) for c in extra]
        fit = min(fits, key=objective_of)
        if fit_failure(l1, fit) and ranked.shape[0] > FIT_STARTS:  # more starts before giving up
            logger.info(
                "%s: preliminary fit misses D1 by %.0f %%; trying more starts", label, 100 * fit_misfit(l1, fit)
            )
            fits += [
                preliminary_fit(l1, c, transform, log_prior=base.log_density)
                for c in ranked[FIT_STARTS:FIT_RETRY_STARTS]
            ]
            fit = min(fits, key=objective_of)
    failure = fit_failure(l1, fit)
    if failure:
        raise HsiloopError(f"calibrate: {label}: {failure}")
    return fit


def _objective(l1: FRFLikelihood, base: JointPrior, theta: NDArray) -> NDArray:
    """The preliminary fit's objective n/2 ln MSE - ln prior for a batch; inf where invalid or without density."""
    out = np.full(theta.shape[0], np.inf)
    log_prior = base.log_density(theta)
    ok = np.isfinite(log_prior) & l1.valid(theta)
    if np.any(ok):
        r = l1.residuals(theta[ok])
        with np.errstate(divide="ignore", invalid="ignore"):
            out[ok] = 0.5 * l1.n_points * np.log(np.mean(r * r, axis=1)) - log_prior[ok]
    out[~np.isfinite(out)] = np.inf
    return out


def _pilot(
    target: Target,
    joint: JointPrior,
    fit: PreliminaryFit,
    l1: FRFLikelihood,
    l2: FRFLikelihood,
    prior: PriorSpec,
    settings: UpdateSettings,
    rng: np.random.Generator,
) -> TMCMCResult:
    """The tempered pilot run: from a broad Gaussian around the fit (``reference = "fit"``) or from the prior."""
    if settings.reference != "fit":
        return tmcmc(target, rng, n_samples=settings.n_tmcmc, progress=settings.progress)
    names = tuple(l2.model.parameter_names)
    error_priors = {"sigma": joint.blocks["sigma"]}
    # A fit on the edge of a thin stable region (a PD controller's) may need the reference narrower.
    base_cov = gauss_newton_covariance(l2, fit.theta, fit.rmse, _prior_scales(prior, names))
    if l2.gain_scatter is not None:  # the hits' common gain is known only to about the scatter's size
        direction = gain_direction(l1, fit.theta)
        base_cov = base_cov + settings.gain_scatter_scale**2 * np.outer(direction, direction)
    at_fit = _best_at_fit(target, fit)
    lost: str | None = None
    for shrink in 10.0 ** -np.arange(0, 11, 0.5):
        cov = base_cov * (settings.reference_inflation * shrink) ** 2
        blocks: dict[str | tuple[str, ...], Distribution] = {tuple(names): MultivariateNormal(fit.theta, cov)}
        reference = JointPrior((*names, *error_priors), {**blocks, **error_priors})
        try:
            pilot = tmcmc(target, rng, n_samples=settings.n_tmcmc, reference=reference, progress=settings.progress)
        except HsiloopError:
            logger.info("tmcmc: no valid draw from the reference at %g x its width; narrowing", shrink)
            continue
        lost = _pilot_lost(pilot, at_fit)
        if lost is None:
            return pilot
        logger.info("tmcmc at %g x the reference's width %s; narrowing", shrink, lost)
    if lost is not None:
        raise HsiloopError(f"calibrate: the tempered pilot {lost}, at every width of its reference")
    raise HsiloopError("calibrate: no valid draw near the preliminary fit; the model may be unstable there")


#: A pilot whose best draw lies this far (nats, plus one per parameter) below the preliminary fit has lost the
#: posterior's mode; one with fewer distinct draws than this share of its population has collapsed.
PILOT_LOST_MARGIN, PILOT_MIN_DISTINCT = 10.0, 0.1


def _best_at_fit(target: Target, fit: PreliminaryFit) -> float:
    """The log posterior at the preliminary fit, sigma profiled over a factor of four around the fit's rmse."""
    sigma = fit.rmse * np.geomspace(0.25, 4.0, 17)
    rows = np.column_stack([np.tile(fit.theta, (sigma.size, 1)), sigma])
    if rows.shape[1] != len(target.names):
        return -np.inf  # more error parameters than sigma: no profile, no check
    lp, ll = target.evaluate(rows)
    values = lp + ll
    return float(np.max(values[np.isfinite(values)])) if np.any(np.isfinite(values)) else -np.inf


def _pilot_lost(pilot: TMCMCResult, at_fit: float) -> str | None:
    """Why a pilot cannot start the chains (collapsed, or far below the fit), or None.

    Measured: a PID of configuration A whose population collapsed onto one
    draw 8.4e6 nats below the fit (its chains then mixed in a basin of no
    occupant action and sigma 250 times the noise, R-hat 1.22); a rounding
    change of 1e-16 in the whitening decided it.
    """
    distinct = np.unique(pilot.samples, axis=0).shape[0]
    if distinct < PILOT_MIN_DISTINCT * pilot.samples.shape[0]:
        return f"collapsed onto {distinct} distinct draws of {pilot.samples.shape[0]}"
    best = float(np.max(pilot.log_prior + pilot.log_likelihood))
    if best < at_fit - PILOT_LOST_MARGIN - pilot.samples.shape[1]:
        return f"lost the mode: its best draw {best:.6g} against {at_fit:.6g} at the preliminary fit"
    return None


def _chains(
    model: TransferModel,
    target: Target,
    joint: JointPrior,
    pilot: TMCMCResult,
    settings: UpdateSettings,
    rng: np.random.Generator,
) -> tuple[Reparameterised, MCMCResult]:
    """The first Metropolis run: chains started at pilot draws, the proposal scaled from the pilot's covariance."""
    picks = rng.choice(pilot.samples.shape[0], settings.n_chains, replace=pilot.samples.shape[0] < settings.n_chains)
    dim = len(joint.names)
    # Integral times are sampled as 1 / ti, where a PID's ridge is straight (see Reparameterised).
    sampler = Reparameterised(target, [i for i, n in enumerate(joint.names) if n in _reciprocal_names(model)])
    pilot_u = sampler.to_u(pilot.samples)
    cov = np.cov(pilot_u, rowvar=False).reshape(dim, dim) * 2.38**2 / dim
    chains = metropolis(
        sampler,
        pilot_u[picks],
        rng,
        n_iterations=settings.n_iterations,
        burn_in=settings.burn_in,
        thin=settings.thin,
        proposal_covariance=cov,
        progress=settings.progress,
    )
    return sampler, chains


#: Upper bound of the decay-rate drift nu (a fraction): each hit's decay rates are scaled by 1 + epsilon,
#: epsilon ~ Normal(0, nu), and must stay positive.
MAX_DECAY_DRIFT = 0.9


def _likelihoods(
    model: TransferModel, d1, d2, d3, settings: UpdateSettings, error: ErrorForm, stability: bool
) -> tuple[FRFLikelihood, FRFLikelihood, FRFLikelihood]:
    """The likelihoods of the fit (D1), the calibration (D1 + D2, or D2 without a between-hit model) and the check (D3)."""
    d1, d2, d3 = (_observations(d) for d in (d1, d2, d3))
    scatter = TruncatedNormal(0.0, settings.gain_scatter_scale, 0.0, 0.5) if settings.between_hits != "none" else None
    frequency_drift = decay_drift = None
    if settings.between_hits == "gain_and_drift":
        frequency_drift = TruncatedNormal(0.0, settings.frequency_drift_scale, 0.0, 10 * settings.frequency_drift_scale)
        decay_drift = TruncatedNormal(
            0.0, settings.decay_drift_scale, 0.0, min(10 * settings.decay_drift_scale, MAX_DECAY_DRIFT)
        )
    # With the stability constraint in the prior the likelihood need not test it again. With a
    # between-hit model D1's gain is its own, not the structure's: the fit matches D1's shape.
    floor = settings.noise_floor
    l1 = FRFLikelihood(model, d1, error, require_stable=True, free_gain=scatter is not None, noise_floor=floor)
    l2 = FRFLikelihood(
        model,
        d1 + d2 if scatter is not None else d2,
        error,
        require_stable=not stability,
        gain_scatter=scatter,
        frequency_drift=frequency_drift,
        decay_drift=decay_drift,
        noise_floor=floor,
    )
    l3 = FRFLikelihood(
        model,
        d3,
        error,
        require_stable=True,
        gain_scatter=scatter,
        frequency_drift=frequency_drift,
        decay_drift=decay_drift,
        noise_floor=floor,
    )
    return l1, l2, l3


def _posterior_prior(
    model: TransferModel, prior: PriorSpec, fit: PreliminaryFit, settings: UpdateSettings, stability: bool
) -> JointPrior:
    """The joint prior the posterior is sampled under: the model's priors and sigma's Inverse-Gamma from the fit on D1."""
    names = tuple(model.parameter_names)
    error_priors: dict = {"sigma": InverseGamma(settings.sigma_alpha, fit.sigma_beta(settings.sigma_alpha))}
    return JointPrior(
        (*names, *error_priors),
        {**prior.blocks, **error_priors},
        prior.derived,
        prior.constraints,
        model if stability else None,
    )


def restore_update_result(
    result: UpdateResult,
    model: TransferModel,
    prior: PriorSpec,
    d1,
    d2,
    d3,
    *,
    settings: UpdateSettings | None = None,
    error: ErrorForm = "magnitude",
    stability: bool = True,
) -> UpdateResult:
    """A calibration's result read back from data (a checkpoint) with its model, joint prior and likelihood rebuilt.

    The arguments are those :func:`calibrate` was given; the joint prior takes
    sigma's Inverse-Gamma from the stored fit, as the calibration did.

    Parameters
    ----------
    result : UpdateResult
        The stored result (model, prior and likelihood not yet attached).
    model, prior, d1, d2, d3, settings, error, stability
        As given to :func:`calibrate`.

    Returns
    -------
    UpdateResult
        The result with its model, joint prior and likelihood.

    Raises
    ------
    HsiloopError
        The stored result's parameters are not the model's (a checkpoint of another model).
    """
    settings = settings or UpdateSettings()
    expected = (*model.parameter_names, "sigma")
    if tuple(result.names) != expected or tuple(result.mcmc.names) != expected:
        raise HsiloopError(
            f"the stored result has parameters {', '.join(result.names)}; the model has {', '.join(expected)}"
        )
    if result.mcmc.samples.ndim != 3 or result.mcmc.samples.shape[2] != len(expected):
        raise HsiloopError(
            f"the stored samples have shape {result.mcmc.samples.shape}; expected (chains, draws, {len(expected)})"
        )
    _, l2, _ = _likelihoods(model, d1, d2, d3, settings, error, stability)
    return replace(
        result, model=model, prior=_posterior_prior(model, prior, result.fit, settings, stability), likelihood=l2
    )


#: Draws the predictive scores average over at most (PSIS-LOO's Pareto-k estimates are stable well below).
MAX_SCORE_DRAWS = 8000


def _scores(
    l2: FRFLikelihood, l3: FRFLikelihood, chains: MCMCResult, hit_scales: NDArray | None, label: str
) -> tuple[PredictiveScore | None, PredictiveScore | None]:
    """The held-out log score of D3 and PSIS-LOO on the calibration hits, on evenly thinned kept draws."""
    stride = max(1, -(-chains.n_chains * chains.samples.shape[1] // MAX_SCORE_DRAWS))
    draws = chains.samples[:, ::stride]
    tau = None if hit_scales is None else hit_scales[:, ::stride]
    flat, tau_flat = draws.reshape(-1, draws.shape[2]), None if tau is None else tau.reshape(-1, tau.shape[2])
    heldout = loo = None
    try:
        heldout = heldout_score(l3, flat, hit_scales=tau_flat)
        loo = loo_score(l2.pointwise(flat, tau_flat).reshape(draws.shape[0], draws.shape[1], l2.n_points))
    except HsiloopError as exc:
        logger.warning("%s: predictive scores not computed: %s", label, exc)
    return heldout, loo


def _joined(first: MCMCResult, more: MCMCResult) -> MCMCResult:
    """Two consecutive runs of the same chains as one."""
    n1, n2 = first.samples.shape[1], more.samples.shape[1]
    return MCMCResult(
        first.names,
        np.concatenate([first.samples, more.samples], axis=1),
        np.concatenate([first.log_likelihood, more.log_likelihood], axis=1),
        np.concatenate([first.log_prior, more.log_prior], axis=1),
        (first.acceptance_rate * n1 + more.acceptance_rate * n2) / (n1 + n2),
        first.n_iterations + more.n_iterations,
        first.burn_in,
        first.thin,
        first.n_evaluations + more.n_evaluations,
        first.wall_time_s + more.wall_time_s,
        more.proposal_covariance,
    )


def _thinned(chains: MCMCResult, max_kept: int, tau: NDArray | None = None) -> tuple[MCMCResult, NDArray | None]:
    """Every second kept draw, thin doubled, until at most ``max_kept`` per chain (memory stays bounded).

    The draws' hit scales ``tau`` (n_chains, n_kept, n_effects), if any, are thinned with them.
    """
    while chains.samples.shape[1] > max_kept:
        chains = replace(
            chains,
            samples=chains.samples[:, 1::2],
            log_likelihood=chains.log_likelihood[:, 1::2],
            log_prior=chains.log_prior[:, 1::2],
            thin=2 * chains.thin,
        )
        tau = None if tau is None else tau[:, 1::2]
    return chains, tau


def _dropped_first_half(chains: MCMCResult, tau: NDArray | None = None) -> tuple[MCMCResult, NDArray | None]:
    """The chains (and their draws' hit scales, if any) with the first half of their kept draws counted as burn-in."""
    half = chains.samples.shape[1] // 2
    return replace(
        chains,
        samples=chains.samples[:, half:],
        log_likelihood=chains.log_likelihood[:, half:],
        log_prior=chains.log_prior[:, half:],
        burn_in=chains.burn_in + half * chains.thin,
    ), (None if tau is None else tau[:, half:])


def _reciprocal_names(model: TransferModel) -> set[str]:
    """Composed names of the integral times (``occupant1.ti``), sampled as reciprocals."""
    return {n for n in model.parameter_names if n.rsplit(".", 1)[-1] == "ti"}


def _in_theta(sampler: Reparameterised, chains: MCMCResult) -> MCMCResult:
    """Chains run in the sampler's coordinates, as draws of theta (log prior without the Jacobian)."""
    if not sampler.columns.size:
        return chains
    flat = chains.flat()
    jac = sampler.log_jacobian(flat).reshape(chains.log_prior.shape)
    return replace(chains, samples=sampler.to_theta(chains.samples), log_prior=chains.log_prior - jac)


def _scale_draws(
    chains: MCMCResult, likelihood: FRFLikelihood | None, rng: np.random.Generator, sampler: Reparameterised
) -> NDArray | None:
    """One draw of the hits' scales per kept draw (n_chains, n_kept, n_effects), or None without a between-hit model."""
    if likelihood is None:
        return None
    flat = _in_theta(sampler, chains).flat()
    return likelihood.scatter_draws(rng, flat).reshape(*chains.samples.shape[:2], len(likelihood.effects))


def _verdict(chains: MCMCResult, tau: NDArray | None, effects: tuple[str, ...], sampler: Reparameterised):
    """Summaries, convergence and correlation of the chains (in theta), with the hits' scales ``tau`` if any."""
    chains = _in_theta(sampler, chains)
    if tau is None:
        return summarize(chains.samples, chains.names)
    return summarize(np.concatenate([chains.samples, tau], axis=2), (*chains.names, *effects))


def _until_converged(
    target: Reparameterised,
    chains: MCMCResult,
    rng: np.random.Generator,
    settings: UpdateSettings,
    label: str,
    scatter: FRFLikelihood | None,
    scatter_rng: np.random.Generator,
) -> tuple[MCMCResult, tuple, NDArray | None]:
    """Extend the chains by half their kept length at a time until converged or at ``settings.iteration_cap``.

    After each extension the draws are judged whole and, if the early part
    still drifts (Geweke), with their first half counted as burn-in; the
    first verdict that converges is kept, else the whole. With a gain
    scatter between hits, its draws (one per kept draw) are judged too; each
    kept draw's scales are drawn once, when the draw is made, and kept with it.
    """
    cap = settings.iteration_cap
    effects = scatter.effects if scatter is not None else ()
    ratio = _tuned_ratio(chains) if settings.extension_proposal == "pooled" else None
    chains, _ = _thinned(chains, settings.max_kept)
    tau = _scale_draws(chains, scatter, scatter_rng, target)
    verdict = _verdict(chains, tau, effects, target)
    while not verdict[1].converged and chains.n_iterations < cap:
        # Half again the kept length: R-hat just above 1.01 rarely needs the length doubled.
        extra = min(max(chains.samples.shape[1] * chains.thin // 2, 1), cap - chains.n_iterations)
        logger.info(
            "%s: not converged at %d iterations (%s); extending by %d",
            label,
            chains.n_iterations,
            "; ".join(verdict[1].reasons),
            extra,
        )
        more = metropolis(
            target,
            chains.samples[:, -1],
            rng,
            n_iterations=extra,
            burn_in=0,
            thin=chains.thin,
            proposal_covariance=_extension_proposal(chains, ratio),
            adapt=False,
            progress=settings.progress,
        )
        more_tau = _scale_draws(more, scatter, scatter_rng, target)
        joined_tau = None if tau is None or more_tau is None else np.concatenate([tau, more_tau], axis=1)
        chains, tau = _thinned(_joined(chains, more), settings.max_kept, joined_tau)
        verdict = _verdict(chains, tau, effects, target)
        if not verdict[1].converged:
            trimmed, trimmed_tau = _dropped_first_half(chains, tau)
            trimmed_verdict = _verdict(trimmed, trimmed_tau, effects, target)
            if trimmed_verdict[1].converged:
                chains, verdict, tau = trimmed, trimmed_verdict, trimmed_tau
    return chains, verdict, tau


def _within_chains(chains: MCMCResult) -> NDArray:
    """The chains' own covariances, averaged: chains in separate modes do not widen it as the pooled one would."""
    samples = chains.samples
    centred = samples - samples.mean(axis=1, keepdims=True)
    return np.einsum("cni,cnj->ij", centred, centred) / (samples.shape[0] * (samples.shape[1] - 1))


def _tuned_ratio(chains: MCMCResult) -> float | None:
    """How the first run's tuned proposal compares with 2.38**2 / d times its chains' covariance (None: cannot tell)."""
    dim = chains.samples.shape[-1]
    optimal = _within_chains(chains) * 2.38**2 / dim
    try:
        ratio = float(np.trace(np.linalg.solve(optimal, chains.proposal_covariance)) / dim)
    except np.linalg.LinAlgError:
        return None
    return ratio if np.isfinite(ratio) and ratio > 0 else None


def _extension_proposal(chains: MCMCResult, ratio: float | None) -> NDArray:
    """The next extension's proposal: from every kept draw if ``ratio`` is given (``"pooled"``), else the first run's."""
    if ratio is None:
        return chains.proposal_covariance
    dim = chains.samples.shape[-1]
    pooled = _within_chains(chains) * 2.38**2 / dim * ratio
    if not (np.all(np.isfinite(pooled)) and np.all(np.diag(pooled) > 0)):
        return chains.proposal_covariance
    return pooled


def structure_prior_from(result: UpdateResult, *, correlated: bool = True) -> PriorSpec:
    """The structure's posterior as the next step's prior (eq. 2.11, Table 4.2), moment-matched.

    Parameters
    ----------
    result : UpdateResult
        The empty structure's calibration.
    correlated : bool
        One MultivariateNormal over the structure's parameters (keeps the k–m correlation) instead of independent Normals.

    Returns
    -------
    PriorSpec
    """
    from .prior import posterior_to_prior

    names = list(result.model_names)
    samples = result.samples()
    blocks = posterior_to_prior({n: samples[:, i] for i, n in enumerate(result.names)}, names, correlated=correlated)
    kind = (
        "correlated Normal" if correlated and isinstance(next(iter(blocks.values())), MultivariateNormal) else "Normal"
    )
    return PriorSpec(blocks, description=f"structure posterior as prior ({kind}, moment-matched)")


__all__.append("structure_prior_from")
