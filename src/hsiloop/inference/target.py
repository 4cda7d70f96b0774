"""A posterior target: a prior and a log-likelihood over the same named parameters."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..errors import HsiloopError
from .prior import JointPrior

__all__ = ["Reparameterised", "Target"]


@dataclass
class Target:
    """What the samplers need: the prior and a vectorised log-likelihood.

    Parameters
    ----------
    prior : JointPrior
    log_likelihood : callable
        (n, dim) -> (n,), -inf for impossible draws (an :class:`FRFLikelihood`
        or any function, e.g. an analytic test problem).
    n_evaluations : int
        Draws evaluated so far (not calls): the prior at every draw, the
        likelihood where the prior is positive. Counting every draw keeps the
        count reproducible: whether a far-tail draw an ulp from a constraint
        is inside can differ between runs, with no effect on any result.
    """

    prior: JointPrior
    log_likelihood: Callable[[NDArray], NDArray]
    n_evaluations: int = 0

    def __post_init__(self) -> None:
        names = getattr(self.log_likelihood, "names", None)
        if names is not None and tuple(names) != tuple(self.prior.names):
            raise HsiloopError(
                f"Target: the likelihood's parameters ({', '.join(names)}) differ from the prior's ({', '.join(self.prior.names)})"
            )

    @property
    def names(self) -> tuple[str, ...]:
        """Parameter names."""
        return tuple(self.prior.names)

    def evaluate(self, theta: NDArray) -> tuple[NDArray, NDArray]:
        """(log prior, log likelihood) per draw; the likelihood only where the prior is positive."""
        theta = np.atleast_2d(theta)
        log_prior = self.prior.log_density(theta)
        log_like = np.full(theta.shape[0], -np.inf)
        live = np.isfinite(log_prior)
        self.n_evaluations += int(theta.shape[0])
        if np.any(live):
            log_like[live] = self.log_likelihood(theta[live])
        return log_prior, log_like


class Reparameterised:
    """A target seen in coordinates u where some columns are reciprocals, u_j = 1 / theta_j.

    A PID or PI controller's integral time ti enters the apparent mass as
    kp / (i omega ti): the FRF fixes kp td omega - kp / (omega ti), so the
    posterior of a PID that nests the PI which made the data is a thin ridge
    curved in (td, ti), straight in (td, 1 / ti). Random-walk and
    differential-evolution moves follow a straight ridge; they crawl along a
    curved one (R-hat 1.1 after 96,000 iterations on configuration A). The
    density in u carries the Jacobian |d theta / du| = 1 / u**2 per column.

    Parameters
    ----------
    target : Target
    columns : sequence of int
        The columns sampled as reciprocals (an empty sequence is the identity).
    """

    def __init__(self, target: Target, columns=()) -> None:
        self.target = target
        self.columns = np.asarray(sorted({int(c) for c in columns}), dtype=int)

    @property
    def names(self) -> tuple[str, ...]:
        """Parameter names (of theta)."""
        return self.target.names

    @property
    def prior(self) -> JointPrior:
        """The prior (in theta)."""
        return self.target.prior

    @property
    def n_evaluations(self) -> int:
        """Draws evaluated so far."""
        return self.target.n_evaluations

    def to_u(self, theta: NDArray) -> NDArray:
        """Theta -> u."""
        u = np.array(theta, dtype=float, copy=True)
        with np.errstate(divide="ignore"):
            u[..., self.columns] = 1.0 / u[..., self.columns]
        return u

    to_theta = to_u  # the reciprocal is its own inverse

    def log_jacobian(self, u: NDArray) -> NDArray:
        """Log |d theta / du| per draw."""
        with np.errstate(divide="ignore"):
            return -2.0 * np.sum(np.log(np.abs(np.atleast_2d(u)[:, self.columns])), axis=1)

    def evaluate(self, u: NDArray) -> tuple[NDArray, NDArray]:
        """(log prior density in u, log likelihood) per draw."""
        u = np.atleast_2d(u)
        log_prior, log_like = self.target.evaluate(self.to_theta(u))
        if self.columns.size:
            log_prior = np.where(np.isfinite(log_prior), log_prior + self.log_jacobian(u), log_prior)
        return log_prior, log_like
