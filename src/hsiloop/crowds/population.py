"""A population of people from several calibrated individuals: a two-stage hierarchical model.

Each person i has occupant parameters theta_i; in a transformed space
(log for parameters every draw has positive, else as they are) phi_i =
g(theta_i) is drawn from the population N(mu, diag(tau^2)). The first stage is
each person's calibration (their posterior draws); the second approximates
each person's likelihood in the transformed space by a normal N(m_i, S_i) and
samples

    m_i | phi_i ~ N(phi_i, S_i),   phi_i ~ N(mu, diag(tau^2)),
    mu flat,   tau_d ~ Uniform(0, 10)  (Gelman 2006: for five or more people)

The likelihood is the posterior over the prior the person was calibrated
under (Lunn et al. 2013's two stages): with ``prior_log_density``, m_i and S_i
are the mean and covariance of the draws weighted by 1 / prior in the
transformed space. A box that is flat in theta is not flat in log theta (its
density there is proportional to theta): taking such a posterior as the
likelihood shifts each person by about S_i towards larger values. Without
``prior_log_density`` the draws' own moments are used, as for a prior flat
in the transformed space.

The second stage is sampled by Gibbs sampling, every conditional exact and vectorised over chains:
phi_i normal, mu normal, tau_d^2 inverse-gamma truncated at 10^2. The draws of
(mu, tau) carry the population's own uncertainty into every unseen person
and crowd drawn from it.

Hand-written: the model is the normal-normal hierarchy whose conditionals are
closed-form; a PPL (PyMC, NumPyro) would be a heavy dependency for it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..errors import HsiloopError
from ..models import Occupant

__all__ = ["Population", "fit_population"]

#: Upper bound of the uniform prior on each population sd in the transformed space (log units: a factor e^10).
TAU_UPPER = 10.0


@dataclass(frozen=True)
class Population:
    """Draws of a population's mean and spread, and the means to draw people from it.

    Parameters
    ----------
    model : Occupant
        The occupant kind.
    names : tuple of str
        Its parameters.
    log_scale : tuple of bool
        Which parameters live on the log scale.
    mean_draws, sd_draws : ndarray, shape (n_draws, n_params)
        Posterior draws of mu and tau (transformed space).
    n_people : int
        How many calibrated people informed it.
    """

    model: Occupant
    names: tuple[str, ...]
    log_scale: tuple[bool, ...]
    mean_draws: NDArray[np.float64]
    sd_draws: NDArray[np.float64]
    n_people: int

    def draw_people(self, n: int, *, rng: np.random.Generator) -> NDArray[np.float64]:
        """Parameters of ``n`` unseen people, (n, n_params): each from a population draw of its own."""
        if not (isinstance(n, (int, np.integer)) and n >= 1):
            raise HsiloopError(f"Population.draw_people: n must be an integer >= 1, received {n!r}")
        pick = rng.integers(0, self.mean_draws.shape[0], n)
        phi = self.mean_draws[pick] + self.sd_draws[pick] * rng.standard_normal((n, len(self.names)))
        return np.where(np.array(self.log_scale), np.exp(phi), phi)

    def draw_crowd(self, n: int, *, rng: np.random.Generator) -> NDArray[np.float64]:
        """``n`` people of one crowd, (n, n_params): one population draw shared by the crowd, each person from it.

        Between crowds the population draw changes: the spread of a crowd
        prediction over draws is the population's own uncertainty plus the
        crowd's composition.
        """
        if not (isinstance(n, (int, np.integer)) and n >= 1):
            raise HsiloopError(f"Population.draw_crowd: n must be an integer >= 1, received {n!r}")
        k = int(rng.integers(0, self.mean_draws.shape[0]))
        phi = self.mean_draws[k] + self.sd_draws[k] * rng.standard_normal((n, len(self.names)))
        return np.where(np.array(self.log_scale), np.exp(phi), phi)

    def intervals(self, probability: float = 0.95) -> dict[str, dict[str, tuple[float, float]]]:
        """Central intervals of each parameter's population mean and sd (transformed space)."""
        lo, hi = 50 * (1 - probability), 50 * (1 + probability)
        out = {}
        for j, name in enumerate(self.names):
            out[name] = {
                "mean": tuple(np.percentile(self.mean_draws[:, j], [lo, hi]).tolist()),
                "sd": tuple(np.percentile(self.sd_draws[:, j], [lo, hi]).tolist()),
            }
        return out


def fit_population(
    model: Occupant,
    person_draws: Sequence[NDArray],
    *,
    rng: np.random.Generator,
    n_chains: int = 8,
    n_iterations: int = 3000,
    burn_in: int = 1000,
    prior_log_density: Callable[[NDArray], NDArray] | Sequence[Callable[[NDArray], NDArray]] | None = None,
) -> Population:
    """Infer a population from several people's posterior draws of one occupant model's parameters.

    Parameters
    ----------
    model : Occupant
    person_draws : sequence of ndarray, each (n_draws, n_params)
        Each calibrated person's posterior draws of the occupant's parameters
        (e.g. ``result.samples()[:, columns]``), in the model's order.
    rng : numpy.random.Generator
    n_chains, n_iterations, burn_in : int
        The Gibbs sampler's chains and length; draws after ``burn_in`` are kept.
    prior_log_density : callable or sequence of callables, optional
        The log density (up to a constant) of the prior the people were calibrated under, at an
        array of occupant parameters (n, n_params) -> (n,), one for all or one per person
        (``JointPrior.marginal_log_density``): divided out of each posterior (above). For Table 4.3's
        uniform boxes a constant, e.g. ``lambda theta: np.zeros(len(theta))``.

    Returns
    -------
    Population
        Draws of the population's mean and spread, to draw unseen people from.

    Raises
    ------
    HsiloopError
        Fewer than three people, draws of the wrong width, or too few draws.
    """
    names = tuple(p.name for p in model.parameters)
    draws = [np.asarray(d, dtype=float) for d in person_draws]
    if len(draws) < 3:
        raise HsiloopError(f"fit_population: a population needs at least three people, received {len(draws)}")
    for i, d in enumerate(draws):
        if d.ndim != 2 or d.shape[1] != len(names) or d.shape[0] < 50 or not np.all(np.isfinite(d)):
            raise HsiloopError(
                f"fit_population: person {i}'s draws must be (n >= 50, {len(names)}) finite values of "
                f"{', '.join(names)}, received shape {d.shape}"
            )
    if not (burn_in >= 0 and n_iterations > burn_in and n_chains >= 1):
        raise HsiloopError("fit_population: need n_iterations > burn_in >= 0 and n_chains >= 1")
    log_scale = tuple(bool(all(np.all(d[:, j] > 0) for d in draws)) for j in range(len(names)))
    logs = np.array(log_scale)
    phi_draws = [np.where(logs, np.log(np.where(logs, d, 1.0)), d) for d in draws]
    weights = [np.ones(d.shape[0]) for d in draws]
    priors = [prior_log_density] * len(draws) if callable(prior_log_density) else prior_log_density
    if priors is not None:
        if len(priors) != len(draws):
            raise HsiloopError(
                f"fit_population: prior_log_density must be one callable or one per person ({len(draws)}), "
                f"received {len(priors)}"
            )
        # The posterior over the prior in the transformed space: log pi_phi = log pi_theta + sum of the log columns.
        for i, (d, p, prior) in enumerate(zip(draws, phi_draws, priors)):
            log_prior = np.asarray(prior(d), dtype=float).reshape(-1) + p[:, logs].sum(axis=1)
            if log_prior.shape != (d.shape[0],) or not np.all(np.isfinite(log_prior)):
                raise HsiloopError(
                    f"fit_population: prior_log_density must be finite at person {i}'s draws, one value per draw"
                )
            w = np.exp(-(log_prior - log_prior.min()))
            weights[i] = w / w.sum()
            if 1.0 / np.sum(weights[i] ** 2) < 50:
                raise HsiloopError(
                    f"fit_population: person {i}'s draws carry fewer than 50 effective draws once the prior is "
                    "divided out; the prior is too informative for this two-stage approximation"
                )
    m = np.array([np.average(p, axis=0, weights=w) for p, w in zip(phi_draws, weights)])  # (n, p)
    s = np.array([np.atleast_2d(np.cov(p, rowvar=False, aweights=w)) for p, w in zip(phi_draws, weights)])
    s_inv = np.linalg.inv(s)
    n, dim = m.shape
    # Start every chain at the people's means and their spread.
    mu = m.mean(axis=0) + 0.1 * m.std(axis=0) * rng.standard_normal((n_chains, dim))
    tau = np.maximum(m.std(axis=0), 1e-3) * np.exp(0.2 * rng.standard_normal((n_chains, dim)))
    kept_mu, kept_tau = [], []
    for it in range(n_iterations):
        # phi_i | mu, tau, m_i: precision S_i^-1 + diag(1/tau^2).
        prec = s_inv[None] + np.eye(dim) / tau[:, None, None, :] ** 2  # (C, n, p, p)
        rhs = (s_inv @ m[..., None])[None, ..., 0] + (mu / tau**2)[:, None, :]
        cov = np.linalg.inv(prec)
        mean = (cov @ rhs[..., None])[..., 0]
        chol = np.linalg.cholesky(cov)
        phi = mean + (chol @ rng.standard_normal((n_chains, n, dim, 1)))[..., 0]
        # mu | phi, tau: flat prior.
        mu = phi.mean(axis=1) + tau / np.sqrt(n) * rng.standard_normal((n_chains, dim))
        # tau_d^2 | phi, mu: inverse-gamma((n - 1) / 2, SS / 2), truncated at TAU_UPPER^2 (uniform prior on tau).
        ss = np.sum((phi - mu[:, None, :]) ** 2, axis=1)
        v = (ss / 2) / rng.gamma((n - 1) / 2, size=(n_chains, dim))
        for _ in range(20):  # rejection for the truncation: redraw only what lies beyond it (rare)
            over = v > TAU_UPPER**2
            if not np.any(over):
                break
            v[over] = (ss[over] / 2) / rng.gamma((n - 1) / 2, size=int(over.sum()))
        tau = np.sqrt(np.minimum(v, TAU_UPPER**2))
        if it >= burn_in:
            kept_mu.append(mu.copy())
            kept_tau.append(tau.copy())
    return Population(model, names, log_scale, np.concatenate(kept_mu), np.concatenate(kept_tau), n)
