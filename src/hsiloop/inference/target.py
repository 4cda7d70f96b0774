"""A posterior target: a prior and a log-likelihood over the same named parameters."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..errors import HsiloopError
from .prior import JointPrior

__all__ = ["Target"]


@dataclass
class Target:
    """What the samplers need: the prior and a vectorised log-likelihood.

    Attributes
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
