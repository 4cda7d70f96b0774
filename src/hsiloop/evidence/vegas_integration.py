"""Model evidence by Vegas Monte Carlo integration (thesis chapter 2.3, 4.2), in log space.

The evidence Z = ∫ L(theta) p(theta) dtheta of an FRF model is tiny (1e-17 to
1e-40 in Table 4.11) and its integrand is a narrow peak in a prior box up to
1e4 times wider (Table 4.3). Both are handled by a change of variables: the
unit cube is mapped onto the parameter space through a heavy-tailed
(Student-t) approximation q of the posterior, fitted to posterior samples,

    Z = ∫_[0,1]^d  L(theta(u)) p(theta(u)) / q(theta(u)) du,

and Vegas adapts its grid to what is left. The integrand is scaled by
exp(-c), c near the maximum of log(L p / q), and c is added back to log Z.
Points outside the prior's support or unstable give 0, never nan. The
adaptation iterations are discarded; the estimate is the mean of
``n_repeats`` independent iterations on the frozen grid (the thesis' "mean of
20 independent iterations"), with their coefficient of variation, and a
result whose chi-square Q is below 0.05 is refused.
"""

from __future__ import annotations

import logging

import numpy as np
from numpy.typing import NDArray
from scipy import special

from ..errors import HsiloopError
from ..inference.target import Target
from .estimate import EvidenceEstimate, check_normalisation, normalised_estimate

__all__ = ["GaussianMap", "convergence_study", "vegas_evidence"]

logger = logging.getLogger(__name__)


class GaussianMap:
    """Unit cube -> parameters through a product of Student-t quantiles in whitened coordinates.

    theta = mean + L z, z_i = t_nu^-1(u_i), with L L^T = inflate**2 * covariance.

    Parameters
    ----------
    mean : ndarray, shape (dim,)
        The centre (the posterior samples' mean).
    covariance : ndarray, shape (dim, dim)
        The samples' covariance.
    inflate : float
        Widening of the map's scale.
    dof : float
        Degrees of freedom of the Student-t tails.
    """

    def __init__(self, mean: NDArray, covariance: NDArray, *, inflate: float = 1.5, dof: float = 4.0) -> None:
        self.mean = np.asarray(mean, dtype=float)
        cov = np.asarray(covariance, dtype=float) * inflate**2
        try:
            self.chol = np.linalg.cholesky(0.5 * (cov + cov.T))
        except np.linalg.LinAlgError as exc:
            raise HsiloopError("vegas_evidence: the posterior covariance is not positive definite") from exc
        self.dof = float(dof)
        self.dim = self.mean.size
        self._log_det = float(np.sum(np.log(np.diag(self.chol))))

    def __call__(self, u: NDArray) -> tuple[NDArray, NDArray]:
        """Points and log q at them for u in the open unit cube, (n, d) -> (n, d), (n,)."""
        z = special.stdtrit(self.dof, np.clip(u, 1e-15, 1 - 1e-15))
        return self.mean + z @ self.chol.T, self._log_density_whitened(z)

    def _log_density_whitened(self, z: NDArray) -> NDArray:
        nu = self.dof
        log_t = (
            special.gammaln((nu + 1) / 2)
            - special.gammaln(nu / 2)
            - 0.5 * np.log(nu * np.pi)
            - (nu + 1) / 2 * np.log1p(z * z / nu)
        )
        return np.sum(log_t, axis=1) - self._log_det

    def log_density(self, theta: NDArray) -> NDArray:
        """Log q at parameter points (n, d)."""
        from scipy.linalg import solve_triangular

        theta = np.atleast_2d(theta)
        finite = np.all(np.isfinite(theta), axis=1)
        z = solve_triangular(self.chol, (np.where(finite[:, None], theta, self.mean) - self.mean).T, lower=True).T
        return np.where(finite, self._log_density_whitened(z), -np.inf)

    def sample(self, rng: np.random.Generator, n: int) -> NDArray:
        """N draws of q."""
        return self(rng.uniform(size=(n, self.dim)))[0]

    @classmethod
    def from_samples(cls, samples: NDArray, **kwargs) -> GaussianMap:
        """Fitted to posterior samples (their mean and covariance)."""
        samples = np.atleast_2d(samples)
        return cls(
            samples.mean(axis=0), np.cov(samples, rowvar=False).reshape(samples.shape[1], samples.shape[1]), **kwargs
        )


# The integrand is exp(log p - log q - shift). Values above exp(_MAX_EXPONENT)
# are capped so that Vegas' sums of squares cannot overflow to inf (which turns
# its grid to NaN); a cap that is reached is an error, never a silent bias.
_MAX_EXPONENT = 300.0
# The shift follows the largest log-integrand seen: the adaptation raises it by
# iteration (the map's pilot can miss the peak by thousands of nats when the
# samples come from an unconverged chain), and a frozen-grid point this far
# above the adapted shift means the estimate rests on a region the adaptation
# never saw.
_PEAK_EXCESS_LOG = 20.0


def _integrand(target: Target, mapping: GaussianMap, shift: list[float], peak: list[float]):
    import vegas

    @vegas.lbatchintegrand
    def f(u):
        theta, log_q = mapping(np.asarray(u))
        log_prior, log_like = target.evaluate(theta)
        value = log_prior + log_like - log_q - shift[0]
        out = np.zeros(theta.shape[0])
        ok = np.isfinite(value)
        if np.any(ok):
            peak[0] = max(peak[0], float(np.max(value[ok])))
        out[ok] = np.exp(np.minimum(value[ok], _MAX_EXPONENT))
        return out

    return f


def vegas_evidence(
    target: Target,
    posterior_samples: NDArray,
    rng: int | np.random.Generator,
    *,
    neval: int = 20_000,
    n_adapt: int = 10,
    n_repeats: int = 20,
    normalisation: str = "renormalised",
    inflate: float = 1.5,
    dof: float = 4.0,
    n_prior_mass: int = 200_000,
    min_q: float = 0.05,
    prior_mass: tuple[float, float] | None = None,
) -> EvidenceEstimate:
    """Log Z by Vegas on the cube mapped through a Student-t fit to the posterior.

    Parameters
    ----------
    target : Target
        The prior (its blocks must be proper) and the likelihood.
    posterior_samples : ndarray, shape (n, dim)
        Draws from the posterior (TMCMC or MCMC) that fix the map.
    neval : int
        Integrand evaluations per Vegas iteration.
    n_adapt : int
        Adaptation iterations, discarded.
    n_repeats : int
        Independent iterations on the frozen grid that make the estimate.
    normalisation : {"renormalised", "thesis"}
        Renormalise the prior over its stable / constrained region (its mass
        estimated by sampling the prior blocks, with its error, and
        reported), or the thesis' reading (density zero there, not renormalised).
    prior_mass : (float, float), optional
        The prior's log mass and its error, computed already (e.g. once per
        model for both methods); estimated here when not given.
    rng : int or numpy.random.Generator
        Randomness of the map's pilot and of Vegas.
    inflate, dof : float
        The Student-t map's widening and tail (:class:`GaussianMap`).
    n_prior_mass : int
        Draws of the prior-mass estimate.
    min_q : float
        Smallest chi-square Q of the frozen-grid iterations accepted.

    Returns
    -------
    EvidenceEstimate

    Raises
    ------
    HsiloopError
        On zero evaluations, an improper prior block, a non-finite integrand
        at every posterior sample, or a chi-square Q below ``min_q``.
    """
    import vegas

    check_normalisation(normalisation)
    if not (isinstance(neval, (int, np.integer)) and neval > 0) or not (
        isinstance(n_repeats, (int, np.integer)) and n_repeats >= 2
    ):
        raise HsiloopError(
            f"vegas_evidence: neval must be > 0 and n_repeats >= 2, received neval={neval!r}, n_repeats={n_repeats!r}"
        )
    for cols, dist in target.prior.column_blocks:
        if not np.all(np.isfinite(dist.log_pdf(dist.mean[None, :]))):
            raise HsiloopError(
                f"vegas_evidence: the prior {dist!r} of {[target.names[c] for c in cols]} is improper or degenerate"
            )
    rng = np.random.default_rng(rng)
    mapping = GaussianMap.from_samples(posterior_samples, inflate=inflate, dof=dof)
    centre_in_support = _check_support(target, mapping, posterior_samples)
    theta, log_q = mapping(rng.uniform(size=(4000, mapping.dim)))
    lp, ll = target.evaluate(theta)
    values = lp + ll - log_q
    if not np.any(np.isfinite(values)):
        raise HsiloopError(
            "vegas_evidence: none of 4000 points of the map fitted to the posterior samples lies where the "
            "likelihood and prior are finite; check the samples and the model"
        )
    shift = [float(np.max(values[np.isfinite(values)]))]
    evaluations0 = target.n_evaluations
    peak = [-np.inf]
    f = _integrand(target, mapping, shift, peak)
    integrator = vegas.Integrator(mapping.dim * [[0.0, 1.0]], ran_array_generator=_generator(rng))
    for _ in range(n_adapt):  # adaptation, discarded; one iteration at a time is the same as nitn=n_adapt
        integrator(f, nitn=1, neval=neval)
        if peak[0] > _PEAK_EXCESS_LOG:
            logger.info("vegas: the integrand rose %.1f nats above its shift; shift raised", peak[0])
            shift[0] += peak[0]
        peak[0] = -np.inf
    result = integrator(f, nitn=n_repeats, neval=neval, adapt=False)
    if peak[0] > _PEAK_EXCESS_LOG:
        raise HsiloopError(
            f"vegas_evidence: the frozen grid found the integrand {peak[0]:.0f} nats above the adapted peak; "
            "the map misses part of the posterior (an unconverged chain?): raise n_adapt or check the samples"
        )
    estimates = np.array([r.mean for r in result.itn_results])
    mean = float(estimates.mean())
    if not mean > 0 or not np.all(estimates > 0):
        raise HsiloopError("vegas_evidence: the integral is zero in some iterations; the map misses the posterior")
    cv = float(estimates.std(ddof=1) / mean)
    q = float(result.Q)
    if not q >= min_q:  # also a NaN Q
        raise HsiloopError(
            f"vegas_evidence: the {n_repeats} iterations disagree (chi-square Q = {q:.3g} < {min_q}); "
            "raise neval or check that the posterior samples cover the posterior"
        )
    n_evaluations = target.n_evaluations - evaluations0
    return normalised_estimate(
        "vegas",
        shift[0] + float(np.log(mean)),
        cv / np.sqrt(n_repeats),
        target.prior,
        normalisation,
        rng,
        n_prior_mass,
        n_evaluations,
        {
            "q": q,
            "coefficient_of_variation": cv,
            "neval": int(neval),
            "n_repeats": int(n_repeats),
            "n_adapt": int(n_adapt),
            "log_scale": shift[0],
            "centre_in_support": centre_in_support,
        },
        prior_mass=prior_mass,
    )


def _check_support(target: Target, mapping: GaussianMap, posterior_samples: NDArray) -> bool:
    """Whether the map's centre is inside the support; refuse samples at none of which the integrand is finite.

    The map's centre is the samples' mean. A posterior split into two modes, or curved around an
    excluded region, has its mean where the prior is zero: a PID calibrated on a mass's records has no
    integral action, 1 / ti near 0, so its ti lies near both ends of its box (model-selection benchmark,
    mass seed 110: ti from -1e4 to 1e4, the mean outside the support). The heavy-tailed map still covers
    the samples and Vegas adapts to them, slowly: on that PID, runs of 2,500 evaluations per iteration
    were 2-5 nats below TMCMC's 1157.56 +- 0.17 with errors of 0.2, of 20,000 within 0.2 of it, of
    80,000 within 0.01. The frozen grid's error does not hold such a miss, so the estimate says so
    (``centre_in_support`` false in its details), a warning is logged, and the study's second method is
    the check. Until 2026-12-21 such a centre was refused, and that PID had no evidence.
    """
    log_prior, log_like = target.evaluate(mapping.mean[None, :])
    if np.isfinite(log_prior[0] + log_like[0]):
        return True
    samples = np.atleast_2d(posterior_samples)
    lp, ll = target.evaluate(samples)
    inside = np.isfinite(lp + ll)
    if not np.any(inside):
        raise HsiloopError(
            "vegas_evidence: the likelihood or prior is not finite at any of the posterior samples (nor at "
            "their mean); check the samples and the model"
        )
    logger.warning(
        "vegas: the posterior samples' mean lies outside the support (%d of %d samples inside): a posterior in "
        "several modes or curved; the map still covers the samples, but compare the other method's ln Z",
        int(inside.sum()),
        inside.size,
    )
    return False


def _generator(rng: np.random.Generator):
    """Vegas' random numbers from our generator (reproducible from the seed)."""

    def draw(size):
        return rng.uniform(size=size)

    return draw


def convergence_study(
    target: Target,
    posterior_samples: NDArray,
    rng: int | np.random.Generator,
    nevals=(1000, 3000, 10_000, 30_000, 100_000),
    **kwargs,
) -> list[EvidenceEstimate]:
    """Vegas estimates over a range of evaluations per iteration (the data of Figure 4.20).

    Parameters
    ----------
    target : Target
        The prior and likelihood.
    posterior_samples : ndarray, shape (n, dim)
        Draws that fix the map.
    rng : int or numpy.random.Generator
        Randomness of every run (an integer seed s: run i has seed s + i).
    nevals : sequence of int
        Evaluations per iteration, one run each.
    **kwargs
        Passed to :func:`vegas_evidence`.

    Returns
    -------
    list of EvidenceEstimate
        One per entry of ``nevals``.
    """
    streams: list[int | np.random.Generator] = (
        [int(rng) + i for i in range(len(nevals))]
        if isinstance(rng, int | np.integer)
        else [*np.random.default_rng(rng).spawn(len(nevals))]
    )
    return [vegas_evidence(target, posterior_samples, s, neval=int(n), **kwargs) for s, n in zip(streams, nevals)]
